"""The entity lump: Source KeyValues text, parsed just enough for origins and class names."""

from __future__ import annotations

import re

import numpy as np

_BLOCK = re.compile(rb"\{([^{}]*)\}")
_PAIR = re.compile(rb'"([^"]*)"\s*"([^"]*)"')


def parse_entities(text: bytes) -> list[dict[str, str]]:
    """Every ``{ "key" "value" ... }`` block as a dict (the last value wins for repeated keys)."""
    entities = []
    for block in _BLOCK.finditer(text):
        pairs = _PAIR.findall(block.group(1))
        entities.append({k.decode("latin-1"): v.decode("latin-1") for k, v in pairs})
    return entities


def entity_origins(entities: list[dict[str, str]]) -> np.ndarray:
    """The ``origin`` of every entity that has a well-formed one, as float64 [N, 3] Source units."""
    origins = []
    for entity in entities:
        parts = entity.get("origin", "").split()
        if len(parts) != 3:
            continue
        try:
            origins.append([float(p) for p in parts])
        except ValueError:
            continue
    return np.array(origins, dtype=np.float64).reshape(-1, 3)
