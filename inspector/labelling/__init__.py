"""Auto-labelling and cleaning of raw captures (paper §3): calibrations, clock alignment, eq. 2,
hand cube → 2D boxes and keypoints, cleaning rules, dataset statistics, capture import.

Pure algorithms (arrays in, arrays out): ``handeye``, ``target``, ``tip``, ``clock``, ``cube``,
``labels``, ``cleaning``, ``stats``. File wiring: ``calibrate`` (calibrations from recordings),
``pipeline`` (``inspector label``), ``importer`` (``inspector import``) with
``device_calibration`` (Aria / Quest 3 calibration files), ``hot3d`` with ``hot3d_clip`` and
``glb`` (``inspector import-hot3d``), ``scoring`` (errors against the simulator's truth, used
after labelling only). The labeller never reads ``/truth/*``
or the ``truth`` metadata.
"""

from __future__ import annotations

from .cleaning import LABEL_REASONS as LABEL_REASONS
from .cleaning import NOT_VISIBLE as NOT_VISIBLE
from .cleaning import REASONS as REASONS
from .cleaning import Cleaning as Cleaning
from .cleaning import clean_frames as clean_frames
from .cleaning import flag_frames as flag_frames
from .cleaning import tracking_timeline as tracking_timeline
from .clock import ClockEstimate as ClockEstimate
from .clock import ClockModel as ClockModel
from .clock import estimate_clock as estimate_clock
from .cube import CUBE_EDGES as CUBE_EDGES
from .cube import HAND_CUBE_TIP as HAND_CUBE_TIP
from .cube import TIP_KEYPOINTS as TIP_KEYPOINTS
from .cube import boxes_from_corners as boxes_from_corners
from .cube import cube_from_box as cube_from_box
from .cube import hand_cube_from_metadata as hand_cube_from_metadata
from .cube import orientation_from_keypoints as orientation_from_keypoints
from .cube import project_points as project_points
from .handeye import HandEyeResult as HandEyeResult
from .handeye import pose_error as pose_error
from .handeye import solve_hand_eye as solve_hand_eye
from .labels import Calibrations as Calibrations
from .labels import FrameLabels as FrameLabels
from .labels import compute_labels as compute_labels
from .labels import eq2 as eq2
from .tip import TipResult as TipResult
from .tip import calibrate_tip as calibrate_tip
