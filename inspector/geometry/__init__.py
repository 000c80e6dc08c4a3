"""Geometry: rigid transforms, fisheye (Kannala-Brandt, Fisheye624) and pinhole cameras behind one
camera interface (``CameraModel``), the stereo rig, rectification.

No I/O and no viewer imports. Library conventions (quaternion order, wire formats) are converted
only in ``inspector.geometry.conventions``.
"""

from __future__ import annotations

from .camera import CameraModelError as CameraModelError
from .camera import FisheyeCamera as FisheyeCamera
from .camera import PinholeCamera as PinholeCamera
from .camera_model import FISHEYE_MODELS as FISHEYE_MODELS
from .camera_model import CameraModel as CameraModel
from .camera_model import camera_from_dict as camera_from_dict
from .camera_model import fisheye_from_dict as fisheye_from_dict
from .conventions import T_from_foxglove_pose as T_from_foxglove_pose
from .conventions import T_from_list as T_from_list
from .conventions import T_from_rerun as T_from_rerun
from .conventions import T_from_viser as T_from_viser
from .conventions import T_to_list as T_to_list
from .conventions import camera_from_foxglove_calibration as camera_from_foxglove_calibration
from .conventions import foxglove_calibration_from_camera as foxglove_calibration_from_camera
from .conventions import foxglove_pose_from_T as foxglove_pose_from_T
from .conventions import q_wxyz_from_q_xyzw as q_wxyz_from_q_xyzw
from .conventions import q_xyzw_from_q_wxyz as q_xyzw_from_q_wxyz
from .conventions import rerun_from_T as rerun_from_T
from .conventions import viser_from_T as viser_from_T
from .fisheye624 import Fisheye624Camera as Fisheye624Camera
from .fisheye624 import default_theta_max as default_theta_max
from .rectify import PinholeRemap as PinholeRemap
from .rectify import StereoRectification as StereoRectification
from .rectify import pinhole_view as pinhole_view
from .rectify import rectify_image as rectify_image
from .rectify import remap_tables as remap_tables
from .rectify import stereo_rectify as stereo_rectify
from .rig import StereoProjection as StereoProjection
from .rig import StereoRig as StereoRig
from .rig import Triangulation as Triangulation
from .rig import default_camera as default_camera
from .rig import default_rig as default_rig
from .rig import default_T_headset_cam0 as default_T_headset_cam0
from .rig import default_T_headset_cam1 as default_T_headset_cam1
from .transforms import PoseSamples as PoseSamples
from .transforms import R_from_q_wxyz as R_from_q_wxyz
from .transforms import R_from_q_xyzw as R_from_q_xyzw
from .transforms import R_from_rotvec as R_from_rotvec
from .transforms import R_from_ypr as R_from_ypr
from .transforms import T_from_q_wxyz_t as T_from_q_wxyz_t
from .transforms import T_from_q_xyzw_t as T_from_q_xyzw_t
from .transforms import angular_velocity as angular_velocity
from .transforms import interpolate_poses as interpolate_poses
from .transforms import interpolation_valid as interpolation_valid
from .transforms import q_wxyz_from_R as q_wxyz_from_R
from .transforms import q_xyzw_from_R as q_xyzw_from_R
from .transforms import q_xyzw_t_from_T as q_xyzw_t_from_T
from .transforms import rotation_angle as rotation_angle
from .transforms import rotvec_from_R as rotvec_from_R
from .transforms import se3 as se3
from .transforms import se3_apply as se3_apply
from .transforms import se3_inverse as se3_inverse
from .transforms import skew as skew
from .transforms import ypr_from_R as ypr_from_R
