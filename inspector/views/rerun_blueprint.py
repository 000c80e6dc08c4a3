"""The default Rerun blueprint of a sequence view (entity paths as in ``rerun_log``).

Layout: the two raw fisheye images with their overlays and the rectified pinhole view of cam0
on top; the 3D scene, the time series and the text panel below; the cleaning lanes at the
bottom. The model-debugging layer (``cam*/debug``) is present but hidden: switch it on with the
eye icon in a fisheye view's entity list.

The fisheye views show only their own roots (``cam0/**``, ``cam1/**``), which hold no
``Pinhole``, so Rerun never projects 3D entities through its distortion-free pinhole into a
fisheye image (rerun issue #2315). The rectified view is a true pinhole camera: there the 3D
entities of ``world`` are projected by Rerun, correctly.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb
from rerun.encodings import EntityPathLike

from .inputs import PredictionSource
from .rerun_log import CAMERAS
from .rerun_static import ORIENTATION_TEXT
from .style import prediction_style

__all__ = ["default_blueprint"]


def _fisheye_view(cam: str, debug_keys: Sequence[str]) -> rrb.Spatial2DView:
    hidden: dict[EntityPathLike, rrb.EntityBehavior] = {
        f"{cam}/debug/{k}": rrb.EntityBehavior(visible=False) for k in debug_keys
    }
    # The audit's painted-out image has a view of its own; here it would cover the original.
    hidden[f"{cam}/inpainted"] = rrb.EntityBehavior(visible=False)
    if debug_keys:
        hidden[f"{cam}/debug"] = rrb.EntityBehavior(visible=False)
    return rrb.Spatial2DView(
        origin=cam,
        contents=f"{cam}/**",
        name=f"{cam} fisheye (overlays: project's camera model)",
        overrides=hidden or None,
    )


def default_blueprint(
    sources: Sequence[PredictionSource] = (), *, rectified: bool = True, audit: bool = False
) -> rrb.Blueprint:
    """The blueprint sent with every sequence view.

    Args:
        sources: the prediction files (one colour and one series each).
        rectified: include the rectified cam0 view (when the logger logged it).
        audit: add the marker audit's panels (``audit_rerun``'s ``audit/*`` entities: verdict,
            the markers' effect against its null, IG against the null disks; the heatmaps are
            under ``cam*/ig`` and show in the fisheye views; cam0 with the markers painted out
            gets a view of its own).
    """
    keys = [prediction_style(i, s.name).key for i, s in enumerate(sources)]
    images: list[rrb.View] = [_fisheye_view(cam, keys) for cam in CAMERAS]
    if audit:
        images.append(
            rrb.Spatial2DView(
                origin="cam0",
                contents=["$origin/inpainted", "$origin/ig/markers", "$origin/ig/null_disks"],
                name="cam0, markers painted out (audit)",
            )
        )
    if rectified:
        images.append(
            rrb.Spatial2DView(
                origin="world/cam0/rect",
                contents=[
                    "$origin/**",
                    "/world/cam0/tip/**",
                    "/world/cam0/gt_tip",
                    *[f"/world/cam0/{k}/**" for k in keys],
                ],
                name="cam0 rectified (pinhole: 3D projected by Rerun)",
            )
        )
    space = rrb.Spatial3DView(
        origin="world",
        contents=["world/**"],
        name="3D (Vicon frame)",
    )
    # Orientation: the error series, or where no source gives one the words saying so (an
    # empty plot reads as a bug); mixed sources get both.
    unoriented = [src for src in sources if not src.orientation]
    orientation: list[rrb.View] = []
    if len(unoriented) < len(sources) or not sources:
        orientation += [
            rrb.TimeSeriesView(origin="metrics/orient_err_deg", name="orientation error (deg)"),
            rrb.TimeSeriesView(origin="metrics/ypr_err_rad", name="yaw / pitch / roll error (rad)"),
        ]
    if unoriented:
        orientation.append(
            rrb.TextDocumentView(origin=ORIENTATION_TEXT, name="orientation: not predicted")
        )
    series = rrb.Tabs(
        rrb.TimeSeriesView(origin="metrics/error_3d_mm", name="3D error (mm)"),
        rrb.TimeSeriesView(origin="metrics/uv_err_px", name="uv error (px)"),
        *orientation,
        rrb.TimeSeriesView(origin="metrics/score", name="score"),
        rrb.TimeSeriesView(origin="metrics/stereo", name="stereo consistency"),
        rrb.TimeSeriesView(origin="metrics/track_sigma_mm", name="track uncertainty (mm)"),
        rrb.TimeSeriesView(origin="metrics/label_error", name="label-error probability"),
        *(
            [
                rrb.TimeSeriesView(origin="audit/effect/tip_uv_px", name="markers: tip uv (px)"),
                rrb.TimeSeriesView(origin="audit/effect/score", name="markers: score"),
                rrb.TimeSeriesView(origin="audit/effect/tip_xyz_mm", name="markers: xyz (mm)"),
                rrb.TimeSeriesView(origin="audit/ig_vs_null", name="IG on markers / null"),
            ]
            if audit
            else []
        ),
    )
    text = rrb.Tabs(
        rrb.TextDocumentView(origin="info/summary", name="summary"),
        rrb.TextDocumentView(origin="info/sequence", name="sequence"),
        rrb.TextDocumentView(origin="info/calibration", name="calibration"),
        rrb.TextDocumentView(origin="info/legend", name="legend"),
        *(
            [
                rrb.TextDocumentView(origin="audit/verdict", name="audit verdict"),
                rrb.TextDocumentView(origin="audit/frame", name="audit frame"),
            ]
            if audit
            else []
        ),
    )
    lanes = rrb.StateTimelineView(origin="flags", name="cleaning flags")
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(*images),
            rrb.Horizontal(space, series, text, column_shares=[2, 2, 1]),
            lanes,
            row_shares=[3, 3, 1],
        ),
        # Paused: a live viewer stays on the first frame while the rest streams in (following
        # the stream would run it through frames as they arrive).
        rrb.TimePanel(expanded=True, play_state="paused"),
        collapse_panels=False,
    )
