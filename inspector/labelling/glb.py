"""The axis-aligned bounding box of a binary glTF (``.glb``) model, without reading its meshes.

glTF 2.0 requires every ``POSITION`` accessor to state its ``min`` and ``max``; the box of a
model is the box of those per-primitive boxes carried through the scene's node transforms
(``matrix``, or ``translation`` / ``rotation`` (x, y, z, w) / ``scale``), so no vertex buffer is
decoded (under a rotation that is not a multiple of 90° the box is the transformed box's box, a
little loose). glTF lengths are metres. HOT3D's object models (``object_models*/obj_NNNNNN.glb``)
are such files; their frame is the object frame of ``T_world_from_object``.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.errors import InputError
from inspector.geometry import R_from_q_xyzw

__all__ = ["glb_bounding_box"]

FloatArray = NDArray[np.float64]

_GLB_MAGIC = b"glTF"
_JSON_CHUNK = b"JSON"


def _gltf_json(data: bytes, path: Path) -> dict[str, Any]:
    if len(data) < 20 or data[:4] != _GLB_MAGIC:
        raise InputError("not a binary glTF (.glb) file: expected the 'glTF' magic", path=path)
    version = struct.unpack_from("<I", data, 4)[0]
    if version != 2:
        raise InputError(f"glTF version {version}: expected 2", path=path)
    length, kind = struct.unpack_from("<I4s", data, 12)
    if kind != _JSON_CHUNK or 20 + length > len(data):
        raise InputError("glTF: the first chunk is not a complete JSON chunk", path=path)
    try:
        doc = json.loads(data[20 : 20 + length])
    except ValueError as exc:
        raise InputError(f"glTF: bad JSON chunk ({exc})", path=path) from None
    if not isinstance(doc, dict):
        raise InputError("glTF: the JSON chunk is not an object", path=path)
    return doc


def _node_matrix(node: dict[str, Any]) -> FloatArray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T  # column-major
    M = np.eye(4)
    scale = np.asarray(node.get("scale", [1.0, 1.0, 1.0]), dtype=np.float64)
    R = R_from_q_xyzw(node.get("rotation", [0.0, 0.0, 0.0, 1.0]))
    M[:3, :3] = R * scale[None, :]
    M[:3, 3] = node.get("translation", [0.0, 0.0, 0.0])
    return M


def glb_bounding_box(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """(lo (3,), hi (3,)) float64 corners of the model's axis-aligned box, metres, model frame.

    Raises:
        InputError: unreadable or malformed file, or no mesh with a bounded ``POSITION``.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read the model: {exc.strerror}", path=path) from None
    doc = _gltf_json(data, path)
    nodes = doc.get("nodes") or []
    meshes = doc.get("meshes") or []
    accessors = doc.get("accessors") or []
    scenes = doc.get("scenes") or [{"nodes": list(range(len(nodes)))}]
    roots = scenes[int(doc.get("scene", 0))].get("nodes", [])
    corners: list[FloatArray] = []
    stack = [(int(i), np.eye(4)) for i in roots]
    seen = 0
    while stack:
        i, parent = stack.pop()
        seen += 1
        if seen > 100_000 or not 0 <= i < len(nodes):
            raise InputError("glTF: bad node hierarchy", path=path, field="nodes")
        node = nodes[i]
        M = parent @ _node_matrix(node)
        if "mesh" in node:
            for prim in meshes[int(node["mesh"])].get("primitives", []):
                k = prim.get("attributes", {}).get("POSITION")
                acc = accessors[int(k)] if k is not None and 0 <= int(k) < len(accessors) else {}
                if "min" not in acc or "max" not in acc:
                    raise InputError(
                        "glTF: a POSITION accessor without min/max", path=path, field="accessors"
                    )
                lo, hi = np.asarray(acc["min"], np.float64), np.asarray(acc["max"], np.float64)
                box = np.array(
                    [
                        [x, y, z]
                        for x in (lo[0], hi[0])
                        for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])
                    ]
                )
                corners.append(box @ M[:3, :3].T + M[:3, 3])
        stack.extend((int(c), M) for c in node.get("children", []))
    if not corners:
        raise InputError("glTF: the scene holds no mesh", path=path, field="meshes")
    pts = np.concatenate(corners)
    return pts.min(axis=0), pts.max(axis=0)
