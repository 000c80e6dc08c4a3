"""What to simulate: ``SynthConfig`` and the image-size parser."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

from inspector.errors import InputError

from . import calibration as cal
from .controller import get_controller
from .lighting import get_lighting
from .markers import check_marker_mode
from .patterns import pattern_info
from .users import get_user

MAX_FRAMES = 10_000_000


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480).

    Raises:
        InputError: not WIDTHxHEIGHT with positive multiples of 16 up to 4096.
    """
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise InputError(
            f"size {text!r}: expected WIDTHxHEIGHT, e.g. 640x480", field="size"
        ) from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096) or w % 16 or h % 16:
        raise InputError(
            f"size {text!r}: width and height must be multiples of 16 in 16..4096", field="size"
        )
    return w, h


@dataclass(frozen=True)
class SynthConfig:
    """What to simulate.

    Attributes:
        user: 1..20. pattern: one of ``PATTERNS``. controller: v1, v2 or v3.
        frames: number of stereo pairs (>= 0). seed: any non-negative int.
        size: (width, height) of the images; the rig is the default rig scaled to it.
        lighting: a name of ``LIGHTINGS``, or None to draw one from the seed.
        calibration_only: write only the calibration captures (kind ``calibration``).
        image_format: ``png``, ``jpeg`` or ``raw`` (``foxglove.RawImage`` mono8, zstd chunks).
        handeye_views: views of the hand-eye capture (24; fewer only for quick tests).
        markers: ``as-captured`` (occluded by the hand as in the paper's capture), ``always``
            (every marker in front of the camera drawn) or ``never`` (none drawn); see
            :mod:`inspector.synth.markers`.
    """

    user: int = 1
    pattern: str = "pointing"
    controller: str = "v1"
    frames: int = 300
    seed: int = 0
    size: tuple[int, int] = (640, 480)
    lighting: str | None = None
    calibration_only: bool = False
    image_format: str = "png"
    handeye_views: int = cal.HANDEYE_VIEWS
    markers: str = "as-captured"

    def validate(self) -> None:
        """Raises InputError for any unusable field."""
        get_user(self.user)
        pattern_info(self.pattern)
        get_controller(self.controller)
        if self.lighting is not None:
            get_lighting(self.lighting)
        if (
            isinstance(self.frames, bool)
            or not isinstance(self.frames, int)
            or not (0 <= self.frames <= MAX_FRAMES)
        ):
            raise InputError(
                f"frames must be an integer in 0..{MAX_FRAMES}, got {self.frames!r}", field="frames"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(
                f"seed must be a non-negative integer, got {self.seed!r}", field="seed"
            )
        parse_size(f"{self.size[0]}x{self.size[1]}")
        if (
            isinstance(self.handeye_views, bool)
            or not isinstance(self.handeye_views, int)
            or not (3 <= self.handeye_views <= 200)
        ):
            raise InputError(
                f"handeye views must be an integer in 3..200, got {self.handeye_views!r}",
                field="handeye_views",
            )
        check_marker_mode(self.markers)
        if self.image_format not in ("png", "jpeg", "raw"):
            raise InputError(
                f"image format {self.image_format!r}: expected png, jpeg or raw",
                field="image_format",
            )

    def key(self) -> str:
        """Canonical text of the configuration (the sequence id is derived from it).

        ``markers`` enters only when it is not the default, so that an as-captured capture keeps
        the id it had before the option existed, and its ``always`` / ``never`` twins get ids of
        their own.
        """
        d = asdict(self)
        if d["markers"] == "as-captured":
            del d["markers"]
        return json.dumps(d, sort_keys=True)
