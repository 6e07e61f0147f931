"""Plain, independent per-point reference for "which leaf holds p, and what is its ambient cube".

Deliberately simple: stdlib ``struct`` / ``lzma`` / ``math`` only (numpy only to hand arrays back),
the whole file read into memory, one point at a time.  It must not share code with ``pipeline/``;
the tests compare the vectorised pipeline against this.

Facts follow /work/shared/reference/source-leaf-ambient.md.  Semantics of ``lookup`` (exact operation
order, python float64 arithmetic, final rounding to float32):

* walk from ``models[0].headnode``: ``d = nx*x + ny*y + nz*z - dist`` (float32 plane values, evaluated
  left to right); ``d >= 0`` -> children[0], else children[1] (NaN goes to children[1]); a negative
  child ``c`` is leaf ``-1 - c``.
* ambient: the leaf's (count, first).  count == 0 -> ``first`` is a leaf index to borrow from (that leaf's
  samples and that leaf's bounds; one hop only).  Pointing to itself, or to a leaf that has no samples
  either, -> unlit (18 zeros).  No ambient data for the flavour -> unlit everywhere.  Old layouts (inline
  v0 leaf cube, old per-leaf 24-byte cubes) -> every leaf has exactly its own one cube, lit.
* sample position per axis: ``mins_a + (q_a / 255) * (maxs_a - mins_a)`` with the (source) leaf's int16
  bounds; weight ``w = 1 / (dx*dx + dy*dy + dz*dz + 1)``; ``acc += w * (channel * 2.0**exponent)`` in
  sample order, then ``acc / sumw`` rounded to float32.
"""

from __future__ import annotations

import lzma
import math
import struct

import numpy as np

HEADER_LUMPS = 64
HEADER_SIZE = 8 + HEADER_LUMPS * 16 + 4  # 1036

LUMP_ENTITIES = 0
LUMP_PLANES = 1
LUMP_NODES = 5
LUMP_LIGHTING = 8
LUMP_LEAFS = 10
LUMP_MODELS = 14
LUMP_LEAF_AMBIENT_INDEX_HDR = 51
LUMP_LEAF_AMBIENT_INDEX = 52
LUMP_LIGHTING_HDR = 53
LUMP_LEAF_AMBIENT_LIGHTING_HDR = 55
LUMP_LEAF_AMBIENT_LIGHTING = 56

# flavour -> (index lump, sample lump, lightmap lump)
FLAVOUR_LUMPS = {
    "ldr": (LUMP_LEAF_AMBIENT_INDEX, LUMP_LEAF_AMBIENT_LIGHTING, LUMP_LIGHTING),
    "hdr": (LUMP_LEAF_AMBIENT_INDEX_HDR, LUMP_LEAF_AMBIENT_LIGHTING_HDR, LUMP_LIGHTING_HDR),
}

PLANE_SIZE = 20
NODE_SIZE = 32
LEAF_V1_SIZE = 32
LEAF_V0_SIZE = 56
MODEL_SIZE = 48
AMBIENT_INDEX_SIZE = 4
AMBIENT_SAMPLE_SIZE = 28
CUBE_SIZE = 24

CUBE_FMT = "<" + "BBBb" * 6  # CompressedLightCube: 6 x ColorRGBExp32 (r, g, b uint8; exponent int8)
ZERO_CUBE = (0.0,) * 18


# ----------------------------------------------------------------------------------------------- helpers


def f32(value: float) -> float:
    """Round a python float to the nearest float32 (as a python float)."""
    try:
        return struct.unpack("<f", struct.pack("<f", value))[0]
    except OverflowError:  # struct refuses values beyond float32 range; numpy would give inf
        return math.copysign(math.inf, value)


def decode_color(r: int, g: int, b: int, exponent: int) -> tuple[float, float, float]:
    """ColorRGBExp32 -> linear RGB for leaf ambient cubes: channel * 2**exponent (no /255)."""
    scale = 2.0**exponent
    return (r * scale, g * scale, b * scale)


def decode_cube(raw: bytes, offset: int = 0) -> tuple[float, ...]:
    """24-byte CompressedLightCube -> 18 floats, faces +X,-X,+Y,-Y,+Z,-Z, RGB each."""
    fields = struct.unpack_from(CUBE_FMT, raw, offset)
    out: list[float] = []
    for face in range(6):
        r, g, b, e = fields[4 * face : 4 * face + 4]
        out.extend(decode_color(r, g, b, e))
    return tuple(out)


def sample_position(mins, maxs, q) -> tuple[float, float, float]:
    """Quantised sample position (bytes q) inside leaf bounds mins/maxs (ints)."""
    return tuple(float(mins[a]) + (q[a] / 255) * (float(maxs[a]) - float(mins[a])) for a in range(3))


def weighted_cube(samples, x: float, y: float, z: float) -> tuple[bool, list[float]]:
    """Inverse-squared-distance weighted average of decoded samples [(px, py, pz, values18), ...].

    Returns (lit, 18 float32-rounded floats).  An empty sample list is unlit (18 zeros).
    """
    if not samples:
        return False, [0.0] * 18
    sumw = 0.0
    acc = [0.0] * 18
    for px, py, pz, values in samples:
        dx = x - px
        dy = y - py
        dz = z - pz
        d2 = dx * dx + dy * dy + dz * dz
        w = 1 / (d2 + 1)
        sumw += w
        acc = [a + w * v for a, v in zip(acc, values, strict=True)]
    return True, [f32(a / sumw) for a in acc]


def decompress_lump(data: bytes) -> bytes:
    """Source LZMA lump (17-byte header 'LZMA', actualSize, lzmaSize, 5 props; raw LZMA1) -> bytes."""
    if len(data) < 17 or data[:4] != b"LZMA":
        raise ValueError("lump marked compressed but has no 'LZMA' header")
    actual_size, lzma_size = struct.unpack_from("<II", data, 4)
    props = data[12:17]
    payload = data[17 : 17 + lzma_size]
    alone = props + struct.pack("<Q", actual_size) + payload
    dec = lzma.LZMADecompressor(format=lzma.FORMAT_ALONE)
    out = dec.decompress(alone, max_length=actual_size)
    if len(out) < actual_size:
        raise ValueError(f"LZMA lump decoded to {len(out)} bytes, expected {actual_size}")
    return out[:actual_size]


def parse_entities(text: str) -> list[list[tuple[str, str]]]:
    """Plain KeyValues parse of the entity lump: a list of blocks, each a list of (key, value)."""
    blocks: list[list[tuple[str, str]]] = []
    tokens: list[tuple[str, str]] = []  # ('{' | '}' | 'str', text)
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == '"':
            j = text.find('"', i + 1)
            if j < 0:  # unterminated string: stop
                break
            tokens.append(("str", text[i + 1 : j]))
            i = j + 1
        elif c in "{}":
            tokens.append((c, c))
            i += 1
        else:
            i += 1
    current: list[tuple[str, str]] | None = None
    pending_key: str | None = None
    for kind, value in tokens:
        if kind == "{":
            current, pending_key = [], None
        elif kind == "}":
            if current is not None:
                blocks.append(current)
            current, pending_key = None, None
        elif current is not None:
            if pending_key is None:
                pending_key = value
            else:
                current.append((pending_key, value))
                pending_key = None
    return blocks


def parse_origin(value: str) -> tuple[float, float, float] | None:
    parts = value.split()
    if len(parts) != 3:
        return None
    try:
        xyz = tuple(float(p) for p in parts)
    except ValueError:
        return None
    if not all(math.isfinite(v) for v in xyz):
        return None
    return xyz  # type: ignore[return-value]


# ----------------------------------------------------------------------------------------------- the map


class PlainBsp:
    """A compiled Source BSP (v19-21, little-endian PC), parsed plainly."""

    def __init__(self, path) -> None:
        self.path = str(path)
        with open(path, "rb") as fh:
            self.data = fh.read()
        data = self.data
        if len(data) < HEADER_SIZE:
            raise ValueError("file too small for a BSP header")
        ident = data[:4]
        if ident == b"PSBV":
            raise ValueError("big-endian (Xbox 360 / PS3) BSP is not supported by the plain reference")
        if ident != b"VBSP":
            raise ValueError(f"not a VBSP file (ident {ident!r})")
        (self.version,) = struct.unpack_from("<i", data, 4)
        if self.version not in (19, 20, 21):
            raise ValueError(f"unsupported BSP version {self.version}")
        self.l4d2_order = self.version == 21 and struct.unpack_from("<i", data, 8)[0] == 0
        self.lump_info: list[tuple[int, int, int, int]] = []  # (fileofs, filelen, version, fourCC)
        for i in range(HEADER_LUMPS):
            a, b, c, d = struct.unpack_from("<4i", data, 8 + 16 * i)
            if self.l4d2_order:
                self.lump_info.append((b, c, a, d))
            else:
                self.lump_info.append((a, b, c, d))
        (self.map_revision,) = struct.unpack_from("<i", data, 8 + 16 * HEADER_LUMPS)
        self._lump_cache: dict[int, bytes] = {}

        self.planes = self._read_planes()
        self.nodes = self._read_nodes()
        self.leaf_version = self.lump_info[LUMP_LEAFS][2]
        self.leafs, self.inline_cubes = self._read_leafs()
        self.models = self._read_models()
        if not self.models:
            raise ValueError("map has no models")
        self.headnode = self.models[0][3]
        raw_ent = self.lump(LUMP_ENTITIES)
        self.entities_text = raw_ent.split(b"\0", 1)[0].decode("latin-1")
        self._ambient: dict[str, dict] = {}
        self._leaf_samples: dict[str, list] = {}

    # -- lumps ------------------------------------------------------------------------------------------

    def lump(self, index: int) -> bytes:
        if index not in self._lump_cache:
            ofs, length, _version, fourcc = self.lump_info[index]
            if length == 0:
                raw = b""
            else:
                if ofs < 0 or length < 0 or ofs + length > len(self.data):
                    raise ValueError(f"lump {index} runs past the end of the file")
                raw = self.data[ofs : ofs + length]
                if fourcc != 0:
                    raw = decompress_lump(raw)
            self._lump_cache[index] = raw
        return self._lump_cache[index]

    def _records(self, index: int, size: int) -> bytes:
        raw = self.lump(index)
        if len(raw) % size:
            raise ValueError(f"lump {index}: length {len(raw)} is not a multiple of {size}")
        return raw

    def _read_planes(self):
        raw = self._records(LUMP_PLANES, PLANE_SIZE)
        return [struct.unpack_from("<4fi", raw, o) for o in range(0, len(raw), PLANE_SIZE)]

    def _read_nodes(self):
        raw = self._records(LUMP_NODES, NODE_SIZE)
        nodes = []
        for o in range(0, len(raw), NODE_SIZE):
            planenum, c0, c1 = struct.unpack_from("<3i", raw, o)
            mins = struct.unpack_from("<3h", raw, o + 12)
            maxs = struct.unpack_from("<3h", raw, o + 18)
            nodes.append((planenum, c0, c1, mins, maxs))
        return nodes

    def _read_leafs(self):
        if self.leaf_version == 0:
            size = LEAF_V0_SIZE
        elif self.leaf_version == 1:
            size = LEAF_V1_SIZE
        else:
            raise ValueError(f"unsupported leaf lump version {self.leaf_version}")
        raw = self._records(LUMP_LEAFS, size)
        leafs, cubes = [], []
        for o in range(0, len(raw), size):
            contents, cluster, area_flags = struct.unpack_from("<ihh", raw, o)
            mins = struct.unpack_from("<3h", raw, o + 8)
            maxs = struct.unpack_from("<3h", raw, o + 14)
            leafs.append((contents, cluster, area_flags & 0x1FF, mins, maxs))
            if size == LEAF_V0_SIZE:
                cubes.append(decode_cube(raw, o + 30))
        return leafs, (cubes if size == LEAF_V0_SIZE else None)

    def _read_models(self):
        raw = self._records(LUMP_MODELS, MODEL_SIZE)
        models = []
        for o in range(0, len(raw), MODEL_SIZE):
            v = struct.unpack_from("<9f3i", raw, o)
            models.append((v[0:3], v[3:6], v[6:9], v[9], v[10], v[11]))
        return models

    # -- ambient data -----------------------------------------------------------------------------------

    def ambient(self, flavour: str) -> dict:
        """Raw ambient data for a flavour.

        Returns {'layout': 'inline' | 'per_leaf' | 'indexed' | None,
                 'index': [(count, first), ...] per leaf,
                 'samples': [(values18, (qx, qy, qz)), ...]}.
        Old layouts are expressed as one sample per leaf (count 1, first = leaf) at q = (0, 0, 0).
        """
        if flavour not in FLAVOUR_LUMPS:
            raise ValueError(f"flavour must be 'ldr' or 'hdr', not {flavour!r}")
        if flavour in self._ambient:
            return self._ambient[flavour]
        nleafs = len(self.leafs)
        index_lump, sample_lump, _ = FLAVOUR_LUMPS[flavour]
        result: dict = {"layout": None, "index": [], "samples": []}
        if self.leaf_version == 0:
            if flavour == "ldr":
                result["layout"] = "inline"
                result["index"] = [(1, i) for i in range(nleafs)]
                result["samples"] = [(cube, (0, 0, 0)) for cube in self.inline_cubes]
        else:
            raw_index = self.lump(index_lump)
            raw_samples = self.lump(sample_lump)
            if not raw_index and raw_samples:
                if len(raw_samples) != CUBE_SIZE * nleafs:
                    raise ValueError(
                        f"lump {sample_lump}: no index lump and {len(raw_samples)} bytes "
                        f"!= 24 x {nleafs} leafs (old per-leaf layout)"
                    )
                result["layout"] = "per_leaf"
                result["index"] = [(1, i) for i in range(nleafs)]
                result["samples"] = [
                    (decode_cube(raw_samples, o), (0, 0, 0)) for o in range(0, len(raw_samples), CUBE_SIZE)
                ]
            elif raw_index:
                if len(raw_index) != AMBIENT_INDEX_SIZE * nleafs:
                    raise ValueError(f"lump {index_lump}: {len(raw_index)} bytes != 4 x {nleafs} leafs")
                if len(raw_samples) % AMBIENT_SAMPLE_SIZE:
                    raise ValueError(f"lump {sample_lump}: length not a multiple of 28")
                result["layout"] = "indexed"
                result["index"] = [struct.unpack_from("<HH", raw_index, o) for o in range(0, len(raw_index), 4)]
                samples = []
                for o in range(0, len(raw_samples), AMBIENT_SAMPLE_SIZE):
                    q = struct.unpack_from("<3B", raw_samples, o + CUBE_SIZE)
                    samples.append((decode_cube(raw_samples, o), q))
                result["samples"] = samples
        self._ambient[flavour] = result
        return result

    def resolve_ambient_leaf(self, flavour: str, leaf: int) -> int | None:
        """The leaf whose samples light `leaf` (itself or the borrowed one), or None when unlit."""
        amb = self.ambient(flavour)
        if amb["layout"] is None:
            return None
        count, first = amb["index"][leaf]
        if count > 0:
            return leaf
        if first == leaf or first >= len(self.leafs):
            return None
        if amb["index"][first][0] == 0:  # borrowed leaf has nothing either (VRAD: one hop only)
            return None
        return first

    def leaf_samples(self, flavour: str, leaf: int) -> list:
        """Decoded samples [(px, py, pz, values18), ...] lighting `leaf` (precomputed per flavour)."""
        if flavour not in self._leaf_samples:
            amb = self.ambient(flavour)
            table = []
            for i in range(len(self.leafs)):
                src = self.resolve_ambient_leaf(flavour, i)
                if src is None:
                    table.append([])
                    continue
                count, first = amb["index"][src]
                mins, maxs = self.leafs[src][3], self.leafs[src][4]
                out = []
                for k in range(count):
                    values, q = amb["samples"][first + k]
                    out.append((*sample_position(mins, maxs, q), values))
                table.append(out)
            self._leaf_samples[flavour] = table
        return self._leaf_samples[flavour][leaf]

    # -- queries ----------------------------------------------------------------------------------------

    def find_leaf(self, x: float, y: float, z: float) -> int:
        x, y, z = float(x), float(y), float(z)
        node = self.headnode
        for _ in range(len(self.nodes) + 1):
            planenum, c0, c1, _mins, _maxs = self.nodes[node]
            nx, ny, nz, dist, _type = self.planes[planenum]
            d = nx * x + ny * y + nz * z - dist
            child = c0 if d >= 0 else c1
            if child < 0:
                leaf = -1 - child
                if leaf >= len(self.leafs):
                    raise ValueError(f"node {node} points at leaf {leaf} out of range")
                return leaf
            node = child
        raise ValueError("BSP walk did not terminate (cycle in the node tree)")

    def ambient_at(self, flavour: str, leaf: int, x: float, y: float, z: float) -> tuple[bool, list[float]]:
        return weighted_cube(self.leaf_samples(flavour, leaf), float(x), float(y), float(z))

    def lookup(self, flavour: str, x: float, y: float, z: float) -> tuple[int, bool, list[float]]:
        leaf = self.find_leaf(x, y, z)
        lit, cube = self.ambient_at(flavour, leaf, x, y, z)
        return leaf, lit, cube

    def lookup_many(self, flavour: str, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """lookup() over an (N, 3) array: (leaf int64 (N,), lit bool (N,), cube float32 (N, 18))."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        leafs = np.zeros(len(pts), dtype=np.int64)
        lit = np.zeros(len(pts), dtype=bool)
        cubes = np.zeros((len(pts), 18), dtype=np.float32)
        for i, (x, y, z) in enumerate(pts.tolist()):
            leafs[i], lit[i], cube = self.lookup(flavour, x, y, z)
            cubes[i] = cube
        return leafs, lit, cubes

    def flavours(self) -> dict:
        """{'ldr'|'hdr': {'present', 'layout', 'samples', 'placeholder', 'lightmaps'}}.

        present: ambient data exists for that side; placeholder: every leaf has exactly one sample and
        every cube is all zero (what vbsp writes for the side vrad did not compute); lightmaps: the
        lighting lump (8 LDR / 53 HDR) is non-empty.
        """
        out = {}
        for flavour, (_, _, light_lump) in FLAVOUR_LUMPS.items():
            amb = self.ambient(flavour)
            present = amb["layout"] is not None
            placeholder = (
                present
                and all(count == 1 for count, _ in amb["index"])
                and all(all(v == 0.0 for v in values) for values, _ in amb["samples"])
            )
            out[flavour] = {
                "present": present,
                "layout": amb["layout"],
                "samples": len(amb["samples"]),
                "placeholder": placeholder,
                "lightmaps": len(self.lump(light_lump)) > 0,
            }
        return out

    def entity_origins(self) -> list[tuple[float, float, float]]:
        origins = []
        for block in parse_entities(self.entities_text):
            for key, value in block:
                if key.lower() == "origin":
                    xyz = parse_origin(value)
                    if xyz is not None:
                        origins.append(xyz)
        return origins

    def world_bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        mins, maxs = self.models[0][0], self.models[0][1]
        return tuple(mins), tuple(maxs)

    def reachable_nodes(self) -> list[int]:
        """Node indices reachable from the world head node, depth-first, children[0] first."""
        seen, order, stack = set(), [], [self.headnode]
        while stack:
            n = stack.pop()
            if n < 0 or n in seen:
                continue
            seen.add(n)
            order.append(n)
            _, c0, c1, _, _ = self.nodes[n]
            stack.append(c1)
            stack.append(c0)
        return order
