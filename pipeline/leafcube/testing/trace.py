"""Encode lookup traces as the JavaScript client's recorder does, to make right and wrong traces in tests.

The format is specified in :mod:`leafcube.verify.trace`, which reads it.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

from leafcube.verify.trace import TRACE_FORMAT, TraceLighting


def encode_trace(
    manifest_sha256: str,
    positions: np.ndarray,
    leaf: np.ndarray,
    lit: np.ndarray,
    cube: np.ndarray,
    sidecar_format_version: str = "1.0",
    lighting: TraceLighting | None = None,
) -> bytes:
    """Encode a trace as the client does (used by tests to make wrong traces on purpose)."""
    count = len(leaf)
    extra: dict[str, Any] = {}
    if lighting is not None:
        extra = {
            "lights": np.ascontiguousarray(lighting.lights, dtype="<i4").tobytes(),
            "litCube": np.ascontiguousarray(lighting.lit_cube, dtype="<f4").tobytes(),
            "styleSet": np.ascontiguousarray(lighting.style_set, dtype="<i4").tobytes(),
            "styleValues": np.ascontiguousarray(lighting.style_values, dtype="<f8").tobytes(),
            "styleSetCount": len(lighting.style_values),
        }
    packed: bytes = msgpack.packb(
        {
            **extra,
            "format": TRACE_FORMAT,
            "formatVersion": "1.0" if lighting is None else "1.1",
            "manifestSha256": manifest_sha256,
            "sidecarFormatVersion": sidecar_format_version,
            "count": count,
            "positions": np.ascontiguousarray(positions, dtype="<f8").tobytes(),
            "leaf": np.ascontiguousarray(leaf, dtype="<i4").tobytes(),
            "lit": np.ascontiguousarray(lit, dtype="u1").tobytes(),
            "cube": np.ascontiguousarray(cube, dtype="<f4").tobytes(),
        },
        use_bin_type=True,
    )
    return packed
