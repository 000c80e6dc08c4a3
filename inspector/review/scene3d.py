"""The review page's 3D view for one tab: scene nodes made once, updated for every frame.

All in cam0's frame (metres, OpenCV axes, so the scene's up is -y): cam0's axes and frustum,
the labelled tip (green dot) with the hand cube and the labelled tip trajectory of the
neighbouring frames, the predicted tip (orange diamond) with the predicted cube and the error
vector (red) between the two tips. Nodes that have nothing to show for a frame are hidden, not
removed; the camera is aimed at the labelled tip once per item (the reviewer may orbit while
stepping through frames). The aim is sent at once (viser calls ``on_client_connect`` only after
the browser's first camera message, so the camera can be set from the moment the scene is built;
waiting for a later camera message raced with the browser, whose reply could come before the tab
listened) and again on each camera report until the browser reports it (a page still setting up
its own view could override it), at most ``_MAX_REAIMS`` times per item.
"""

from __future__ import annotations

import numpy as np
import viser
from numpy.typing import NDArray

from inspector.geometry.conventions import viser_from_T
from inspector.views.overlays import HAND_CUBE_CORNERS_TIP
from inspector.views.style import ERROR_COLOR, GT_STYLE

from .render import PRED, cube_segments

#: Where the camera looks from, relative to the labelled tip (metres in cam0).
AIM_OFFSET = np.array([0.25, -0.2, -0.35])
_EMPTY_SEGMENTS = np.zeros((1, 2, 3), np.float32)
_ORIGIN = np.zeros((1, 3), np.float32)
_MAX_REAIMS = 5


class ReviewScene:
    """The 3D nodes of one tab (``client.scene``), made hidden at construction.

    Args:
        client: the tab.
    """

    def __init__(self, client: viser.ClientHandle) -> None:
        self._client = client
        scene = client.scene
        scene.set_up_direction("-y")  # cam0 frame: y down
        wxyz, pos = viser_from_T(np.eye(4))
        self.cam0 = scene.add_frame("/cam0", axes_length=0.05, axes_radius=0.002, visible=False)
        self.frustum = scene.add_camera_frustum(
            "/cam0/frustum", fov=np.deg2rad(120), aspect=4 / 3, scale=0.05, wxyz=wxyz, position=pos
        )
        self.gt_tip = scene.add_point_cloud(
            "/gt_tip",
            _ORIGIN,
            np.array([GT_STYLE.color], np.uint8),
            point_size=0.006,
            point_shape="circle",
            visible=False,
        )
        self.gt_trajectory = scene.add_line_segments(
            "/gt_trajectory", _EMPTY_SEGMENTS, GT_STYLE.color, thickness=0.002, visible=False
        )
        self.gt_cube = scene.add_line_segments(
            "/gt_cube", _EMPTY_SEGMENTS, GT_STYLE.color, thickness=0.002, visible=False
        )
        self.pred_cube = scene.add_line_segments(
            "/pred_cube", _EMPTY_SEGMENTS, PRED, thickness=0.002, visible=False
        )
        self.pred_tip = scene.add_point_cloud(
            "/pred_tip",
            _ORIGIN,
            np.array([PRED], np.uint8),
            point_size=0.006,
            point_shape="diamond",
            visible=False,
        )
        self.error = scene.add_line_segments(
            "/error", _EMPTY_SEGMENTS, ERROR_COLOR, thickness=0.003, visible=False
        )
        self._aimed_item: int | None = None
        self._aim: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
        self._reaims = 0

    def hide(self) -> None:
        """Nothing to show (empty queue, no label): every node hidden."""
        for h in (
            self.cam0,
            self.gt_tip,
            self.gt_trajectory,
            self.gt_cube,
            self.pred_cube,
            self.pred_tip,
            self.error,
        ):
            h.visible = False

    def update(
        self,
        *,
        item_id: int,
        T_cam0_tip: NDArray[np.float64] | None,
        trajectory: list[NDArray[np.float64]],
        pred_tip_cam0_m: NDArray[np.float64] | None,
        T_pred: NDArray[np.float64] | None,
        corners_tip: NDArray[np.float64] = HAND_CUBE_CORNERS_TIP,
    ) -> None:
        """Show one frame.

        Args:
            item_id: the item on screen (the camera is aimed once per item).
            T_cam0_tip: (4, 4) the label's tip pose in cam0, or None (no label: all hidden).
            trajectory: (3,) labelled tip positions of the neighbouring frames, metres in cam0.
            pred_tip_cam0_m: (3,) the predicted tip, metres in cam0, or None.
            T_pred: (4, 4) pose of the predicted cube (:func:`render.pred_T_cam0_tip`), or None.
            corners_tip: (8, 3) the recording's cube, metres, tip frame.
        """
        if T_cam0_tip is None:
            self.hide()
            return
        gt = np.asarray(T_cam0_tip, np.float64)[:3, 3]
        self.cam0.visible = True
        self.gt_tip.points = gt[None].astype(np.float32)
        self.gt_tip.visible = True
        self.gt_cube.points = cube_segments(T_cam0_tip, corners_tip)
        self.gt_cube.visible = True
        if len(trajectory) >= 2:
            t = np.asarray(trajectory, np.float32)
            self.gt_trajectory.points = np.stack([t[:-1], t[1:]], 1)
        self.gt_trajectory.visible = len(trajectory) >= 2
        if T_pred is not None:
            self.pred_cube.points = cube_segments(T_pred, corners_tip)
        self.pred_cube.visible = T_pred is not None
        ok = pred_tip_cam0_m is not None and bool(np.isfinite(pred_tip_cam0_m).all())
        if ok:
            assert pred_tip_cam0_m is not None
            p = np.asarray(pred_tip_cam0_m, np.float32)
            self.pred_tip.points = p[None]
            self.error.points = np.stack([gt.astype(np.float32), p])[None]
        self.pred_tip.visible = ok
        self.error.visible = ok
        if self._aimed_item != item_id:
            self._aimed_item = item_id
            self._aim, self._reaims = (gt + AIM_OFFSET, gt), 0
            self._apply_aim()

    def camera_reported(self) -> None:
        """The browser reported its camera: the aim is done once it shows, else sent again."""
        if self._aim is None:
            return
        if np.allclose(self._client.camera.look_at, self._aim[1], atol=1e-4) or (
            self._reaims >= _MAX_REAIMS
        ):
            self._aim = None
            return
        self._reaims += 1
        self._apply_aim()

    def _apply_aim(self) -> None:
        if self._aim is None:
            return
        position, look_at = self._aim
        # viser moves look_at along with position, so position goes first.
        self._client.camera.position = position
        self._client.camera.look_at = look_at
