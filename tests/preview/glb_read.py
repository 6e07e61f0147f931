"""A minimal GLB reader for the preview tests: the JSON document and each accessor as a numpy array.

Written from the glTF 2.0 spec (section 4.4 binary glTF), independent of leafcube.preview.glb.
"""

from __future__ import annotations

import json
import struct
from typing import Any

import numpy as np

_COMPONENTS = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "u1"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def read_glb(data: bytes) -> tuple[dict[str, Any], list[np.ndarray]]:
    magic, version, length = struct.unpack_from("<III", data)
    assert magic == 0x46546C67 and version == 2 and length == len(data)
    json_len, json_type = struct.unpack_from("<II", data, 12)
    assert json_type == 0x4E4F534A
    doc = json.loads(data[20 : 20 + json_len])
    body = b""
    at = 20 + json_len
    if at < len(data):
        bin_len, bin_type = struct.unpack_from("<II", data, at)
        assert bin_type == 0x004E4942
        body = data[at + 8 : at + 8 + bin_len]
    arrays = []
    for acc in doc.get("accessors", []):
        view = doc["bufferViews"][acc["bufferView"]]
        width = _WIDTH[acc["type"]]
        arr = np.frombuffer(
            body, dtype=_COMPONENTS[acc["componentType"]], count=acc["count"] * width, offset=view["byteOffset"]
        )
        arrays.append(arr.reshape(acc["count"], width) if width > 1 else arr)
    return doc, arrays


def primitive_arrays(data: bytes) -> dict[str, np.ndarray]:
    """POSITION, NORMAL, COLOR_0, _LIGHTMAP and indices (as [T, 3]) of the GLB's one primitive."""
    doc, arrays = read_glb(data)
    prim = doc["meshes"][0]["primitives"][0]
    out = {name: arrays[i] for name, i in prim["attributes"].items()}
    out["indices"] = arrays[prim["indices"]].reshape(-1, 3)
    return out
