"""The bad-input sweep: every command against broken inputs and unusable outputs.

Builds a tiny real dataset (a simulated raw capture, its labelled sequence, predictions, an
audit, a review database, a capture directory, the bundled checkpoint), then damaged copies of
each, and runs every ``inspector`` command on them:

- inputs: random bytes, empty, truncated, a foreign MCAP, a corrupted payload (a flipped digit,
  chunk CRC no longer matching), NaN / Infinity label values, a wrong-size image, a folder for a
  file, a missing file;
- outputs: a read-only file, a read-only folder (a read-only tmpfs), a full disk (a small tmpfs
  filled up), the output equal to an input (by name and by hard link), a folder, a ``/proc``
  path.

Each case runs the real CLI in a fresh process (``--inprocess``: ``inspector.cli.main`` in this
process, as the tests do) with a timeout, and counts as **clean** when it exits with code 2 and
one line ``inspector CMD: error: ...`` and no traceback (or, where a bad input is the command's
job — ``recover`` on a truncated file — exits 0). Every input file is hashed before and after:
an input that changed is counted, whatever the exit code.

Prints one row per case, then: bad inputs tried, clean one-line errors, tracebacks, hangs,
inputs modified (targets: all clean, 0, 0, 0). The full-disk and read-only-folder cases need
``mount`` (root); without it they are reported as not run.

Usage: ``.venv/bin/python bench/badinput.py [--only label,view] [--inprocess] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import os
import platform
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

BUNDLED = ROOT / "model" / "weights" / "ssdaf-stereo3d.pt"
TIMEOUT_S = 240

# --------------------------------------------------------------------------------------------
# Fixtures


@dataclass
class Fixtures:
    """The good files, and per kind of damage a bad copy of each."""

    root: Path
    raw: Path
    lab: Path
    pred: Path
    audit: Path
    ckpt: Path
    db: Path
    capture: Path
    bad: dict[str, dict[str, Path]] = field(default_factory=dict)  # what -> kind -> path
    full: Path | None = None  # a full file system, when mount is allowed
    ro: Path | None = None  # a read-only file system
    mounts: list[Path] = field(default_factory=list)


def _quiet_main(argv: list[str]) -> int:
    from inspector.cli import main

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return main(argv)


def _foreign_mcap(path: Path) -> Path:
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="someone-else")
        sid = w.register_schema("std_msgs/String", "ros2msg", b"string data")
        cid = w.register_channel("/chatter", "cdr", sid)
        for i in range(50):
            w.add_message(cid, 1_000_000 * i, b"\x00\x01\x00\x00hello", 1_000_000 * i)
        w.finish()
    return path


def _mount(kind: str, folder: Path, options: str) -> bool:
    folder.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    res = subprocess.run(
        ["mount", "-t", kind, "-o", options, kind, str(folder)], capture_output=True, check=False
    )
    return res.returncode == 0


def _fill(folder: Path) -> None:
    with open(folder / "filler.bin", "wb", buffering=0) as fh:
        for size in (65536, 4096, 1):
            with contextlib.suppress(OSError):
                while True:
                    fh.write(b"\0" * size)


def _damaged_copies(fx: Fixtures, what: str, good: Path, *, labels: bool) -> None:
    from integrity.corrupt import flip_digit_in_labels, replace_in, rewrite

    d = fx.root / "bad" / what
    d.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    rnd = d / "random.mcap"
    rnd.write_bytes(os.urandom(4096))
    out["random bytes"] = rnd
    (d / "empty.mcap").write_bytes(b"")
    out["empty"] = d / "empty.mcap"
    data = good.read_bytes()
    (d / "truncated.mcap").write_bytes(data[: len(data) // 2])
    out["truncated"] = d / "truncated.mcap"
    out["foreign MCAP"] = _foreign_mcap(d / "foreign.mcap")
    if labels:
        flip_digit_in_labels(good, d / "crc.mcap")
        out["corrupted payload"] = d / "crc.mcap"
        out["NaN label"] = rewrite(
            good, d / "nan.mcap", replace_in("/labels", 0, b'"tip_z":', b'"tip_z":NaN,"x":')
        )
        out["Infinity label"] = rewrite(
            good, d / "inf.mcap", replace_in("/labels", 0, b'"tip_z":', b'"tip_z":1e999,"x":')
        )
    else:
        b = bytearray(data)
        b[len(b) // 3] ^= 0x20  # a byte inside a chunk (images or streams)
        (d / "crc.mcap").write_bytes(bytes(b))
        out["corrupted payload"] = d / "crc.mcap"
    if what in ("raw", "lab"):  # the files with camera images
        out["wrong image size"] = rewrite(good, d / "wrongsize.mcap", _wrong_size_image(0))
    (d / "folder.mcap").mkdir(exist_ok=True)
    out["folder for file"] = d / "folder.mcap"
    out["missing file"] = d / "missing.mcap"
    fx.bad[what] = out


def _wrong_size_image(k: int) -> Callable[[str, int, bytes], bytes | None]:
    import cv2
    import numpy as np
    from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

    def edit(topic: str, i: int, data: bytes) -> bytes | None:
        if topic != "/cam1/image" or i != k:
            return None
        msg = CompressedImage.FromString(data)
        ok, buf = cv2.imencode(".png", np.zeros((40, 50), np.uint8))
        msg.data = buf.tobytes()
        return msg.SerializeToString()

    return edit


def _bad_files(fx: Fixtures, what: str, good: Path, suffix: str) -> None:
    d = fx.root / "bad" / what
    d.mkdir(parents=True, exist_ok=True)
    data = good.read_bytes()
    out = {
        "random bytes": d / f"random{suffix}",
        "empty": d / f"empty{suffix}",
        "truncated": d / f"truncated{suffix}",
        "folder for file": d / f"folder{suffix}",
        "missing file": d / f"missing{suffix}",
    }
    out["random bytes"].write_bytes(os.urandom(4096))
    out["empty"].write_bytes(b"")
    out["truncated"].write_bytes(data[: len(data) // 2])
    out["folder for file"].mkdir(exist_ok=True)
    fx.bad[what] = out


def _bad_captures(fx: Fixtures) -> None:
    d = fx.root / "bad" / "capture"
    d.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    for kind, edit in (
        ("NaN in a CSV", lambda text: text.replace(text.splitlines()[5].split(",")[1], "nan", 1)),
        ("truncated CSV", lambda text: text[: len(text) // 2 + 3]),
        ("random bytes", lambda text: os.urandom(2048).decode("latin-1")),
        ("empty", lambda text: ""),
    ):
        dst = d / kind.replace(" ", "_")
        if not dst.exists():
            shutil.copytree(fx.capture, dst)
        csv = dst / "vicon_headset.csv"
        csv.write_text(edit((fx.capture / "vicon_headset.csv").read_text()), encoding="latin-1")
        out[kind] = dst
    img_dir = d / "bad_image"
    if not img_dir.exists():
        shutil.copytree(fx.capture, img_dir)
    first = sorted((img_dir / "cam1").iterdir())[3]
    first.write_bytes(os.urandom(300))
    out["undecodable image"] = img_dir
    size_dir = d / "wrong_image_size"
    if not size_dir.exists():
        shutil.copytree(fx.capture, size_dir)
    import cv2
    import numpy as np

    cv2.imwrite(str(sorted((size_dir / "cam0").iterdir())[2]), np.zeros((40, 50), np.uint8))
    out["wrong image size"] = size_dir
    (d / "a_file").write_text("not a folder")
    out["file for folder"] = d / "a_file"
    out["missing folder"] = d / "missing_dir"
    fx.bad["capture"] = out


def build_fixtures(
    root: Path,
    *,
    log: Callable[[str], None] = print,
    raw: Path | None = None,
    labelled: Path | None = None,
    review_and_audit: bool = True,
) -> Fixtures:
    """The good files (a few minutes on a loaded 2-core machine) and their damaged copies.

    Args:
        raw, labelled: an existing simulated capture (60 frames, 192x144) and its labelled
            sequence to copy instead of making them (the tests pass their session fixtures).
        review_and_audit: also make the audit file and the review database (and the cases
            that need them); the tests leave them to the bench.
    """
    from inspector.labelling.importer import export_directory
    from inspector.recording import SequenceReader
    from inspector.synth import SequenceSimulator, SynthConfig

    root.mkdir(parents=True, exist_ok=True)
    good = root / "good"
    good.mkdir(exist_ok=True)
    given_raw, given_lab = raw, labelled
    raw, lab = good / "raw.mcap", good / "lab.mcap"
    ckpt = good / "ck.pt"
    pred, audit, db = good / "lab.pred-ck.mcap", good / "lab.audit-ck.mcap", good / "review.sqlite"
    capture = good / "capture"
    for given, path in ((given_raw, raw), (given_lab, lab)):
        if given is not None and not path.exists():
            shutil.copyfile(given, path)
    if not raw.exists():
        log("simulating the raw capture")
        SequenceSimulator(SynthConfig(frames=60, size=(192, 144), handeye_views=12, seed=0)).write(
            raw
        )
    steps: list[tuple[Path, list[str]]] = [
        (lab, ["label", str(raw), "-o", str(lab), "--no-progress"]),
        (pred, ["predict", str(lab), "--ckpt", str(ckpt), "-o", str(pred), "--threads", "2"]),
        (
            audit,
            [
                "audit",
                str(lab),
                "--ckpt",
                str(ckpt),
                "-o",
                str(audit),
                "--frames",
                "0:1",
                "--steps",
                "2",
                "--threads",
                "2",
            ],
        ),
        (db, ["score", str(lab), "--ckpt", str(ckpt), "--db", str(db), "--threads", "2"]),
    ]
    if not review_and_audit:
        steps = steps[:2]
    if not ckpt.exists():
        shutil.copyfile(BUNDLED, ckpt)
    for path, argv in steps:
        if not path.exists():
            log(f"making {path.name}")
            code = _quiet_main(argv)
            if code != 0:
                raise SystemExit(f"fixture {path.name}: {' '.join(argv)} exited {code}")
    if not capture.exists():
        log("exporting the capture directory")
        with SequenceReader(raw) as rd:
            export_directory(rd, capture)
    fx = Fixtures(root, raw, lab, pred, audit, ckpt, db, capture)
    _damaged_copies(fx, "raw", raw, labels=False)
    _damaged_copies(fx, "lab", lab, labels=True)
    _damaged_copies(fx, "pred", pred, labels=False)
    if review_and_audit:
        _damaged_copies(fx, "audit", audit, labels=False)
        _bad_files(fx, "db", db, ".sqlite")
    _bad_files(fx, "ckpt", ckpt, ".pt")
    _bad_captures(fx)
    full, ro = root / "mnt-full", root / "mnt-ro"
    if _mount("tmpfs", full, "size=256k,mode=0777"):
        fx.mounts.append(full)
        _fill(full)
        fx.full = full
    if _mount("tmpfs", ro, "size=64k,ro"):
        fx.mounts.append(ro)
        fx.ro = ro
    return fx


def release(fx: Fixtures) -> None:
    for m in fx.mounts:
        subprocess.run(["umount", "-l", str(m)], capture_output=True, check=False)


# --------------------------------------------------------------------------------------------
# Cases


@dataclass
class Case:
    """One command line with one bad input or output.

    Attributes:
        command: the ``inspector`` command.
        what: the input or output the case damages (``--db``, ``-o`` ...).
        kind: the damage (``random bytes``, ``full disk`` ...).
        argv: the arguments after ``inspector``.
        inputs: files whose bytes must not change.
        expect: ``error`` (exit 2, one line) or ``ok`` (exit 0: the command's job).
        owner: who owns the fix ("" for this sweep's owner).
    """

    command: str
    what: str
    kind: str
    argv: list[str]
    inputs: list[Path]
    expect: str = "error"
    owner: str = ""


def _free_port() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return str(s.getsockname()[1])


def _outputs(fx: Fixtures, name: str, same_as: Path) -> Iterator[tuple[str, Path]]:
    """(kind, path) of the unusable outputs for an output slot named like ``name``."""
    work = fx.root / "out"
    work.mkdir(exist_ok=True)
    ro = work / f"readonly-{name}"
    if not ro.exists():
        ro.write_bytes(b"read-only: must stay")
    ro.chmod(0o444)
    yield "read-only file", ro
    if fx.ro is not None:
        yield "read-only folder", fx.ro / name
    if fx.full is not None:
        yield "full disk", fx.full / name
    yield "output = input (name)", same_as
    link = work / f"link-{same_as.name}"
    if link.exists() or link.is_symlink():
        link.unlink()
    os.link(same_as, link)
    yield "output = input (hard link)", link
    folder = work / f"folder-{name}"
    folder.mkdir(exist_ok=True)
    yield "folder for file", folder
    yield "/proc path", Path("/proc") / name


def build_cases(fx: Fixtures) -> list[Case]:
    cases: list[Case] = []
    review = "review engineer"

    def add(cmd: str, what: str, kind: str, argv: list[str], inputs: list[Path], **kw) -> None:
        cases.append(Case(cmd, what, kind, argv, [p for p in inputs if p.is_file()], **kw))

    lab, raw, ck = fx.lab, fx.raw, fx.ckpt
    out = fx.root / "out"
    out.mkdir(exist_ok=True)
    # -- recording inputs
    for kind, p in fx.bad["raw"].items():
        ok = kind in ("corrupted payload", "wrong image size")  # info reads no chunk data
        add("info", "REC", kind, ["info", str(p)], [p], expect="ok" if ok else "error")
        add("info --verify", "REC", kind, ["info", "--verify", str(p)], [p])
        # recover's job: rebuild a truncated file, skip a damaged chunk, copy what is there.
        ok = kind in ("truncated", "corrupted payload", "wrong image size")
        expect = "ok" if ok else "error"
        add(
            "recover",
            "BROKEN",
            kind,
            ["recover", str(p), "-o", str(out / "rec.mcap")],
            [p],
            expect=expect,
        )
        add(
            "label",
            "RAW",
            kind,
            ["label", str(p), "-o", str(out / "lab.mcap"), "--no-progress"],
            [p],
        )
    for kind, p in fx.bad["lab"].items():
        add(
            "stats",
            "LABELLED",
            kind,
            ["stats", str(p), "--out", str(out / "stats")],
            [p],
            expect="ok" if kind == "wrong image size" else "error",
        )  # stats reads no image
        add("view", "REC", kind, ["view", str(p), "--save", str(out / "v.rrd")], [p])
        add("serve", "REC", kind, ["serve", str(p), "--port", _free_port()], [p])
        add(
            "predict",
            "REC",
            kind,
            ["predict", str(p), "--ckpt", str(ck), "-o", str(out / "p.mcap"), "--threads", "2"],
            [p, ck],
            # predictions depend on the images only: a label's value is none of its business
            expect="ok" if kind in ("NaN label", "Infinity label") else "error",
        )
        add("eval", "--data", kind, ["eval", "--ckpt", str(ck), "--data", str(p)], [p, ck])
        add(
            "train",
            "--data",
            kind,
            [
                "train",
                "--variant",
                "stereo3d",
                "--data",
                str(p),
                "--out",
                str(out / "run"),
                "--steps",
                "1",
                "--batch-size",
                "2",
                "--holdout",
                "0",
            ],
            [p],
        )
        add(
            "audit",
            "REC",
            kind,
            [
                "audit",
                str(p),
                "--ckpt",
                str(ck),
                "-o",
                str(out / "a.mcap"),
                "--frames",
                "0:1",
                "--steps",
                "2",
            ],
            [p, ck],
            # it reads frame 0 only: the damaged label chunk (mid-file) is none of its business
            expect="ok" if kind == "corrupted payload" else "error",
        )
        add(
            "score",
            "REC",
            kind,
            ["score", str(p), "--ckpt", str(ck), "--db", str(out / f"s-{kind[:4]}.sqlite")],
            [p, ck],
            owner=review if kind in ("empty",) else "",
        )
    for kind, p in fx.bad["pred"].items():
        add(
            "view",
            "--pred",
            kind,
            ["view", str(lab), "--pred", str(p), "--save", str(out / "v.rrd")],
            [lab, p],
        )
        add(
            "serve",
            "--pred",
            kind,
            ["serve", str(lab), "--pred", str(p), "--port", _free_port()],
            [lab, p],
        )
    for kind, p in fx.bad.get("audit", {}).items():
        add(
            "audit --summary",
            "AUDIT",
            kind,
            ["audit", "--summary", str(p)],
            [p],
            # it reads the /audit/frame records only, not the maps the damage hit
            expect="ok" if kind == "corrupted payload" else "error",
        )
        add(
            "view",
            "--audit",
            kind,
            ["view", str(lab), "--audit", str(p), "--save", str(out / "v.rrd")],
            [lab, p],
        )
    for kind, p in fx.bad["ckpt"].items():
        add(
            "predict",
            "--ckpt",
            kind,
            ["predict", str(lab), "--ckpt", str(p), "-o", str(out / "p.mcap")],
            [lab, p],
        )
        add(
            "export-onnx",
            "--ckpt",
            kind,
            ["export-onnx", "--ckpt", str(p), "-o", str(out / "m.onnx")],
            [p],
        )
        add("eval", "--ckpt", kind, ["eval", "--ckpt", str(p), "--data", str(lab)], [lab, p])
        add(
            "score",
            "--ckpt",
            kind,
            ["score", str(lab), "--ckpt", str(p), "--db", str(out / "sc.sqlite")],
            [lab, p],
            owner=review,
        )
    for kind, p in fx.bad.get("db", {}).items():
        add(
            "review",
            "--db",
            kind,
            ["review", "--db", str(p), "--port", _free_port()],
            [p],
            owner=review,
        )
        add(
            "export",
            "--db",
            kind,
            ["export", "--db", str(p), "-o", str(out / "clean")],
            [p],
            owner=review,
        )
        add(
            "score",
            "--db",
            kind,
            ["score", str(lab), "--ckpt", str(ck), "--db", str(p)],
            # score creates the store: where there is none, or in an empty file (which holds
            # nothing to lose, as sqlite3 itself treats it; concurrent scorers rely on it)
            [lab, ck] if kind == "empty" else [lab, ck, p],
            owner=review,
            expect="ok" if kind in ("missing file", "empty") else "error",
        )
    for kind, p in fx.bad["capture"].items():
        files = sorted(q for q in p.rglob("*") if q.is_file()) if p.is_dir() else [p]
        add(
            "import",
            "DIR",
            kind,
            ["import", str(p), "-o", str(out / "imp.mcap"), "--no-progress"],
            files,
        )
    # -- outputs
    broken = fx.bad["raw"]["truncated"]
    for kind, o in _outputs(fx, "rec.mcap", broken):
        add("recover", "-o", kind, ["recover", str(broken), "-o", str(o)], [broken, o])
    for kind, o in _outputs(fx, "lab.mcap", raw):
        add("label", "-o", kind, ["label", str(raw), "-o", str(o), "--no-progress"], [raw, o])
    for kind, o in _outputs(fx, "label.json", raw):
        add(
            "label",
            "--json",
            kind,
            ["label", str(raw), "-o", str(out / "lab-j.mcap"), "--json", str(o), "--no-progress"],
            [raw, o],
        )
    for kind, o in _outputs(fx, "stats.rrd", lab):
        add(
            "stats",
            "--rerun",
            kind,
            ["stats", str(lab), "--out", str(out / "st"), "--rerun", str(o)],
            [lab, o],
        )
    for kind, o in _outputs(fx, "stats-dir", lab):
        if kind == "folder for file":
            continue  # a folder is what --out wants
        add("stats", "--out", kind, ["stats", str(lab), "--out", str(o)], [lab, o])
    for kind, o in _outputs(fx, "v.rrd", lab):
        add("view", "--save", kind, ["view", str(lab), "--save", str(o)], [lab, o])
    for kind, o in _outputs(fx, "v2.rrd", fx.pred):
        if kind.startswith("output = input"):
            add(
                "view",
                "--save (= --pred)",
                kind,
                ["view", str(lab), "--pred", str(fx.pred), "--save", str(o)],
                [lab, fx.pred, o],
            )
    for kind, o in _outputs(fx, "p.mcap", lab):
        add(
            "predict",
            "-o",
            kind,
            ["predict", str(lab), "--ckpt", str(ck), "-o", str(o), "--threads", "2"],
            [lab, ck, o],
        )
    for kind, o in _outputs(fx, "p2.mcap", ck):
        if kind.startswith("output = input"):
            add(
                "predict",
                "-o (= --ckpt)",
                kind,
                ["predict", str(lab), "--ckpt", str(ck), "-o", str(o)],
                [lab, ck, o],
            )
    for kind, o in _outputs(fx, "m.onnx", ck):
        add("export-onnx", "-o", kind, ["export-onnx", "--ckpt", str(ck), "-o", str(o)], [ck, o])
    for kind, o in _outputs(fx, "e.json", lab):
        add(
            "eval",
            "--json",
            kind,
            ["eval", "--ckpt", str(ck), "--data", str(lab), "--json", str(o)],
            [lab, ck, o],
        )
    for kind, o in _outputs(fx, "c.npz", lab):
        add(
            "eval",
            "--cache",
            kind,
            ["eval", "--ckpt", str(ck), "--data", str(lab), "--cache", str(o)],
            [lab, ck, o],
        )
    for kind, o in _outputs(fx, "run", lab):
        if kind == "folder for file":
            continue
        add(
            "train",
            "--out",
            kind,
            [
                "train",
                "--variant",
                "stereo3d",
                "--data",
                str(lab),
                "--out",
                str(o),
                "--steps",
                "1",
                "--batch-size",
                "2",
                "--holdout",
                "0",
            ],
            [lab, o],
        )
    for kind, o in _outputs(fx, "a.mcap", ck):
        add(
            "audit",
            "-o",
            kind,
            ["audit", str(lab), "--ckpt", str(ck), "-o", str(o), "--frames", "0:1", "--steps", "2"],
            [lab, ck, o],
        )
    for kind, o in _outputs(fx, "s.json", fx.audit) if fx.audit.exists() else ():
        add(
            "audit --summary",
            "--json",
            kind,
            ["audit", "--summary", str(fx.audit), "--json", str(o)],
            [fx.audit, o],
        )
    csv = fx.capture / "vicon_headset.csv"
    for kind, o in _outputs(fx, "imp.mcap", csv):
        add(
            "import",
            "-o",
            kind,
            ["import", str(fx.capture), "-o", str(o), "--no-progress"],
            [csv, o],
        )
    quick = ["--frames", "2", "--size", "192x144", "--handeye-views", "3", "--no-progress"]
    for kind, o in _outputs(fx, "syn.mcap", raw):
        if kind.startswith("output = input"):
            continue  # synth has no input: replacing a file is what it is asked to do
        add("synth", "OUTPUT", kind, ["synth", str(o), *quick], [o])
    add(
        "synth",
        "--handeye-views",
        "0 views",
        ["synth", str(out / "z.mcap"), "--handeye-views", "0", "--no-progress"],
        [],
    )
    ds = [
        "--users",
        "1",
        "--patterns",
        "rest",
        "--controllers",
        "v1",
        "--frames-per-sequence",
        "2",
        "--handeye-views",
        "3",
        "--size",
        "192x144",
        "--no-progress",
    ]
    for kind, o in _outputs(fx, "dataset", raw):
        if kind == "folder for file" or kind.startswith("output = input"):
            continue  # a folder is what it wants; it has no input
        add("synth-dataset", "OUTPUT_DIR", kind, ["synth-dataset", str(o), *ds], [o])
    add("synth-dataset", "OUTPUT_DIR", "file for folder", ["synth-dataset", str(raw), *ds], [raw])
    for kind, o in _outputs(fx, "clean", fx.db) if fx.db.exists() else ():
        if kind == "folder for file":
            continue
        add(
            "export",
            "-o",
            kind,
            ["export", "--db", str(fx.db), "-o", str(o)],
            [fx.db, o],
            owner=review,
        )
    return cases


# --------------------------------------------------------------------------------------------
# Running


@dataclass
class Result:
    case: Case
    code: int | None  # None: timed out
    error_lines: list[str]
    traceback: bool
    modified: list[Path]
    seconds: float

    @property
    def clean(self) -> bool:
        if self.traceback or self.modified or self.code is None:
            return False
        if self.case.expect == "ok":
            return self.code == 0
        return self.code == 2 and len(self.error_lines) == 1


def _sha(paths: list[Path]) -> dict[Path, str]:
    out = {}
    for p in paths:
        try:
            out[p] = hashlib.sha256(p.read_bytes()).hexdigest()
        except OSError:
            out[p] = "unreadable"
    return out


def _error_lines(command: str, stderr: str) -> list[str]:
    lines = [ln.rsplit("\r", 1)[-1] for ln in stderr.splitlines()]
    return [ln for ln in lines if ln.startswith("inspector ") and ": error:" in ln]


def run_case(case: Case, *, inprocess: bool = False, timeout_s: float = TIMEOUT_S) -> Result:
    before = _sha(case.inputs)
    t0 = time.monotonic()
    if inprocess:
        from inspector.cli import main

        err = io.StringIO()
        trace = False
        try:
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
                code: int | None = main(case.argv)
        except SystemExit as exc:
            code = int(exc.code) if isinstance(exc.code, int) else 2
        except BaseException as exc:  # an uncaught exception is the traceback a user sees
            code, trace = 1, True
            err.write(f"Traceback (uncaught {type(exc).__name__}: {exc})\n")
        stderr = err.getvalue()
    else:
        env = {**os.environ, "PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
        try:
            proc = subprocess.run(
                [sys.executable, "-m", "inspector.cli", *case.argv],
                capture_output=True,
                text=True,
                timeout=timeout_s,
                env=env,
                stdin=subprocess.DEVNULL,
            )
            code, stderr = proc.returncode, proc.stderr
        except subprocess.TimeoutExpired as exc:
            code = None
            stderr = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else ""
        trace = "Traceback (most recent call last)" in stderr
    after = _sha(case.inputs)
    modified = [p for p in case.inputs if before[p] != after[p]]
    return Result(
        case, code, _error_lines(case.command, stderr), trace, modified, time.monotonic() - t0
    )


def summarize(results: list[Result]) -> dict[str, int]:
    return {
        "bad inputs tried": len(results),
        "clean": sum(r.clean for r in results),
        "tracebacks": sum(r.traceback for r in results),
        "hangs": sum(r.code is None for r in results),
        "inputs modified": sum(bool(r.modified) for r in results),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="work folder (default: a temp dir)")
    ap.add_argument("--only", default=None, help="comma list of commands")
    ap.add_argument("--inprocess", action="store_true", help="run inspector.cli.main in here")
    ap.add_argument("--timeout", type=float, default=TIMEOUT_S)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.out or Path(tmp)
        fx = build_fixtures(root)
        try:
            cases = build_cases(fx)
            if args.only:
                keep = set(args.only.split(","))
                cases = [c for c in cases if c.command.split()[0] in keep]
            results = []
            for c in cases:
                r = run_case(c, inprocess=args.inprocess, timeout_s=args.timeout)
                results.append(r)
                state = "clean" if r.clean else "FAIL "
                line = r.error_lines[0] if r.error_lines else ""
                line = line.replace(str(root), "W")
                print(
                    f"{state} {c.command:15s} {c.what:18s} {c.kind:27s} exit {r.code} "
                    f"{r.seconds:5.1f}s {'TRACEBACK ' if r.traceback else ''}"
                    f"{'MODIFIED ' if r.modified else ''}{(c.owner + ': ') if c.owner else ''}"
                    f"{line[:150]}",
                    flush=True,
                )
        finally:
            release(fx)
    s = summarize(results)
    not_run = [k for k, v in (("full disk", fx.full), ("read-only folder", fx.ro)) if v is None]
    print(
        f"machine: {platform.node()} {platform.machine()}, Python {platform.python_version()}, "
        f"{'in-process' if args.inprocess else 'one process per case'}"
    )
    print(
        f"bad inputs tried {s['bad inputs tried']}, clean one-line errors {s['clean']}, "
        f"tracebacks {s['tracebacks']}, hangs {s['hangs']}, inputs modified "
        f"{s['inputs modified']}"
        + (f"; not run: {', '.join(not_run)} (no mount)" if not_run else "")
    )
    owners: dict[str, list[Result]] = {}
    for r in results:
        if not r.clean:
            owners.setdefault(r.case.owner or "this sweep", []).append(r)
    for owner, rs in owners.items():
        print(f"  not clean ({owner}): {len(rs)}")


if __name__ == "__main__":
    main()
