"""The simulator's truth about a labelled capture's labels (calibration and benchmarks only).

Scoring never reads the truth; ``inspector score-calibrate`` and ``bench/review_recall.py`` do,
to know which labels are wrong on simulated captures (``/truth/frame``, recordings/README.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from inspector.errors import RecordingError
from inspector.recording import SequenceReader

__all__ = ["LabelTruth", "label_truth"]

TRUTH_TOPIC = "/truth/frame"


@dataclass(frozen=True)
class LabelTruth:
    """How far each kept frame's label is from the truth.

    Attributes:
        err_mm: kept frame index -> |label tip - true tip| in cam0, mm.
        state: frame index -> the simulator's ``vicon_state`` (ok, lost, reinit, gross).
        t_vicon_ns: frame index -> the frame's time on the Vicon clock (``t_vicon_ns``).
        user: the simulated user (metadata ``session.user``), or None.
        session: the capture's ``session`` metadata (pattern, controller, lighting...).
    """

    err_mm: dict[int, float]
    state: dict[int, str]
    t_vicon_ns: dict[int, int]
    user: int | None
    session: dict


def label_truth(path: str | Path) -> LabelTruth:
    """Read a labelled simulated capture's labels against its ``/truth/frame``.

    Raises:
        RecordingError: the capture has no simulator truth (not simulated).
    """
    path = Path(path)
    with SequenceReader(path) as r:
        if not r.has_topic(TRUTH_TOPIC):
            raise RecordingError(
                "no simulator truth: calibration needs simulated captures (inspector synth)",
                path=path,
                topic=TRUTH_TOPIC,
            )
        truth = {int(t["frame_index"]): t for _ts, t in r.json_messages(TRUTH_TOPIC)}
        labels = list(r.labels())
        session = dict(r.metadata.get("session", {}))
    err: dict[int, float] = {}
    state: dict[int, str] = {}
    t_vicon: dict[int, int] = {}
    for lab in labels:
        i = lab.frame_index
        t = truth.get(i)
        if t is None:
            raise RecordingError("no truth for this frame", path=path, topic=TRUTH_TOPIC, frame=i)
        state[i] = str(t.get("vicon_state", "ok"))
        if isinstance(t.get("t_vicon_ns"), int):
            t_vicon[i] = int(t["t_vicon_ns"])
        if not lab.kept:
            continue
        b = np.reshape(np.asarray(t["T_cam0_tip"], np.float64), (4, 4))[:3, 3]
        err[i] = float(np.linalg.norm(lab.tip_cam0 - b) * 1000.0)
    user = session.get("user")
    return LabelTruth(err, state, t_vicon, int(user) if isinstance(user, int) else None, session)
