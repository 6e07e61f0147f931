"""The entity lump: Source KeyValues text, parsed just enough for origins and class names."""

from __future__ import annotations

import re

import numpy as np

# On the lump decoded as latin-1 (one character per byte, the same ordinals), so keys and values need no
# decoding of their own; ASCII: \s is the bytes pattern's whitespace, not Unicode's (\x85, \xa0, ...).
_BLOCK = re.compile(r"\{([^{}]*)\}", re.ASCII)
_PAIR = re.compile(r'"([^"]*)"\s*"([^"]*)"', re.ASCII)


def parse_entities(text: bytes) -> list[dict[str, str]]:
    """Every ``{ "key" "value" ... }`` block as a dict (the last value wins for repeated keys); keys and
    values are the bytes decoded as latin-1."""
    return [dict(_PAIR.findall(block)) for block in _BLOCK.findall(text.decode("latin-1"))]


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
