"""A :class:`~leafcube.preview.mesh.PreviewMesh` as a glTF 2.0 binary (GLB), for three.js and any glTF viewer.

One node ``world`` with one mesh of one indexed triangle primitive: POSITION, NORMAL (float32 VEC3),
``_LIGHTMAP`` (float32 VEC3, linear light: the lightmap's value, 1.0 about full light, often above 1),
COLOR_0 (the same clamped to 0..1, as glTF requires: what any glTF viewer shows) and uint32 indices,
drawn by an unlit material (KHR_materials_unlit) since the colours are the light. three.js's GLTFLoader
reads ``_LIGHTMAP`` as the geometry attribute ``_lightmap``.
Axes: three.js / glTF (Y up): ``(x, y, z) = (src.x, src.z, -src.y)``, a rotation (no mirror); each
triangle is reversed because Source faces are clockwise from the front and glTF's are counter-clockwise.
Units: Source units (``scale="source"``) or metres (``"metres"``: 1 unit = 0.0254 m, the client's
SOURCE_UNITS_PER_METRE), recorded in ``asset.extras``. The bytes depend on the mesh alone.
"""

from __future__ import annotations

import json
import struct
from typing import Any, Final, Literal

import numpy as np

from leafcube import __version__
from leafcube.preview.mesh import PreviewMesh

Scale = Literal["source", "metres"]
SCALE_CHOICES: Final[tuple[Scale, ...]] = ("source", "metres")
SOURCE_UNITS_PER_METRE: Final = 1 / 0.0254  # client/src/space.js's SOURCE_UNITS_PER_METRE
_GLB_MAGIC: Final = 0x46546C67  # "glTF"
_CHUNK_JSON: Final = 0x4E4F534A
_CHUNK_BIN: Final = 0x004E4942
_FLOAT, _UINT32 = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def to_three(v: np.ndarray) -> np.ndarray:
    """float [..., 3] Source axes -> three.js axes (x, z, -y)."""
    out: np.ndarray = np.stack([v[..., 0], v[..., 2], -v[..., 1]], axis=-1)
    return out


def _pad(blob: bytes, fill: bytes) -> bytes:
    return blob + fill * (-len(blob) % 4)


def glb_bytes(mesh: PreviewMesh, *, scale: Scale = "metres", extras: dict[str, Any] | None = None) -> bytes:
    """The GLB of ``mesh`` in three.js axes and ``scale`` units; ``extras`` go into ``asset.extras``."""
    divide = SOURCE_UNITS_PER_METRE if scale == "metres" else 1.0
    positions = np.ascontiguousarray(to_three(mesh.positions.astype(np.float64)) / divide, dtype="<f4")
    normals = to_three(mesh.normals.astype(np.float64))
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.ascontiguousarray(np.where(length > 0, normals / np.where(length > 0, length, 1), [0, 1, 0]), "<f4")
    light = np.ascontiguousarray(np.maximum(mesh.colors, 0), dtype="<f4")
    colors = np.ascontiguousarray(np.minimum(light, 1), dtype="<f4")
    indices = np.ascontiguousarray(mesh.triangles[:, [0, 2, 1]], dtype="<u4")  # clockwise -> counter-clockwise
    arrays = [(positions, "VEC3", _ARRAY_BUFFER), (normals, "VEC3", _ARRAY_BUFFER), (colors, "VEC3", _ARRAY_BUFFER)]
    arrays.append((light, "VEC3", _ARRAY_BUFFER))
    arrays.append((indices.reshape(-1), "SCALAR", _ELEMENT_ARRAY_BUFFER))
    body = b""
    views: list[dict[str, Any]] = []
    accessors: list[dict[str, Any]] = []
    for data, kind, target in arrays:
        blob = data.tobytes()
        views.append({"buffer": 0, "byteOffset": len(body), "byteLength": len(blob), "target": target})
        accessor: dict[str, Any] = {
            "bufferView": len(views) - 1,
            "componentType": _UINT32 if data.dtype.kind == "u" else _FLOAT,
            "count": len(data),
            "type": kind,
        }
        if len(views) == 1 and len(data):  # POSITION needs its bounds
            accessor["min"] = [float(x) for x in data.min(axis=0)]
            accessor["max"] = [float(x) for x in data.max(axis=0)]
        accessors.append(accessor)
        body += _pad(blob, b"\0")
    primitive: dict[str, Any] = {
        "attributes": {"POSITION": 0, "NORMAL": 1, "COLOR_0": 2, "_LIGHTMAP": 3},
        "indices": 4,
        "material": 0,
        "mode": 4,
    }
    document: dict[str, Any] = {
        "asset": {
            "version": "2.0",
            "generator": f"leafcube {__version__}",
            "extras": {
                "units": "metres" if scale == "metres" else "source",
                "sourceUnitsPerUnit": divide,
                "axes": "three = (source.x, source.z, -source.y)",
                **(extras or {}),
            },
        },
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "world", "mesh": 0}],
        "meshes": [{"name": "world", "primitives": [primitive]}],
        "materials": [
            {
                "name": "lightmap",
                "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0, "roughnessFactor": 1},
                "extensions": {"KHR_materials_unlit": {}},
            }
        ],
        "buffers": [{"byteLength": len(body)}],
        "bufferViews": views,
        "accessors": accessors,
    }
    if not len(indices):  # glTF forbids empty accessors and buffers: a valid file with no mesh
        for key in ("meshes", "materials", "buffers", "bufferViews", "accessors", "extensionsUsed"):
            del document[key]
        document["nodes"] = [{"name": "world"}]
        body = b""
    text = _pad(json.dumps(document, separators=(",", ":"), allow_nan=False).encode("utf-8"), b" ")
    chunks = struct.pack("<II", len(text), _CHUNK_JSON) + text
    if body:
        chunks += struct.pack("<II", len(body), _CHUNK_BIN) + body
    return struct.pack("<III", _GLB_MAGIC, 2, 12 + len(chunks)) + chunks
