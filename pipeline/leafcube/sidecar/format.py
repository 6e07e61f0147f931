"""The sidecar format, declared once: its name and version, every count, every array, the manifest's
top-level keys and the constants clients share.

Everything else is made from :data:`FORMAT` or checked against it by a test: the Python writer's
buffer order and the reader's shape and size checks (:mod:`leafcube.sidecar.write`,
:mod:`leafcube.sidecar.read`), the manifest's counts, the JS client's table
(``client/src/format.js``), the schema's ``counts`` and ``arrays`` sections and its per-version
rules (``schemas/manifest.schema.json``), and the README's table (:mod:`leafcube.sidecar.generate`
writes the last three; ``make generate``). The exact arithmetic and the meaning of each value are
the prose spec in :mod:`leafcube.sidecar`.

Rules the declaration keeps (checked when a :class:`FormatSpec` is made):

- The buffer order is the order of :attr:`FormatSpec.arrays`, and a newer version's arrays come
  before an older one's: a reader of an older minor version checks that the buffer ends right after
  the last array it knows, so arrays that arrive later must be laid out in front.
- An array's shape is written in count symbols (``"L"``, ``"C+1"``) and whole numbers; its first
  dimension is its rows. A count of a newer version is 0 in an older sidecar, and each array's zero
  fill with those counts means what the older sidecar means (no lights, no clusters): a reader gives
  an older sidecar's missing arrays that way, so no consumer checks which version it has.

Adding an array: one :class:`ArraySpec` here (plus, for a new version, the version and its counts),
then the code that computes it (``flatten.py``) and the code that uses it.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

Version = tuple[int, int]
_VERSION: Final = re.compile(r"([0-9]+)\.([0-9]+)")
_TERM: Final = re.compile(r"([A-Z])(?:\+([0-9]+))?")
DTYPES: Final = ("float32", "int32", "int16", "uint16", "uint8", "int8")


def parse_version(text: str) -> Version:
    """``"major.minor"`` as a pair of integers; ValueError for anything else."""
    match = _VERSION.fullmatch(text)
    if match is None:
        raise ValueError(f'expected "major.minor", found {text!r}')
    return int(match.group(1)), int(match.group(2))


@dataclass(frozen=True)
class CountSpec:
    """One entry of the manifest's ``counts``: its symbol in array shapes, its key, the version it
    arrived in, and its bounds."""

    symbol: str
    key: str
    since: str
    description: str
    minimum: int = 0
    maximum: int | None = None


@dataclass(frozen=True)
class ArraySpec:
    """One array of the buffer: name, dtype (little-endian), shape in count symbols and whole
    numbers (``("C+1", 2)``), the version it arrived in, and a one-line description."""

    name: str
    dtype: str
    shape: tuple[str | int, ...]
    since: str
    description: str

    def dims(self, counts: Mapping[str, int]) -> tuple[int, ...]:
        """The shape for ``counts`` (keyed by symbol)."""
        out = []
        for term in self.shape:
            if isinstance(term, int):
                out.append(term)
            else:
                match = _TERM.fullmatch(term)
                assert match is not None  # checked by FormatSpec
                out.append(counts[match.group(1)] + int(match.group(2) or 0))
        return tuple(out)

    def count(self, counts: Mapping[str, int]) -> int:
        """The number of elements for ``counts``."""
        return math.prod(self.dims(counts))

    @property
    def shape_text(self) -> str:
        """The shape as the prose spec writes it: ``[C + 1, 2]``."""
        return "[" + ", ".join(str(t).replace("+", " + ") for t in self.shape) + "]"


@dataclass(frozen=True)
class KeySpec:
    """A top-level key of the manifest and the version it arrived in."""

    name: str
    since: str


@dataclass(frozen=True)
class FormatSpec:
    """The whole declaration. :attr:`arrays` is in buffer order."""

    name: str
    version: str
    alignment: int
    counts: tuple[CountSpec, ...]
    arrays: tuple[ArraySpec, ...]
    keys: tuple[KeySpec, ...]
    constants: Mapping[str, Any]

    def __post_init__(self) -> None:
        newest = parse_version(self.version)
        symbols = {c.symbol for c in self.counts}
        items: tuple[CountSpec | ArraySpec | KeySpec, ...] = (*self.counts, *self.arrays, *self.keys)
        for item in items:
            since = parse_version(item.since)
            if since[0] != newest[0] or since > newest:
                raise ValueError(f"{item}: version {item.since} is not a {newest[0]}.x up to {self.version}")
        for array in self.arrays:
            if array.dtype not in DTYPES:
                raise ValueError(f"{array.name}: dtype {array.dtype} is not one of {DTYPES}")
            if not array.shape or isinstance(array.shape[0], int):
                raise ValueError(f"{array.name}: the first dimension must be a count")
            for term in array.shape:
                if isinstance(term, str):
                    match = _TERM.fullmatch(term)
                    if match is None or match.group(1) not in symbols:
                        raise ValueError(f"{array.name}: shape term {term!r} names no count")
                    count = next(c for c in self.counts if c.symbol == match.group(1))
                    if parse_version(count.since) > parse_version(array.since):
                        raise ValueError(f"{array.name}: count {count.key} arrives after the array")
        order = [parse_version(a.since) for a in self.arrays]
        if order != sorted(order, reverse=True):
            raise ValueError("arrays: a newer version's arrays must come before an older one's in the buffer")
        for kind, names in (
            ("array", [a.name for a in self.arrays]),
            ("count", [c.key for c in self.counts] + [c.symbol for c in self.counts]),
            ("key", [k.name for k in self.keys]),
        ):
            if len(set(names)) != len(names):
                raise ValueError(f"{kind}s: a name is declared twice in {names}")

    @property
    def major(self) -> int:
        return parse_version(self.version)[0]

    @property
    def versions(self) -> tuple[str, ...]:
        """Every minor version the declaration knows, oldest first."""
        items: tuple[CountSpec | ArraySpec | KeySpec, ...] = (*self.counts, *self.arrays, *self.keys)
        found = {parse_version(x.since) for x in items}
        found.add(parse_version(self.version))
        return tuple(f"{a}.{b}" for a, b in sorted(found))

    def arrays_of(self, version: str) -> tuple[ArraySpec, ...]:
        """The arrays a sidecar of ``version`` carries (every known one for a newer minor), buffer order."""
        v = parse_version(version)
        return tuple(a for a in self.arrays if parse_version(a.since) <= v)

    def counts_of(self, version: str) -> tuple[CountSpec, ...]:
        v = parse_version(version)
        return tuple(c for c in self.counts if parse_version(c.since) <= v)

    def keys_of(self, version: str) -> tuple[KeySpec, ...]:
        v = parse_version(version)
        return tuple(k for k in self.keys if parse_version(k.since) <= v)

    def array(self, name: str) -> ArraySpec:
        return next(a for a in self.arrays if a.name == name)

    def symbols(self, counts: Mapping[str, int]) -> dict[str, int]:
        """Manifest ``counts`` (keyed by key) as values keyed by symbol; a missing count is 0."""
        return {c.symbol: counts.get(c.key, 0) for c in self.counts}

    def with_array(self, array: ArraySpec, *, counts: tuple[CountSpec, ...] = ()) -> FormatSpec:
        """A copy with one more array (laid out first) and counts: for tests of the declaration itself."""
        newest = max((self.version, array.since, *(c.since for c in counts)), key=parse_version)
        return dataclasses.replace(self, version=newest, arrays=(array, *self.arrays), counts=(*self.counts, *counts))

    def to_json(self) -> dict[str, Any]:
        """The declaration as plain JSON (what ``client/src/format.js`` holds)."""
        return {
            "name": self.name,
            "version": self.version,
            "alignment": self.alignment,
            "counts": [
                {
                    "symbol": c.symbol,
                    "key": c.key,
                    "since": c.since,
                    "minimum": c.minimum,
                    "maximum": c.maximum,
                    "description": c.description,
                }
                for c in self.counts
            ],
            "arrays": [
                {
                    "name": a.name,
                    "dtype": a.dtype,
                    "shape": list(a.shape),
                    "since": a.since,
                    "description": a.description,
                }
                for a in self.arrays
            ],
            "keys": [{"name": k.name, "since": k.since} for k in self.keys],
            "constants": dict(self.constants),
        }


# Light types (lightInfo[:, 0]), leaf flags (leafVis[:, 1]) and light flags (lightInfo[:, 2]) as the
# sidecar stores them. The light types happen to equal the BSP's emittype_t values; these are the
# sidecar's own, so that nothing reading a sidecar depends on the BSP reader.
LIGHT_SURFACE: Final = 0
LIGHT_POINT: Final = 1
LIGHT_SPOT: Final = 2
LIGHT_SKY: Final = 3
LEAF_FLAGS_SKY: Final = 0x1
LEAF_FLAGS_RADIAL: Final = 0x2
LEAF_FLAGS_SKY2D: Final = 0x4
LIGHT_FLAG_IN_AMBIENT_CUBE: Final = 0x1
CONTENTS_SOLID: Final = 0x1  # bspflags.h: a leaf whose leafContents has this bit is solid (format 1.2)
LOCAL_LIGHTS: Final = 4  # lights a client shades per model; every other candidate is folded into the cube
# A surface light gives nothing where its emitter cosine -D.normal is <= this: ON_EPSILON / 10 (0.1 / 10, a
# double) in VRAD's copy of the engine's Engine_WorldLightAngle (Source SDK 2013 leaf_ambient_lighting.cpp).
SURFACE_EMITTER_MIN: Final = 0.01
LIGHT_STYLE_COUNT: Final = 64
MAX_STYLE: Final = LIGHT_STYLE_COUNT - 1  # the highest style number a light may have
LIGHT_STYLE_RATE: Final = 10  # pattern characters a second
TESTING_STYLE: Final = 63  # world.cpp's "testing" style: "a" unless a light entity sets it
MAX_LIGHTS: Final = 65535  # visibleLights is uint16
# buffer.uri: a plain file name beside the manifest (no folder, no scheme, no ".."); the writer
# names it arrays.bin or arrays.bin.zst. A regular expression both Python and JavaScript read alike.
BUFFER_URI_PATTERN: Final = "^[A-Za-z0-9_][A-Za-z0-9._-]*$"
# CWorld::Precache (Source SDK 2013 world.cpp): the patterns of styles 0..12, which no map stores.
BUILTIN_PATTERNS: Final[tuple[str, ...]] = (
    "m",  # 0 normal
    "mmnmmommommnonmmonqnmmo",  # 1 flicker (first variety)
    "abcdefghijklmnopqrstuvwxyzyxwvutsrqponmlkjihgfedcba",  # 2 slow strong pulse
    "mmmmmaaaaammmmmaaaaaabcdefgabcdefg",  # 3 candle (first variety)
    "mamamamamama",  # 4 fast strobe
    "jklmnopqrstuvwxyzyxwvutsrqponmlkj",  # 5 gentle pulse 1
    "nmonqnmomnmomomno",  # 6 flicker (second variety)
    "mmmaaaabcdefgmmmmaaaammmaamm",  # 7 candle (second variety)
    "mmmaaammmaaammmabcdefaaaammmmabcdefmmmaaaa",  # 8 candle (third variety)
    "aaaaaaaazzzzzzzz",  # 9 slow strobe (fourth variety)
    "mmamammmmammamamaaamammma",  # 10 fluorescent flicker
    "abcdefghijklmnopqrrqponmlkjihgfedcba",  # 11 slow pulse not fade to black
    "mmnnmmnnnmmnn",  # 12 underwater light mutation
)

FORMAT: Final = FormatSpec(
    name="leafcube.sidecar",
    # 1.3 adds no array: it drops the samples of leafs the world tree never reaches (sidecar/__init__.py).
    version="1.3",
    alignment=16,
    counts=(
        CountSpec("P", "planes", "1.0", "P planes the nodes use.", minimum=1),
        CountSpec("N", "nodes", "1.0", "N nodes, the root first.", minimum=1),
        CountSpec("L", "leafs", "1.0", "L leafs (BSP numbering).", minimum=1),
        CountSpec("S", "samples", "1.0", "S ambient samples."),
        CountSpec("K", "lights", "1.1", "K world lights.", maximum=MAX_LIGHTS),
        CountSpec("C", "clusters", "1.1", "C visibility clusters; 0 without vis data."),
        CountSpec("M", "visibleLights", "1.1", "M entries of visibleLights."),
        CountSpec("R", "staticProps", "1.2", "R static props (sprp records, lump order); 0 when none were decoded."),
        CountSpec("Q", "bakedMeshes", "1.2", "Q baked-lighting meshes (.vhv mesh headers) of all baked props."),
        CountSpec("V", "bakedVertices", "1.2", "V baked vertex colours of all baked meshes."),
    ),
    arrays=(
        # Newest first: a reader of an older minor checks that the buffer ends right after the arrays it knows.
        ArraySpec("propOrigins", "float32", ("R", 3), "1.2", "origin x, y, z of each static prop (Source units)"),
        ArraySpec("propAngles", "float32", ("R", 3), "1.2", "pitch, yaw, roll of each static prop (degrees)"),
        ArraySpec("propScales", "float32", ("R",), "1.2", "uniform scale of each prop (1 where the layout has none)"),
        ArraySpec("propFades", "float32", ("R", 2), "1.2", "fadeMinDist, fadeMaxDist of each prop (Source units)"),
        ArraySpec(
            "propInfo",
            "int32",
            ("R", 4),
            "1.2",
            "model (index into staticProps.models), skin, flags (STATIC_PROP_* as stored), lighting origin source "
            "(0 stored lightingOrigin, 1 MDL illumposition, 2 fallback)",
        ),
        ArraySpec(
            "propLightingOrigins",
            "float32",
            ("R", 3),
            "1.2",
            "the point each prop is lit at, x, y, z (Source units)",
        ),
        ArraySpec(
            "propBaked",
            "int32",
            ("R", 2),
            "1.2",
            "first row in bakedMeshes and row count of each prop (0, 0: not baked)",
        ),
        ArraySpec(
            "bakedMeshes",
            "int32",
            ("Q", 3),
            "1.2",
            "lod, first row in bakedColors, vertex count of each .vhv mesh (file order)",
        ),
        ArraySpec(
            "bakedColors",
            "uint8",
            ("V", 4),
            "1.2",
            "r, g, b, a of each baked vertex as stored (the .vhv's BGRA reordered); linear = (2c/255)^2.2",
        ),
        ArraySpec(
            "leafContents",
            "int32",
            ("L",),
            "1.2",
            "contents of every leaf (dleaf_t, raw bits); solid where contents & 0x1 (CONTENTS_SOLID)",
        ),
        ArraySpec(
            "leafVis",
            "int16",
            ("L", 2),
            "1.1",
            "cluster (-1: none) and flags (0x1 sky, 0x2 radial, 0x4 2D sky) of every leaf",
        ),
        ArraySpec(
            "lightParams",
            "float32",
            ("K", 16),
            "1.1",
            "origin, intensity, normal, stopdot, stopdot2, exponent, radius, constant, linear, quadratic attenuation",
        ),
        ArraySpec(
            "lightInfo",
            "int32",
            ("K", 3),
            "1.1",
            "type (0 surface, 1 point, 2 spot, 3 skylight), style (0..63), flags (0x1 in the ambient cube)",
        ),
        ArraySpec(
            "clusterLights",
            "int32",
            ("C+1", 2),
            "1.1",
            "first, count into visibleLights; row 0 lists every light, row c + 1 those cluster c sees",
        ),
        ArraySpec("visibleLights", "uint16", ("M",), "1.1", "light indices, strictly ascending within each list"),
        ArraySpec("planes", "float32", ("P", 4), "1.0", "normal x, y, z and dist of each plane a node uses"),
        ArraySpec(
            "nodes",
            "int32",
            ("N", 3),
            "1.0",
            "plane, front child, back child (child < 0: leaf -1 - child); pre-order from the root",
        ),
        ArraySpec("leafBounds", "int16", ("L", 6), "1.0", "mins x, y, z, maxs x, y, z of every leaf"),
        ArraySpec(
            "leafAmbient",
            "int32",
            ("L", 3),
            "1.0",
            "source leaf (-1: unlit), first sample, sample count, borrowing resolved",
        ),
        ArraySpec("samplePositions", "uint8", ("S", 3), "1.0", "sample position quantised in the source leaf's bounds"),
        ArraySpec("sampleColors", "uint8", ("S", 6, 3), "1.0", "r, g, b of each cube face +X, -X, +Y, -Y, +Z, -Z"),
        ArraySpec("sampleExponents", "int8", ("S", 6), "1.0", "signed exponent of each face"),
    ),
    keys=(
        *(
            KeySpec(name, "1.0")
            for name in (
                "format",
                "formatVersion",
                "byteOrder",
                "generator",
                "source",
                "lighting",
                "coordinates",
                "counts",
                "buffer",
                "arrays",
            )
        ),
        KeySpec("worldLights", "1.1"),
        KeySpec("lightStyles", "1.1"),
        KeySpec("staticProps", "1.2"),
        KeySpec("lightingOrigins", "1.2"),
    ),
    constants={
        "lightTypes": {"surface": LIGHT_SURFACE, "point": LIGHT_POINT, "spot": LIGHT_SPOT, "sky": LIGHT_SKY},
        "leafFlags": {"sky": LEAF_FLAGS_SKY, "radial": LEAF_FLAGS_RADIAL, "sky2d": LEAF_FLAGS_SKY2D},
        "lightFlags": {"inAmbientCube": LIGHT_FLAG_IN_AMBIENT_CUBE},
        "leafContents": {"solid": CONTENTS_SOLID},
        "localLights": LOCAL_LIGHTS,
        "surfaceEmitterMin": SURFACE_EMITTER_MIN,
        "lightStyleCount": LIGHT_STYLE_COUNT,
        "lightStyleRate": LIGHT_STYLE_RATE,
        "testingStyle": TESTING_STYLE,
        "builtinPatterns": list(BUILTIN_PATTERNS),
        "cubeFaceOrder": ["+x", "-x", "+y", "-y", "+z", "-z"],
        "bufferUriPattern": BUFFER_URI_PATTERN,
    },
)
