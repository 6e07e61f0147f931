"""Encode lookup traces as the JavaScript client's recorder does, to make right and wrong traces in tests.

The format is specified in :mod:`leafcube.verify.trace`, which reads it.
"""

from __future__ import annotations

import json
from typing import Any

import msgpack
import numpy as np

from leafcube.verify.trace import TRACE_FORMAT, TraceIdentity, TraceLighting


def identity_of(manifest_bytes: bytes) -> TraceIdentity:
    """The trace 1.2 identity of a sidecar, read from its manifest.json bytes as the recorder does."""
    manifest = json.loads(manifest_bytes)
    return TraceIdentity(
        buffer_sha256=manifest["buffer"]["sha256"],
        source_sha256=manifest["source"]["sha256"],
        source_file_name=manifest["source"]["fileName"],
        flavour=manifest["lighting"]["flavour"],
    )


def encode_trace(
    manifest_sha256: str,
    positions: np.ndarray,
    leaf: np.ndarray,
    lit: np.ndarray,
    cube: np.ndarray,
    sidecar_format_version: str = "1.0",
    lighting: TraceLighting | None = None,
    identity: TraceIdentity | None = None,
) -> bytes:
    """Encode a trace as the client does (used by tests to make wrong traces on purpose).

    With ``identity`` the trace is 1.2 (as the recorder writes today); without it a legacy 1.0
    (cube only) or 1.1 (with ``lighting``) trace that replay identifies by its manifest sha256.
    """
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
    version = "1.2" if identity is not None else "1.0" if lighting is None else "1.1"
    packed: bytes = msgpack.packb(
        {
            "format": TRACE_FORMAT,
            "formatVersion": version,
            "manifestSha256": manifest_sha256,
            "sidecarFormatVersion": sidecar_format_version,
            **(identity.to_fields() if identity is not None else {}),
            "count": count,
            "positions": np.ascontiguousarray(positions, dtype="<f8").tobytes(),
            "leaf": np.ascontiguousarray(leaf, dtype="<i4").tobytes(),
            "lit": np.ascontiguousarray(lit, dtype="u1").tobytes(),
            "cube": np.ascontiguousarray(cube, dtype="<f4").tobytes(),
            **extra,
        },
        use_bin_type=True,
    )
    return packed
