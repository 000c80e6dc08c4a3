"""Views of sequences, labels and predictions: Rerun (``rerun_log``, ``rerun_blueprint``) and
viser (``viser_app``), from overlays computed with the project's fisheye model (``overlays``,
``scene``). Views never open a file: ``source`` turns open readers into ``FrameInput``s.

Only the viewer-free modules are re-exported here, so that importing them does not import
rerun or viser.
"""

from __future__ import annotations

from .inputs import FrameInput as FrameInput
from .inputs import PredictionSource as PredictionSource
from .inputs import SequenceInfo as SequenceInfo
from .overlays import HAND_CUBE_CORNERS_TIP as HAND_CUBE_CORNERS_TIP
from .overlays import HAND_CUBE_EDGES as HAND_CUBE_EDGES
from .overlays import CubeOverlay as CubeOverlay
from .overlays import hand_cube_overlay as hand_cube_overlay
from .overlays import project_polylines as project_polylines
from .overlays import unproject_uvz as unproject_uvz
from .scene import FrameScene as FrameScene
from .scene import build_frame_scene as build_frame_scene
from .style import GT_STYLE as GT_STYLE
from .style import LayerStyle as LayerStyle
from .style import prediction_style as prediction_style
