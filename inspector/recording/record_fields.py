"""Field parsers and writers shared by the typed records (:mod:`inspector.recording.records`).

Every parser names the field it reads: a missing or malformed value raises
:class:`RecordFieldError` with the field's dotted path, which the record classes wrap with the
file, topic and frame (:func:`wrap`). JSON writers map NaN to ``null``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from inspector.errors import RecordingError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Largest deviation of a label's rotation from orthonormal that is still a rigid transform.
RIGID_TOL = 1e-5


class RecordFieldError(ValueError):
    """A record field is missing or malformed (``field`` is its dotted path in the record)."""

    def __init__(self, field: str, detail: str) -> None:
        self.field = field
        self.detail = detail
        super().__init__(f"field {field!r}: {detail}")


# -- parsing helpers (every one names the field it reads) ----------------------------------------


def finite_or_nan(value: Any, name: str) -> float:
    """A JSON number, or NaN for null; NaN/inf tokens, bools and strings are refused."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise RecordFieldError(name, f"expected a number or null, got {show(value)}")
    v = float(value)
    if not math.isfinite(v):
        raise RecordFieldError(name, f"expected a finite number, got {value!r}")
    return v


def number(value: Any, name: str) -> float:
    if value is None:
        raise RecordFieldError(name, "expected a number, got null")
    return finite_or_nan(value, name)


def integer(value: Any, name: str, *, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise RecordFieldError(name, f"expected an integer, got {show(value)}")
    if minimum is not None and value < minimum:
        raise RecordFieldError(name, f"expected an integer >= {minimum}, got {value}")
    return int(value)


def boolean(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise RecordFieldError(name, f"expected true or false, got {show(value)}")
    return value


def array(value: Any, shape: tuple[int, ...], name: str, *, nullable_items: bool) -> FloatArray:
    """A nested list of numbers of ``shape`` (-1: any length); null items become NaN."""
    if not isinstance(value, list | tuple):
        raise RecordFieldError(
            name, f"expected a list of shape {shape_text(shape)}, got {show(value)}"
        )
    if len(shape) == 1:
        if shape[0] >= 0 and len(value) != shape[0]:
            raise RecordFieldError(name, f"expected {shape[0]} numbers, got {len(value)}")
        read = finite_or_nan if nullable_items else number
        return np.array([read(v, f"{name}[{i}]") for i, v in enumerate(value)], dtype=np.float64)
    if shape[0] >= 0 and len(value) != shape[0]:
        raise RecordFieldError(name, f"expected {shape[0]} rows, got {len(value)}")
    rows = [
        array(v, shape[1:], f"{name}[{i}]", nullable_items=nullable_items)
        for i, v in enumerate(value)
    ]
    if not rows:
        return np.zeros((0, *shape[1:]), dtype=np.float64)
    return np.stack(rows)


def optional_array(value: Any, shape: tuple[int, ...], name: str) -> FloatArray | None:
    """``null`` or a fully finite array of ``shape``."""
    if value is None:
        return None
    return array(value, shape, name, nullable_items=False)


def bools(value: Any, n: int | None, name: str) -> BoolArray:
    if not isinstance(value, list | tuple) or (n is not None and len(value) != n):
        want = "a list of booleans" if n is None else f"a list of {n} booleans"
        raise RecordFieldError(name, f"expected {want}, got {show(value)}")
    return np.array([boolean(v, f"{name}[{i}]") for i, v in enumerate(value)], dtype=bool)


def transform(value: Any, name: str) -> FloatArray:
    """16 finite floats, row-major, of a rigid transform (orthonormal R, last row 0 0 0 1)."""
    if not isinstance(value, list | tuple) or len(value) != 16:
        raise RecordFieldError(name, f"expected 16 numbers (4x4 row-major), got {show(value)}")
    T = array(value, (16,), name, nullable_items=False).reshape(4, 4)
    R = T[:3, :3]
    if (
        np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max() > RIGID_TOL
        or np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOL
        or np.linalg.det(R) < 0.0
    ):
        raise RecordFieldError(name, "expected a rigid transform (rotation and translation)")
    return T


#: Largest asymmetry of a stored covariance, relative to its largest entry.
COV_SYMMETRY_TOL = 1e-6


def optional_covariance(value: Any, name: str) -> FloatArray | None:
    """``null`` or a (3, 3) symmetric matrix of finite numbers with a non-negative diagonal."""
    if value is None:
        return None
    C = array(value, (3, 3), name, nullable_items=False)
    scale = max(float(np.abs(C).max()), 1e-300)
    if np.abs(C - C.T).max() > COV_SYMMETRY_TOL * scale or np.any(np.diag(C) < 0):
        raise RecordFieldError(
            name, "expected a covariance (3x3, symmetric, non-negative diagonal)"
        )
    return C


def optional_transform(value: Any, name: str) -> FloatArray | None:
    return None if value is None else transform(value, name)


def mapping(value: Any, name: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise RecordFieldError(name, f"expected a JSON object, got {show(value)}")
    return value


def require(obj: Mapping[str, Any], key: str, prefix: str = "") -> Any:
    if key not in obj:
        raise RecordFieldError(f"{prefix}{key}", "missing (required by the format)")
    return obj[key]


def show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def shape_text(shape: tuple[int, ...]) -> str:
    return "x".join("N" if n < 0 else str(n) for n in shape)


# -- writing helpers --------------------------------------------------------------------------


def json_floats(a: FloatArray | Sequence[float]) -> list[Any] | float | None:
    """Nested lists of floats (a float for a 0-d array); NaN (a point the camera model cannot
    produce) becomes null."""
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 0:
        v = float(arr)
        return v if math.isfinite(v) else None
    return [json_floats(x) if arr.ndim > 1 else scalar(x) for x in arr]


def scalar(v: float) -> float | None:
    f = float(v)
    return f if math.isfinite(f) else None


def T_list(T: FloatArray) -> list[float]:
    return [float(v) for v in np.asarray(T, dtype=np.float64).reshape(16)]


_K = TypeVar("_K")
_V = TypeVar("_V")


def frozen(d: Mapping[_K, _V]) -> Mapping[_K, _V]:
    return MappingProxyType(dict(d))


def wrap(exc: RecordFieldError, *, path: str | Path | None, topic: str, frame: Any) -> Exception:
    return RecordingError(
        f"malformed record: {exc.detail}",
        path=path,
        topic=topic,
        field=exc.field,
        frame=frame if isinstance(frame, int) and not isinstance(frame, bool) else None,
    )


# -- /labels ----------------------------------------------------------------------------------
