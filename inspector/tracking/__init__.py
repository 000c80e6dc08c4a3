"""From per-frame detections to a 6-DoF track: an error-state Kalman filter fusing SSD-AF's tip
with the controller and headset IMUs, causal (online) and smoothed (RTS, offline).

Pure numpy: no viewer and no file is opened here (``streams`` reads through readers the caller
opened; ``output`` makes records the caller writes). See ``tracker`` for the algorithm and why it
is built this way, ``motion`` for the relative kinematics, ``filter`` for the measurements.
"""

from .filter import TipFilter as TipFilter
from .inputs import Candidate as Candidate
from .inputs import ImuSeries as ImuSeries
from .inputs import TrackInputs as TrackInputs
from .measurement import Measurement as Measurement
from .measurement import measurements as measurements
from .measurement import ray_covariance as ray_covariance
from .motion import ConstantVelocityMotion as ConstantVelocityMotion
from .motion import ImuMotion as ImuMotion
from .output import track_metadata as track_metadata
from .output import track_name as track_name
from .output import track_records as track_records
from .params import TrackerParams as TrackerParams
from .result import TrackEstimate as TrackEstimate
from .result import TrackResult as TrackResult
from .smoother import smooth as smooth
from .streams import TrackSource as TrackSource
from .streams import read_track_inputs as read_track_inputs
from .tracker import CausalTracker as CausalTracker
from .tracker import TrackRun as TrackRun
from .tracker import run_causal as run_causal
