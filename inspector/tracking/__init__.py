"""From per-frame detections to a 6-DoF track of the controller tip (paper §1, §6).

SSD-AF predicts every frame on its own; this package fuses its detections with the controller
IMU (``/imu/controller``, tip frame) and the headset IMU (``/imu/headset``, cam0 frame), both
200 Hz on the camera clock, into the tip's pose in cam0 with its covariance, frame by frame.

Why an error-state Kalman filter (ESKF) on SO(3) x R^n, with an RTS smoother for the offline
track: the product is an online tracker, so the primary estimate must be causal and cost a
small, bounded time per frame; an ESKF does that with a 3-parameter rotation error (no
quaternion constraint to maintain) and the IMU as its process model, as visual-inertial
odometry does (MSCKF, OpenVINS). The smoothed (offline) track is the Rauch-Tung-Striebel pass
over the same filter's stored priors, posteriors and transitions: no second model to keep
consistent with the first. A factor-graph smoother (iSAM2 / GTSAM) would re-linearise and be
somewhat more accurate offline, at the price of a dependency and no causal mode of its own.

What the tracker reads, and why that is legitimate at inference time: the detections, the
images' timestamps, the rig calibration and the two IMUs — all on the headset and controller.
It never reads the Vicon (``/vicon/*``), the labels or the simulator's truth: the tip is tracked
*relative to the moving camera* (``motion``), where gravity cancels between the two
accelerometers, so no headset pose in a world frame is needed (a product headset's own SLAM pose
could replace the headset gyro integration; captures carry none).

Modules: ``inputs`` (what the tracker consumes), ``measurement`` (a detection as a 3D point with
its ray-frame covariance; network depth fused with the stereo depth of its two pixels),
``box`` (the detected box's offsets from the tip pixel as an orientation measurement),
``state`` (nominal and error state), ``motion`` (IMU preintegration and the constant-velocity
fallback), ``filter`` (one ESKF: predict, associate, gate, update), ``tracker`` (start, heading,
refinement, restarts, statuses: the causal run), ``rts`` and ``smoother`` (the offline track),
``result`` (per-frame estimates), ``streams`` (inputs from open readers), ``output`` (the track
as prediction records). Pure numpy: no viewer, and no file is opened here.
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
