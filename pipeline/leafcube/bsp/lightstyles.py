"""Light styles: the brightness pattern each non-zero world-light style plays, from the entity lump.

The rules are the server's (Source SDK 2013 ``world.cpp`` and ``lights.cpp``):

- Styles 1..12 are the built-in patterns ``CWorld::Precache`` sets (:data:`BUILTIN_PATTERNS`), on.
- A style >= 32 is set by its light entity, as ``CLight::Spawn`` does: the entity's ``pattern``
  when set, else the built-in pattern of its ``defaultstyle`` when that is 1..12, else "m"; spawnflag
  1 (``SF_LIGHT_START_OFF``) starts it off (the engine then plays "a" until it is turned on, and
  ``pattern`` is what it plays when on). A light entity is one whose classname starts with "light"
  other than ``light_dynamic`` (vbsp's ``SetLightStyles`` rule: the entities that get switchable
  styles); an entity without a targetname is inert (``CLight::Spawn`` removes it), so it sets
  nothing. When several entities share a style the first in lump order sets the pattern and the
  start state; every one's targetname is listed (once each, in lump order).
- Style 63 without an entity is "a" (``world.cpp``'s "testing" style).
- Any other style (13..31, or >= 32 without an entity) is "m", on. **[inferred]**: nothing sets
  it, and the engine plays an unset style at full brightness.

Integers are read as ``atoi`` reads them (leading digits, else 0), as the server's key fields do.
An empty ``pattern`` counts as unset (the server pools "" as no string). A pattern is lower-cased
(with a warning); one that still holds a character outside 'a'..'z' (the engine would read a
negative or out-of-range brightness) is replaced by "m", with a warning. Styles outside 1..63 are
not light styles (the engine has 64): they are left out of the table, with a warning.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final

# The engine's built-in patterns are part of the sidecar's declaration (clients need them for the
# styles a manifest does not list); the rules for the entities that set the others are the reader's.
from leafcube.sidecar.format import BUILTIN_PATTERNS, TESTING_STYLE
from leafcube.sidecar.format import LIGHT_STYLE_COUNT as MAX_LIGHTSTYLES

__all__ = [
    "BUILTIN_PATTERNS",
    "MAX_LIGHTSTYLES",
    "SF_LIGHT_START_OFF",
    "SWITCHABLE_FIRST",
    "EntityStyle",
    "light_styles",
]

SWITCHABLE_FIRST: Final = 32  # vbsp numbers switchable (named) lights from here
SF_LIGHT_START_OFF: Final = 1
_DEFAULT: Final = "m"
STYLE_PATTERN: Final = re.compile(r"[a-z]+")
_ATOI: Final = re.compile(r"\s*([+-]?\d+)")


@dataclass(frozen=True)
class EntityStyle:
    """One light style as the map sets it: its number, the pattern it plays when on ('a'..'z', 10
    per second), whether it starts on, and the targetnames of the light entities that switch it."""

    style: int
    pattern: str
    starts_on: bool
    targetnames: tuple[str, ...]


def _atoi(text: str | None) -> int:
    """C's atoi: an optional sign and the leading digits after whitespace; 0 when there are none."""
    match = _ATOI.match(text or "")
    return int(match.group(1)) if match else 0


def _is_light_entity(entity: Mapping[str, str]) -> bool:
    classname = entity.get("classname", "")
    return classname.startswith("light") and classname != "light_dynamic" and bool(entity.get("targetname"))


def _checked_pattern(raw: str, style: int, owner: str, warnings: list[str]) -> str:
    pattern = raw.lower()
    if STYLE_PATTERN.fullmatch(pattern):
        if pattern != raw:
            warnings.append(f"light style {style}: pattern {raw!r} of {owner} lower-cased to {pattern!r}")
        return pattern
    warnings.append(f"light style {style}: pattern {raw!r} of {owner} is not letters a..z; using {_DEFAULT!r}")
    return _DEFAULT


def light_styles(
    entities: Sequence[Mapping[str, str]], styles_used: Iterable[int]
) -> tuple[tuple[EntityStyle, ...], tuple[str, ...]]:
    """The table of every non-zero style in ``styles_used`` (ascending, once each) and the warnings.

    ``entities`` is the parsed entity lump (:func:`~leafcube.bsp.entities.parse_entities`).
    """
    warnings: list[str] = []
    by_style: dict[int, list[Mapping[str, str]]] = {}
    for entity in entities:
        if _is_light_entity(entity):
            by_style.setdefault(_atoi(entity.get("style")), []).append(entity)

    table: list[EntityStyle] = []
    for style in sorted({int(s) for s in styles_used} - {0}):
        if not 0 < style < MAX_LIGHTSTYLES:
            warnings.append(f"light style {style}: outside 1..{MAX_LIGHTSTYLES - 1}, left out of the style table")
            continue
        owners = by_style.get(style, []) if style >= SWITCHABLE_FIRST else []
        names = tuple(dict.fromkeys(entity["targetname"] for entity in owners))
        if style < len(BUILTIN_PATTERNS):
            table.append(EntityStyle(style, BUILTIN_PATTERNS[style], True, names))
        elif owners:
            first = owners[0]
            owner = f"light entity {first['targetname']!r}"
            default_style = _atoi(first.get("defaultstyle"))
            if first.get("pattern"):
                pattern = _checked_pattern(first["pattern"], style, owner, warnings)
            elif 0 < default_style < len(BUILTIN_PATTERNS):
                pattern = BUILTIN_PATTERNS[default_style]
            else:
                pattern = _DEFAULT  # GetDefaultLightstyleString's answer for any other index, too
            starts_on = not (_atoi(first.get("spawnflags")) & SF_LIGHT_START_OFF)
            table.append(EntityStyle(style, pattern, starts_on, names))
        elif style == TESTING_STYLE:
            table.append(EntityStyle(style, "a", True, ()))
        else:
            table.append(EntityStyle(style, _DEFAULT, True, ()))
    return tuple(table), tuple(warnings)
