"""The labelled recordings a command reads: folders and shell globs expanded, others named.

Commands that take labelled recordings (`stats`, `train` / `eval --data`, `score`) accept
files and folders. A folder, or a shell glob such as ``data/labelled/*.mcap``, also matches the
files made from the recordings beside them: predictions (``REC.pred-NAME.mcap``), tracks
(``REC.track-NAME.mcap``) and audits (``REC.audit-NAME.mcap``). `labelled_recordings` skips
those, saying so once; a single such file named on its own is read, and `require_labels` then
says what it is ("a predictions file (kind predictions)") and what to give instead.
"""

from __future__ import annotations

import logging
import os
from collections import Counter
from collections.abc import Iterable
from pathlib import Path

from inspector.errors import InputError, InspectorError, RecordingError

from . import schema as s

__all__ = ["derived_kind", "describe_file", "labelled_recordings", "require_labels"]

log = logging.getLogger(__name__)

PathLike = str | os.PathLike[str]

#: Name marks of the files made from a recording REC.mcap, and what each is.
_DERIVED_MARKS = (
    (".pred-", "predictions file"),
    (".track-", "track file"),
    (".audit", "audit file"),
)


def derived_kind(path: PathLike) -> str | None:
    """What a file made from a recording is, by its name ("predictions file", ...), else None."""
    name = Path(path).name
    for mark, what in _DERIVED_MARKS:
        if mark in name:
            return what
    return None


def describe_file(path: PathLike, kind: str) -> str:
    """A recording as a user would call it: "a predictions file (kind predictions)".

    Args:
        path: the file (its name tells a track from a predictions file: both are of kind
            ``predictions``).
        kind: its ``kind`` metadata (`schema.KINDS`).
    """
    named = derived_kind(path)
    if kind == "predictions":
        what = "a track file" if named == "track file" else "a predictions file"
    elif kind == "audit":
        what = "an audit file"
    elif kind == "raw":
        what = "a raw capture"
    elif kind == "calibration":
        what = "a calibration capture"
    else:
        what = f"a {kind} recording"
    return f"{what} (kind {kind})"


def require_labels(reader, *, error: type[InspectorError] = RecordingError) -> None:
    """Refuses a recording without ``/labels``, saying what it is and what to give instead.

    Args:
        reader: an open `SequenceReader`.
        error: the exception class to raise (a package's own, e.g. ``ModelError``).

    Raises:
        error: the recording has no ``/labels`` topic.
    """
    if reader.has_topic(s.TOPIC_LABELS):
        return
    kind = reader.kind
    if kind == "raw":
        advice = "run `inspector label` on it first"
    elif kind == "calibration":
        advice = "it holds calibration captures only: label the sequence's raw capture"
    elif kind in ("predictions", "audit"):
        advice = "give the labelled recording it was made from (REC.mcap)"
    else:
        advice = "give a labelled recording (`inspector label`'s output)"
    raise error(
        f"{describe_file(reader.path, kind)} has no {s.TOPIC_LABELS}: {advice}",
        path=reader.path,
        topic=s.TOPIC_LABELS,
    )


def labelled_recordings(paths: Iterable[PathLike]) -> list[Path]:
    """The labelled-recording candidates among files and folders, in the order given.

    A folder gives its ``*.mcap`` files, recursively and sorted. Files made from recordings
    (predictions, tracks, audits, told by name) are skipped when they come from a folder or
    from a list of several files (a shell glob), with one warning for all of them; a single
    file named alone is kept, so that reading it says what it is. Hidden files (temporaries
    of a running writer) in folders are skipped.

    Raises:
        InputError: a path does not exist, or nothing is left.
    """
    named = [Path(p) for p in paths]
    out: list[Path] = []
    skipped: list[Path] = []
    for p in named:
        if p.is_dir():
            for q in sorted(p.rglob("*.mcap")):
                if q.name.startswith("."):
                    continue
                (skipped if derived_kind(q) else out).append(q)
        elif p.is_file():
            (skipped if len(named) > 1 and derived_kind(p) else out).append(p)
        else:
            raise InputError("no such file or folder", path=p)
    what = ""
    if skipped:
        counts = Counter(derived_kind(q) for q in skipped)
        what = ", ".join(f"{n} {k}{'s' if n > 1 else ''}" for k, n in sorted(counts.items()))
    if not out:
        where = ", ".join(map(str, named))
        if skipped:
            raise InputError(
                f"no labelled recordings in {where}: only {what} (give the labelled REC.mcap)"
            )
        raise InputError(f"no .mcap recordings in {where}")
    if skipped:
        log.warning(
            "skipped %s (not labelled recordings), e.g. %s",
            what,
            skipped[0],
        )
    return out
