"""Export the review's outcome: a cleaned manifest for ``inspector train`` and HOT3D-style masks.

``OUT/manifest.json``::

    {"format": "hmd-cleaned-manifest", "version": 1, "created_at": ISO-8601 UTC,
     "database": path of the review database,
     "sequences": [{"sequence_id", "recording", "frames", "excluded"}, ...],
     "exclude": [{"sequence_id", "recording", "timestamp_ns", "frame_index", "reason",
                  "reviewer", "decided_at", "item_id", "note"}, ...],
     "summary": {"items_open", "items_decided", "frames_excluded"}}

``exclude`` lists exactly the frames of items whose standing verdict is ``invalid`` (one entry per
frame of a stretch; an invalid verdict given to part of a stretch excludes only those frames);
``reason`` is the rules that queued the item ("tip_error,stretch"), ``reviewer`` the
reviewer(s) whose verdicts decided it (comma-separated under double review) and ``decided_at``
the time of the last of those verdicts. Frames judged valid or unsure and frames
still open stay in the training set.

``OUT/<sequence_id>/masks/mask_review_pass.csv`` (:func:`sequence_folder`: the id where it is a
plain file name, else a slug and hash of it) follows HOT3D's mask files
(``hot3d/data_loaders/loader_masks.py``): header ``timestamp[ns],stream_id,mask``, one row per
frame and camera stream, ``mask`` is ``True`` when the frame passes (keep it) and ``False`` when a
reviewer judged its label invalid, like HOT3D's ``mask_qa_pass.csv``. Stream ids are those of the
two monochrome SLAM cameras in HOT3D's Quest 3 recordings: ``1201-1`` = cam0, ``1201-2`` = cam1.
Rows cover every kept frame the scoring saw.

Every file is written to a temporary name in the output directory and renamed into place; the
manifest goes last, so a reader sees either the previous export or the complete new one.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import re
import secrets
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from inspector.errors import ReviewError

from .store import ReviewStore

MANIFEST_FORMAT = "hmd-cleaned-manifest"
MANIFEST_VERSION = 1
STREAM_IDS = ("1201-1", "1201-2")
MASK_NAME = "mask_review_pass.csv"


@dataclass(frozen=True)
class ExportSummary:
    manifest: Path
    masks: list[Path]
    frames_excluded: int
    items_open: int
    items_decided: int


def _iso(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary name beside ``path``, fsync, rename over it.

    The file gets the permissions ``open()`` would give a new file (0666 less the umask), not
    ``mkstemp``'s 0600: the manifest is read by others (training jobs, colleagues). On any
    failure the temporary is removed and whatever was at ``path`` stays.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)  # the rename itself survives a crash
    finally:
        os.close(dir_fd)


_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")


def sequence_folder(sequence_id: str) -> str:
    """The folder name of a sequence's masks under the export directory.

    The sequence id itself where it is a plain name; an id from a file may hold anything
    (``../..``, ``/``, markup), so any other id becomes a slug of it plus a hash, never a path
    that leaves the export directory. The manifest's ``mask`` field gives the folder used.
    """
    if _SAFE_NAME.match(sequence_id) and ".." not in sequence_id:
        return sequence_id
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", sequence_id).strip("._-")[:40] or "sequence"
    return f"{slug}-{hashlib.sha256(sequence_id.encode()).hexdigest()[:12]}"


def excluded_frames(store: ReviewStore) -> list[dict]:
    """The manifest's ``exclude`` entries, in (sequence, frame) order."""
    import bisect

    out: list[dict] = []
    recordings = {r.id: r for r in store.recordings()}
    frames_of: dict[int, tuple[list[int], list[int]]] = {}
    for item in store.items(status="decided"):
        if item.verdict != "invalid":
            continue
        standing = [
            d
            for d in store.decisions(item_id=item.id, standing_only=True)
            if d.verdict == "invalid"
        ]
        reviewers = ",".join(sorted({d.reviewer for d in standing}))
        decided_ns = max((d.decided_ns for d in standing), default=0)
        note = " | ".join(d.note for d in standing if d.note)
        rec = recordings[item.recording_id]
        if item.recording_id not in frames_of:
            rows = store.frames(item.recording_id)
            frames_of[item.recording_id] = ([f for f, _ in rows], [t for _, t in rows])
        fi, ts_all = frames_of[item.recording_id]
        # A verdict on part of the stretch excludes only its frames (the union over reviewers).
        covered: set[int] = set()
        for d in standing:
            a = item.frame_start if d.frame_start is None else d.frame_start
            b = item.frame_end if d.frame_end is None else d.frame_end
            covered.update(range(a, b + 1))
        lo = bisect.bisect_left(fi, item.frame_start)
        hi = bisect.bisect_right(fi, item.frame_end)
        for frame_index, ts in zip(fi[lo:hi], ts_all[lo:hi], strict=True):
            if frame_index not in covered:
                continue
            out.append(
                {
                    "sequence_id": rec.sequence_id,
                    "recording": rec.path,
                    "timestamp_ns": ts,
                    "frame_index": frame_index,
                    "reason": ",".join(item.rules),
                    "reviewer": reviewers,
                    "decided_at": _iso(decided_ns),
                    "item_id": item.id,
                    "note": note,
                }
            )
    out.sort(key=lambda e: (e["sequence_id"], e["frame_index"]))
    return out


def export(store: ReviewStore, out_dir: str | Path) -> ExportSummary:
    """Write the manifest and the per-sequence mask files under ``out_dir``."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ReviewError("the export target exists and is not a directory", path=out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReviewError(
            f"cannot create the export directory ({exc.strerror})", path=out_dir
        ) from exc
    exclude = excluded_frames(store)
    bad = {(e["sequence_id"], e["frame_index"]) for e in exclude}
    sequences = []
    masks: list[Path] = []
    try:
        for rec in store.recordings():
            frames = store.frames(rec.id)
            buf = io.StringIO(newline="")
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(["timestamp[ns]", "stream_id", "mask"])
            n_bad = 0
            for frame_index, ts in frames:
                keep = (rec.sequence_id, frame_index) not in bad
                n_bad += not keep
                for sid in STREAM_IDS:
                    w.writerow([ts, sid, "True" if keep else "False"])
            path = out_dir / sequence_folder(rec.sequence_id) / "masks" / MASK_NAME
            _atomic_write(path, buf.getvalue().encode())
            masks.append(path)
            sequences.append(
                {
                    "sequence_id": rec.sequence_id,
                    "recording": rec.path,
                    "frames": len(frames),
                    "excluded": n_bad,
                    "mask": str(path.relative_to(out_dir)),
                }
            )
        progress = store.progress()
        manifest = {
            "format": MANIFEST_FORMAT,
            "version": MANIFEST_VERSION,
            "created_at": _iso(store.now_ns()),
            "database": str(store.path.resolve()),
            "sequences": sequences,
            "exclude": exclude,
            "summary": {
                "items_open": progress["remaining"],
                "items_decided": progress["reviewed"],
                "frames_excluded": len(exclude),
            },
        }
        manifest_path = out_dir / "manifest.json"
        _atomic_write(manifest_path, (json.dumps(manifest, indent=1) + "\n").encode())
    except OSError as exc:
        raise ReviewError(
            f"cannot write the export ({exc.strerror})", path=exc.filename or out_dir
        ) from exc
    return ExportSummary(
        manifest=manifest_path,
        masks=masks,
        frames_excluded=len(exclude),
        items_open=progress["remaining"],
        items_decided=progress["reviewed"],
    )


def load_manifest(path: str | Path) -> dict:
    """Read and check a cleaned manifest (a file or the export directory holding one)."""
    path = Path(path)
    if path.is_dir():
        path = path / "manifest.json"
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ReviewError("no cleaned manifest here", path=path) from exc
    except (OSError, json.JSONDecodeError) as exc:
        raise ReviewError(f"unreadable cleaned manifest ({exc})", path=path) from exc
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise ReviewError(
            f"not a cleaned manifest (format is not {MANIFEST_FORMAT!r})", path=path, field="format"
        )
    if int(data.get("version", 0)) > MANIFEST_VERSION:
        raise ReviewError(
            f"cleaned manifest version {data.get('version')} is newer than this hmd-inspector "
            f"reads ({MANIFEST_VERSION})",
            path=path,
            field="version",
        )
    return data
