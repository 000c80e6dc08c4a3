#!/usr/bin/env bash
# A newcomer's first hour, checked: the README's workflow block, verbatim, on a fresh clone.
#
#   bench/newcomer.sh [--venv DIR] [--keep]
#
# Clones the committed state of this checkout's branch into a temporary folder, installs it with
# the README's install command (or, with --venv DIR, runs the clone's code on DIR's packages:
# minutes faster, same code), extracts the code block that follows the marker
# "<!-- bench/newcomer.sh runs the next code block verbatim -->" in the clone's README.md and runs
# it line by line from the clone's root, stopping at the first failing line. It then checks what
# the workflow should have left (files, the review queue, the manifest) and that `git status` in
# the clone is clean: every output of the README's commands is ignored by git. Prints the time of
# each line and the total. --keep leaves the temporary folder for inspection.
set -euo pipefail

repo=$(cd "$(dirname "$0")/.." && pwd)
venv=""
keep=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --venv) venv=$(cd "$2" && pwd); shift 2 ;;
    --keep) keep=1; shift ;;
    *) echo "usage: bench/newcomer.sh [--venv DIR] [--keep]" >&2; exit 2 ;;
  esac
done

work=$(mktemp -d "${TMPDIR:-/tmp}/newcomer.XXXXXX")
cleanup() { if [[ $keep == 0 ]]; then rm -rf "$work"; else echo "kept $work"; fi; }
trap cleanup EXIT

branch=$(git -C "$repo" rev-parse --abbrev-ref HEAD)
echo "== fresh clone of $repo ($branch @ $(git -C "$repo" rev-parse --short HEAD)) in $work"
git clone -q --branch "$branch" "$repo" "$work/clone"
cd "$work/clone"
t_start=$(date +%s.%N)

# The README block after a marker line, verbatim (python3 of the system: nothing installed yet).
extract() {
  python3 - "$1" <<'EOF'
import sys
from pathlib import Path

marker = sys.argv[1]
lines = Path("README.md").read_text(encoding="utf-8").splitlines()
try:
    start = next(i for i, line in enumerate(lines) if line.strip() == marker)
    open_ = next(i for i in range(start + 1, len(lines)) if lines[i].startswith("```"))
    close = next(i for i in range(open_ + 1, len(lines)) if lines[i].startswith("```"))
except StopIteration:
    sys.exit(f"README.md: no code block after {marker!r}")
print("\n".join(lines[open_ + 1 : close]))
EOF
}

if [[ -n $venv ]]; then
  echo "== reusing the packages of $venv (the clone's code first on PYTHONPATH)"
  export PATH="$venv/bin:$PATH" PYTHONPATH="$work/clone"
else
  echo "== the README's install command"
  install=$(sed -n '/^## Install/,/^## /p' README.md | awk '/^```/{n++; next} n==1')
  echo "$install"
  t0=$(date +%s.%N)
  bash -euo pipefail -c "$install"
  printf '   install: %.0f s\n' "$(echo "$(date +%s.%N) - $t0" | bc)"
  export PATH="$work/clone/.venv/bin:$PATH"
fi
# Where inspector's code comes from: the clone, never the checkout this script lives in.
python -c "import inspector, sys; p = inspector.__file__; print('   inspector from', p); \
sys.exit(0 if p.startswith('$work/clone/') else 'not the clone: ' + p)"

block=$(extract "<!-- bench/newcomer.sh runs the next code block verbatim -->")
echo "== the README's workflow block ($(grep -c . <<<"$block") lines)"
# CPU seconds (user + system) of each line too, where /usr/bin/time exists: on a machine shared
# with other jobs the wall time says more about the load than about the commands.
timer=()
[[ -x /usr/bin/time ]] && timer=(/usr/bin/time -f "%U %S" -o "$work/cpu")
n=0
cpu_total=0
while IFS= read -r line; do
  [[ -z $line ]] && continue
  n=$((n + 1))
  echo "-- [$n] $line"
  t0=$(date +%s.%N)
  if ! "${timer[@]}" bash -euo pipefail -c "$line" >"$work/step$n.log" 2>&1; then
    tail -20 "$work/step$n.log"
    echo "FAILED at README workflow line $n: $line" >&2
    exit 1
  fi
  wall=$(echo "$(date +%s.%N) - $t0" | bc)
  if [[ ${#timer[@]} -gt 0 ]]; then
    cpu=$(awk '{print $1 + $2}' "$work/cpu")
    cpu_total=$(echo "$cpu_total + $cpu" | bc)
    printf '   ok in %.1f s wall, %.1f s CPU\n' "$wall" "$cpu"
  else
    printf '   ok in %.1f s wall\n' "$wall"
  fi
done <<<"$block"

echo "== what the workflow left"
check() { if ! eval "$1"; then echo "FAILED check: $1" >&2; exit 1; fi; echo "   ok: $1"; }
check 'test -s data/labelled/u3_figure_eight.pred-ssdaf-stereo3d.mcap'
check 'test -s data/labelled/u3_figure_eight.track-ssdaf-stereo3d.mcap'
check 'test -s data/stats/stats.json && test -s data/stats/stats.rrd'
check 'grep -q "skipped 1 predictions file, 1 track file" "$work"/step*.log'
check 'python -c "import json,sys; r=json.load(open(\"runs/eval.json\")); sys.exit(r[\"users\"]!=[15])"'
check 'test -s runs/u3.rrd && test -s data/audit/u3.audit-stereo3d.mcap'
check 'python -c "import sqlite3,sys; n=sqlite3.connect(\"review.sqlite\").execute(\"select count(*) from items\").fetchone()[0]; print(\"   review items:\", n); sys.exit(n == 0)"'
check 'test -s data/cleaned/manifest.json && test -s runs/stereo3d-clean/last.pt'
check 'test -z "$(git status --porcelain)"'
printf '== passed: %d README lines in %.0f s wall (clone to last check), %.0f s CPU in the lines\n' \
  "$n" "$(echo "$(date +%s.%N) - $t_start" | bc)" "$cpu_total"
