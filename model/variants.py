"""The registry of SSD-AF variants (§5.4-5.5): each defined once, by its field components.

A variant is a ``VariantSpec``: its name, the paper's title, whether it sees the stereo pair,
and the list of field components (``model.fields.FieldComponent``) that own its fields'
encoding, decoding, loss, lifting and figures. Everything else (which cameras have a tip,
whether there is a 3D tip or an orientation) is read from the components.

``build(config)`` returns the network with its separate callables (coders, loss,
post-processing); ``VARIANTS`` maps a variant name to its spec, which builds it when called:
``VARIANTS["stereo3d"](ModelConfig("stereo3d"))``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from torch import Tensor

from inspector.errors import ModelError

from .anchors import AnchorConfig, DefaultBoxGenerator
from .coders import (
    AxisBinCoder,
    BoxCoder,
    EulerCoder,
    FieldCoder,
    FieldComponent,
    KeypointCoder,
    OrientationBinCoder,
    QuatCoder,
    RayAxisBinCoder,
    StereoTipCoder,
    UVZCoder,
)
from .loss import SSDAFLoss
from .matcher import SSDMatcher
from .postprocess import PostProcessor
from .ssd import SSDAF, build_backbone

__all__ = [
    "ModelConfig",
    "SSDAFParts",
    "VARIANTS",
    "VariantSpec",
    "build",
    "variant_names",
    "variant_title",
]


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild a model (stored in checkpoints).

    Attributes:
        variant: registry name ("2d", "stereo3d", ...).
        image_size: (height, width) of the network input, pixels (the paper: 240 x 320).
        depth_multiplier: MobileNet width multiplier (0.25).
        anchors: default-box configuration.
        num_keypoints: keypoints per image of the MultiplePoint variant.
        vote_iou: box voting of the position fields in post-processing (0: off; see
            ``PostProcessor``); chosen on validation users for a bundle.
    """

    variant: str
    image_size: tuple[int, int] = (240, 320)
    depth_multiplier: float = 0.25
    anchors: AnchorConfig = field(default_factory=AnchorConfig)
    num_keypoints: int = 4
    vote_iou: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "variant": self.variant,
            "image_size": list(self.image_size),
            "depth_multiplier": self.depth_multiplier,
            "anchors": self.anchors.to_dict(),
            "num_keypoints": self.num_keypoints,
            "vote_iou": self.vote_iou,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ModelConfig:
        try:
            return cls(
                variant=str(d["variant"]),
                image_size=(int(d["image_size"][0]), int(d["image_size"][1])),
                depth_multiplier=float(d["depth_multiplier"]),
                anchors=AnchorConfig.from_dict(d["anchors"]),
                num_keypoints=int(d.get("num_keypoints", 4)),
                vote_iou=float(d.get("vote_iou", 0.0)),
            )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ModelError(f"model config is malformed ({exc!r})", field="config") from exc


@dataclass
class SSDAFParts:
    """A built variant: the network and its separate callables.

    Attributes:
        config: the configuration it was built from.
        title: the paper's name ("SSD-AF-Stereo3D").
        stereo: True when the input stacks both images as 2 channels.
        model: the network (``forward`` -> ``SSDAFOutput``).
        box_coder, field_coder: encode / decode box and fields (``field_coder.components``
            own each group of fields).
        loss: ``loss(outputs, targets, anchors)`` -> ``LossOutput``.
        postprocess: ``postprocess(outputs, anchors, top_k=...)`` -> list of ``Detections``.
    """

    config: ModelConfig
    title: str
    stereo: bool
    model: SSDAF
    box_coder: BoxCoder
    field_coder: FieldCoder
    loss: SSDAFLoss
    postprocess: PostProcessor

    @property
    def anchors(self) -> Tensor:
        """(A, 4) float32 default boxes (cx, cy, w, h), pixels of the network input."""
        return self.model.anchors

    @property
    def components(self) -> list[FieldComponent]:
        return self.field_coder.components

    @property
    def has_z(self) -> bool:
        """The variant gives a 3D tip (a component predicts the position)."""
        return any(c.predicts_position for c in self.components)

    @property
    def has_orientation(self) -> bool:
        """The variant gives the tip's orientation in cam0."""
        return any(c.predicts_orientation for c in self.components)

    @property
    def cams(self) -> tuple[int, ...]:
        """Cameras whose tip pixel the variant predicts, sorted."""
        return tuple(sorted({c for comp in self.components for c in comp.tip_cams}))


@dataclass(frozen=True)
class VariantSpec:
    """One variant, defined in one place.

    Attributes:
        name: registry name ("stereo3d").
        title: the paper's name ("SSD-AF-Stereo3D").
        stereo: the input stacks cam0 and cam1 as two channels.
        components: builds the field components from the configuration.
        doc: one line on what it is.
    """

    name: str
    title: str
    stereo: bool
    components: Callable[[ModelConfig], list[FieldComponent]]
    doc: str = ""

    def __call__(self, config: ModelConfig) -> SSDAFParts:
        return _assemble(config, self)


def _assemble(config: ModelConfig, spec: VariantSpec) -> SSDAFParts:
    in_ch = 2 if spec.stereo else 1
    field_coder = FieldCoder(spec.components(config))
    box_coder = BoxCoder()
    model = SSDAF(
        build_backbone(in_ch, config.depth_multiplier),
        DefaultBoxGenerator(config.anchors),
        field_coder.num_fields,
        image_size=config.image_size,
        in_channels=in_ch,
    )
    return SSDAFParts(
        config=config,
        title=spec.title,
        stereo=spec.stereo,
        model=model,
        box_coder=box_coder,
        field_coder=field_coder,
        loss=SSDAFLoss(box_coder, field_coder, SSDMatcher(0.5)),
        postprocess=PostProcessor(
            box_coder, field_coder, image_size=config.image_size, vote_iou=config.vote_iou
        ),
    )


def _uvz(config: ModelConfig, cam: int, *, with_z: bool = True) -> UVZCoder:
    return UVZCoder(
        f"tip{cam}",
        3 if with_z else 2,
        "smooth_l1",
        cam=cam,
        with_z=with_z,
        image_height=float(config.image_size[0]),
    )


def _stereo_tip(config: ModelConfig) -> StereoTipCoder:
    return StereoTipCoder("stereo_tip", 8, "smooth_l1", image_height=float(config.image_size[0]))


def _quat_per_cam(config: ModelConfig) -> list[FieldComponent]:
    comps: list[FieldComponent] = []
    for cam in (0, 1):
        comps += [_uvz(config, cam), QuatCoder(f"q{cam}", 4, "smooth_l1", cam=cam)]
    return comps


def _euler_per_cam(config: ModelConfig) -> list[FieldComponent]:
    comps: list[FieldComponent] = []
    for cam in (0, 1):
        comps += [_uvz(config, cam), EulerCoder(f"ypr{cam}", 3, "smooth_l1", cam=cam)]
    return comps


def _bins(b: int, *, with_uvz: bool) -> Callable[[ModelConfig], list[FieldComponent]]:
    def components(config: ModelConfig) -> list[FieldComponent]:
        comps: list[FieldComponent] = [_uvz(config, 0)] if with_uvz else []
        comps.append(OrientationBinCoder("bins", b**3, "bce", bins_per_axis=b))
        return comps

    return components


def _keypoints(config: ModelConfig) -> list[FieldComponent]:
    n = config.num_keypoints
    return [
        KeypointCoder(
            f"keypoints{cam}",
            3 * n,
            "smooth_l1",
            cam=cam,
            num_points=n,
            image_height=float(config.image_size[0]),
        )
        for cam in (0, 1)
    ]


def _axis_bins() -> AxisBinCoder:
    return AxisBinCoder("axis_bins", 60, "bce", bins=20)


def _ray_bins() -> RayAxisBinCoder:
    return RayAxisBinCoder("ray_axis_bins", 60, "bce", bins=20)


_SPECS = [
    VariantSpec("2d", "SSD-AF-2D", False, lambda c: [_uvz(c, 0, with_z=False)],
                "one image, tip (t_u, t_v)"),
    VariantSpec("3d", "SSD-AF-3D", False, lambda c: [_uvz(c, 0)],
                "one image, tip (t_u, t_v, t_z)"),
    VariantSpec("stereo3d", "SSD-AF-Stereo3D", True, lambda c: [_uvz(c, 0), _uvz(c, 1)],
                "stacked pair, (t_u, t_v, t_z) for each image (6 fields)"),
    VariantSpec("stereo6d-quat", "SSD-AF-Stereo6D-Quat", True, _quat_per_cam,
                "stacked pair, (t_u, t_v, t_z, qx, qy, qz, qw) per image (14 fields)"),
    VariantSpec("stereo6d-euler", "SSD-AF-Stereo6D-Euler", True, _euler_per_cam,
                "stacked pair, (t_u, t_v, t_z, yaw, pitch, roll) per image (12 fields)"),
    VariantSpec("binned27", "SSD-AF-Binned-27", False, _bins(3, with_uvz=False),
                "one image, 27 orientation cells (3 per Euler axis)"),
    VariantSpec("binned512", "SSD-AF-Binned-512", False, _bins(8, with_uvz=False),
                "one image, 512 orientation cells (8 per Euler axis)"),
    VariantSpec("3d-binned27", "SSD-AF-3D-Binned-27", False, _bins(3, with_uvz=True),
                "one image, 27 cells plus (t_u, t_v, t_z)"),
    VariantSpec("3d-binned512", "SSD-AF-3D-Binned-512", False, _bins(8, with_uvz=True),
                "one image, 512 cells plus (t_u, t_v, t_z)"),
    VariantSpec("3d-axisbinned", "SSD-AF-3D-AxisBinned", False,
                lambda c: [_uvz(c, 0), _axis_bins()],
                "one image, (t_u, t_v, t_z) plus 20 bins for each of yaw, pitch, roll"),
    VariantSpec("3d-raybinned", "SSD-AF-3D-RayBinned", False,
                lambda c: [_uvz(c, 0), _ray_bins()],
                "one image, (t_u, t_v, t_z) plus 20 bins per axis of the orientation relative "
                "to the tip's ray (the paper's future work)"),
    VariantSpec("multipoint", "SSD-AF-MultiplePoint", True, _keypoints,
                "stacked pair, (t_u, t_v, t_z) of 4 keypoints per image (24 fields)"),
    VariantSpec("stereo-tri", "SSD-AF-StereoTri", True, lambda c: [_stereo_tip(c)],
                "stacked pair, cam0 tip, its shift to cam1 and its range with uncertainties; "
                "depth triangulated through the rig and fused with the range"),
    VariantSpec("stereo-tri-raybinned", "SSD-AF-StereoTri-RayBinned", True,
                lambda c: [_stereo_tip(c), _ray_bins()],
                "stereo-tri plus 20 bins per axis of the ray-relative orientation"),
]  # fmt: skip

VARIANTS: dict[str, VariantSpec] = {s.name: s for s in _SPECS}


def variant_names() -> list[str]:
    return list(VARIANTS)


def variant_title(name: str) -> str:
    """The paper's title of a registered variant (without building it).

    Raises:
        ModelError: not in the registry.
    """
    return _spec(name).title


def _spec(name: str) -> VariantSpec:
    try:
        return VARIANTS[name]
    except KeyError:
        raise ModelError(
            f"unknown variant {name!r}; expected one of {', '.join(VARIANTS)}", field="variant"
        ) from None


def build(config: ModelConfig | str, **overrides: Any) -> SSDAFParts:
    """Builds a variant from its configuration (or its name, with default settings).

    Raises:
        ModelError: the variant is not in the registry.
    """
    if isinstance(config, str):
        config = ModelConfig(config)
    if overrides:
        config = replace(config, **overrides)
    return _spec(config.variant)(config)
