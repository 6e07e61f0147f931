"""On-disk BSP structs as numpy structured dtypes (VBSP versions 19 to 21).

Every dtype here is packed and describes the little-endian PC layout; :func:`swapped` gives the
big-endian twin for Xbox 360 files. Field names follow Valve's ``bspfile.h``.
"""

from __future__ import annotations

from typing import Any, Final

import numpy as np

HEADER_LUMPS: Final = 64
HEADER_SIZE: Final = 1036  # ident 4 + version 4 + 64 * 16 lump entries + map revision 4

# Lump indices used by leafcube.
LUMP_ENTITIES: Final = 0
LUMP_PLANES: Final = 1
LUMP_VISIBILITY: Final = 4
LUMP_NODES: Final = 5
LUMP_LIGHTING: Final = 8
LUMP_LEAFS: Final = 10
LUMP_MODELS: Final = 14
LUMP_WORLDLIGHTS: Final = 15
LUMP_GAME_LUMP: Final = 35  # the game lump directory (static props and others): leafcube.bsp.gamelump
LUMP_PAKFILE: Final = 40  # a zip of files packed into the map: leafcube.bsp.pakfile
LUMP_LEAF_AMBIENT_INDEX_HDR: Final = 51
LUMP_LEAF_AMBIENT_INDEX: Final = 52
LUMP_LIGHTING_HDR: Final = 53
LUMP_WORLDLIGHTS_HDR: Final = 54
LUMP_LEAF_AMBIENT_LIGHTING_HDR: Final = 55
LUMP_LEAF_AMBIENT_LIGHTING: Final = 56
LUMP_MAP_FLAGS: Final = 59  # dflagslump_t (VRAD's LVLFLAGS_BAKED_STATIC_PROP_LIGHTING_*): leafcube.bsp.mapflags

LUMP_NAMES: Final[dict[int, str]] = {
    LUMP_ENTITIES: "entities",
    LUMP_PLANES: "planes",
    LUMP_VISIBILITY: "visibility",
    LUMP_NODES: "nodes",
    LUMP_LIGHTING: "lighting",
    LUMP_LEAFS: "leafs",
    LUMP_MODELS: "models",
    LUMP_WORLDLIGHTS: "worldlights",
    LUMP_GAME_LUMP: "game_lump",
    LUMP_PAKFILE: "pakfile",
    LUMP_LEAF_AMBIENT_INDEX_HDR: "leaf_ambient_index_hdr",
    LUMP_LEAF_AMBIENT_INDEX: "leaf_ambient_index",
    LUMP_LIGHTING_HDR: "lighting_hdr",
    LUMP_WORLDLIGHTS_HDR: "worldlights_hdr",
    LUMP_LEAF_AMBIENT_LIGHTING_HDR: "leaf_ambient_lighting_hdr",
    LUMP_LEAF_AMBIENT_LIGHTING: "leaf_ambient_lighting",
    LUMP_MAP_FLAGS: "map_flags",
}


def lump_name(index: int) -> str:
    """The lump's name as used in messages, e.g. ``lump 5 (nodes)``."""
    name = LUMP_NAMES.get(index)
    return f"lump {index} ({name})" if name else f"lump {index}"


# lump_t in the standard order and in Left 4 Dead 2's order.
LUMP_T: Final = np.dtype([("fileofs", "<i4"), ("filelen", "<i4"), ("version", "<i4"), ("fourCC", "<i4")])
LUMP_T_L4D2: Final = np.dtype([("version", "<i4"), ("fileofs", "<i4"), ("filelen", "<i4"), ("fourCC", "<i4")])

DPLANE_T: Final = np.dtype([("normal", "<f4", (3,)), ("dist", "<f4"), ("type", "<i4")])  # 20 bytes

DNODE_T: Final = np.dtype(
    [
        ("planenum", "<i4"),
        ("children", "<i4", (2,)),
        ("mins", "<i2", (3,)),
        ("maxs", "<i2", (3,)),
        ("firstface", "<u2"),
        ("numfaces", "<u2"),
        ("area", "<i2"),
        ("pad", "<i2"),
    ]
)  # 32 bytes

# ColorRGBExp32: r, g, b bytes and a signed exponent; a cube is six of them, faces +X -X +Y -Y +Z -Z.
COLOR_RGB_EXP32: Final = np.dtype([("rgb", "u1", (3,)), ("exponent", "i1")])
COMPRESSED_LIGHT_CUBE: Final = np.dtype([("color", COLOR_RGB_EXP32, (6,))])  # 24 bytes

_LEAF_HEAD: Final = [
    ("contents", "<i4"),
    ("cluster", "<i2"),
    ("area_flags", "<i2"),  # area: low 9 bits, flags: high 7 bits
    ("mins", "<i2", (3,)),
    ("maxs", "<i2", (3,)),
    ("firstleafface", "<u2"),
    ("numleaffaces", "<u2"),
    ("firstleafbrush", "<u2"),
    ("numleafbrushes", "<u2"),
    ("leafWaterDataID", "<i2"),
]
DLEAF_T: Final = np.dtype([*_LEAF_HEAD, ("pad", "<i2")])  # lump version 1: 32 bytes
DLEAF_V0_T: Final = np.dtype([*_LEAF_HEAD, ("ambient", COMPRESSED_LIGHT_CUBE), ("pad", "<i2")])  # 56 bytes

DMODEL_T: Final = np.dtype(
    [
        ("mins", "<f4", (3,)),
        ("maxs", "<f4", (3,)),
        ("origin", "<f4", (3,)),
        ("headnode", "<i4"),
        ("firstface", "<i4"),
        ("numfaces", "<i4"),
    ]
)  # 48 bytes

DLEAF_AMBIENT_INDEX_T: Final = np.dtype([("ambientSampleCount", "<u2"), ("firstAmbientSample", "<u2")])
DLEAF_AMBIENT_LIGHTING_T: Final = np.dtype(
    [("cube", COMPRESSED_LIGHT_CUBE), ("x", "u1"), ("y", "u1"), ("z", "u1"), ("pad", "u1")]
)  # 28 bytes

# dworldlight_t. Lump version 0: 88 bytes; version 1 (CS:GO, Portal 2, L4D2, Xbox 360) inserts
# shadow_cast_offset after normal, so every later field moves 12 bytes.
_WORLDLIGHT_HEAD: Final = [("origin", "<f4", (3,)), ("intensity", "<f4", (3,)), ("normal", "<f4", (3,))]
_WORLDLIGHT_TAIL: Final = [
    ("cluster", "<i4"),
    ("type", "<i4"),  # emittype_t: EMIT_*
    ("style", "<i4"),
    ("stopdot", "<f4"),  # cos of the spot's inner angle
    ("stopdot2", "<f4"),  # cos of the outer angle
    ("exponent", "<f4"),
    ("radius", "<f4"),
    ("constant_attn", "<f4"),
    ("linear_attn", "<f4"),
    ("quadratic_attn", "<f4"),
    ("flags", "<i4"),  # DWL_FLAGS_*
    ("texinfo", "<i4"),
    ("owner", "<i4"),  # entity that this light is relative to
]
DWORLDLIGHT_V0_T: Final = np.dtype([*_WORLDLIGHT_HEAD, *_WORLDLIGHT_TAIL])  # 88 bytes
DWORLDLIGHT_V1_T: Final = np.dtype(
    [*_WORLDLIGHT_HEAD, ("shadow_cast_offset", "<f4", (3,)), *_WORLDLIGHT_TAIL]
)  # 100 bytes

# emittype_t (dworldlight_t.type).
EMIT_SURFACE: Final = 0
EMIT_POINT: Final = 1
EMIT_SPOTLIGHT: Final = 2
EMIT_SKYLIGHT: Final = 3  # the sun: normal is the direction its light travels
EMIT_QUAKELIGHT: Final = 4  # linear falloff, never written by VRAD
EMIT_SKYAMBIENT: Final = 5  # already in the leaf ambient cube
DWL_FLAGS_INAMBIENTCUBE: Final = 0x1  # baked into the leaf ambient cube already

# dleaf_t flags (the high 7 bits of area_flags).
LEAF_FLAGS_SKY: Final = 0x1  # the 3D skybox is visible from this leaf
LEAF_FLAGS_RADIAL: Final = 0x2  # has radial (local) lighting
LEAF_FLAGS_SKY2D: Final = 0x4  # the 2D skybox is visible from this leaf

LZMA_HEADER_SIZE: Final = 17  # "LZMA", uint32 actualSize, uint32 lzmaSize, 5 property bytes


# dgamelump_t: one entry of the game lump directory (lump 35, after an int32 lumpCount). ``id`` is
# a FourCC read as an int32 in the file's byte order: ``'sprp'`` is the bytes b"prps" in a
# little-endian file and b"sprp" in a big-endian one, the same int either way.
DGAMELUMP_T: Final = np.dtype(
    [("id", "<i4"), ("flags", "<u2"), ("version", "<u2"), ("fileofs", "<i4"), ("filelen", "<i4")]
)  # 16 bytes
GAMELUMP_FLAG_COMPRESSED: Final = 0x1  # Valve LZMA; filelen is the uncompressed size


def fourcc(text: str) -> int:
    """The int32 game lump id of a 4-character FourCC (``fourcc("sprp")``)."""
    raw = text.encode("ascii")
    if len(raw) != 4:
        raise ValueError(f"a FourCC has 4 characters, got {text!r}")
    return int.from_bytes(raw, "big", signed=True)


GAMELUMP_STATIC_PROPS: Final = fourcc("sprp")
GAMELUMP_DETAIL_PROPS: Final = fourcc("dprp")
GAMELUMP_DETAIL_PROP_LIGHTING: Final = fourcc("dplt")
GAMELUMP_DETAIL_PROP_LIGHTING_HDR: Final = fourcc("dplh")

STATIC_PROP_NAME_LENGTH: Final = 128  # StaticPropDictLump_t: one NUL-padded model path

# StaticPropLump_t flags (the byte at 31 before version 10 and in the CS:GO layouts; the uint32 at
# 64 in the 10/72 layout of TF2 and SDK 2013, where the byte at 31 is padding).
STATIC_PROP_FLAG_FADES: Final = 0x1
STATIC_PROP_USE_LIGHTING_ORIGIN: Final = 0x2  # lightingOrigin is meaningful only with this flag
STATIC_PROP_NO_DRAW: Final = 0x4
STATIC_PROP_IGNORE_NORMALS: Final = 0x8
STATIC_PROP_NO_SHADOW: Final = 0x10
STATIC_PROP_SCREEN_SPACE_FADE: Final = 0x20
STATIC_PROP_NO_PER_VERTEX_LIGHTING: Final = 0x40
STATIC_PROP_NO_SELF_SHADOWING: Final = 0x80
STATIC_PROP_NO_PER_TEXEL_LIGHTING: Final = 0x100

# StaticPropLump_t, one dtype per (sprp version, record size). Every layout starts with the same
# 56 bytes. ``lightingOrigin`` is garbage unless the prop's flags have 0x2
# (STATIC_PROP_USE_LIGHTING_ORIGIN): vbsp writes it only then. Where the record holds its flags
# in the uint32 at 64 (7/72, 10/72), the byte at 31 is named ``unused31`` (junk is seen there) and
# ``flags`` is the uint32; everywhere else ``flags`` is the byte at 31.


def _prop_head(flags_byte: str) -> list[tuple[Any, ...]]:
    return [
        ("origin", "<f4", (3,)),
        ("angles", "<f4", (3,)),  # pitch, yaw, roll in degrees
        ("propType", "<u2"),  # index into the model dictionary
        ("firstLeaf", "<u2"),  # into the sprp leaf list
        ("leafCount", "<u2"),
        ("solid", "u1"),
        (flags_byte, "u1"),
        ("skin", "<i4"),
        ("fadeMinDist", "<f4"),
        ("fadeMaxDist", "<f4"),
        ("lightingOrigin", "<f4", (3,)),  # garbage unless flags & 0x2
    ]


_PROP_V5: Final = [*_prop_head("flags"), ("forcedFadeScale", "<f4")]  # 60 bytes
_PROP_V6: Final = [*_PROP_V5, ("minDXLevel", "<u2"), ("maxDXLevel", "<u2")]  # 64 bytes
_PROP_V8: Final = [
    *_PROP_V5,
    ("minCPULevel", "u1"),
    ("maxCPULevel", "u1"),
    ("minGPULevel", "u1"),
    ("maxGPULevel", "u1"),
    ("diffuseModulation", "u1", (4,)),  # RGBA8
]  # 68 bytes
_PROP_V9: Final = [*_PROP_V8, ("disableX360", "u1"), ("pad69", "u1", (3,))]  # 72 bytes
_PROP_V10_CSGO: Final = [*_PROP_V9, ("flagsEx", "<u4")]  # 76 bytes
_PROP_V11: Final = [*_PROP_V10_CSGO, ("uniformScale", "<f4")]  # 80 bytes

STATIC_PROP_V4_T: Final = np.dtype(_prop_head("flags"))  # 56 bytes: early HL2
STATIC_PROP_V5_T: Final = np.dtype(_PROP_V5)  # HL2, CS:S, DoD:S
STATIC_PROP_V6_T: Final = np.dtype(_PROP_V6)  # Orange Box, GMod, Xbox 360
STATIC_PROP_V7_68_T: Final = np.dtype([*_PROP_V6, ("diffuseModulation", "u1", (4,))])  # early L4D
STATIC_PROP_V10_72_T: Final = np.dtype(
    [
        *_prop_head("unused31"),
        ("forcedFadeScale", "<f4"),
        ("minDXLevel", "<u2"),
        ("maxDXLevel", "<u2"),
        ("flags", "<u4"),  # the real flags
        ("lightmapResX", "<u2"),
        ("lightmapResY", "<u2"),
    ]
)  # 72 bytes: TF2, SDK 2013 (and TF2's transitional 7/72)
STATIC_PROP_V8_T: Final = np.dtype(_PROP_V8)  # L4D
STATIC_PROP_V9_T: Final = np.dtype(_PROP_V9)  # L4D2, Portal 2
STATIC_PROP_V10_76_T: Final = np.dtype(_PROP_V10_CSGO)  # old CS:GO
STATIC_PROP_V11_T: Final = np.dtype(_PROP_V11)  # CS:GO (BSP 21); Strata v12 has the same record
STATIC_PROP_V13_T: Final = np.dtype([*_PROP_V10_CSGO, ("scale", "<f4", (3,))])  # 88 bytes: Strata

# (sprp version, record size) -> record dtype: every pair of the reference's table.
# leafcube.bsp.staticprops decides which of them it decodes (7/68 is ambiguous, 11/80 only in BSP 21).
STATIC_PROP_LAYOUTS: Final[dict[tuple[int, int], np.dtype]] = {
    (4, 56): STATIC_PROP_V4_T,
    (5, 60): STATIC_PROP_V5_T,
    (6, 64): STATIC_PROP_V6_T,
    (7, 68): STATIC_PROP_V7_68_T,
    (7, 72): STATIC_PROP_V10_72_T,
    (8, 68): STATIC_PROP_V8_T,
    (9, 72): STATIC_PROP_V9_T,
    (10, 72): STATIC_PROP_V10_72_T,
    (10, 76): STATIC_PROP_V10_76_T,
    (11, 80): STATIC_PROP_V11_T,
    (12, 80): STATIC_PROP_V11_T,
    (13, 88): STATIC_PROP_V13_T,
}


def swapped(dtype: np.dtype) -> np.dtype:
    """The same struct with every multi-byte field big-endian (Xbox 360 files)."""
    return dtype.newbyteorder(">")


_EXPECTED_SIZES: Final = {
    "lump_t": (LUMP_T, 16),
    "dplane_t": (DPLANE_T, 20),
    "dnode_t": (DNODE_T, 32),
    "dleaf_t": (DLEAF_T, 32),
    "dleaf_version_0_t": (DLEAF_V0_T, 56),
    "dmodel_t": (DMODEL_T, 48),
    "dleafambientindex_t": (DLEAF_AMBIENT_INDEX_T, 4),
    "dleafambientlighting_t": (DLEAF_AMBIENT_LIGHTING_T, 28),
    "CompressedLightCube": (COMPRESSED_LIGHT_CUBE, 24),
    "dworldlight_t (version 0)": (DWORLDLIGHT_V0_T, 88),
    "dworldlight_t (version 1)": (DWORLDLIGHT_V1_T, 100),
    "dgamelump_t": (DGAMELUMP_T, 16),
    **{f"StaticPropLump_t ({v}/{size})": (dtype, size) for (v, size), dtype in STATIC_PROP_LAYOUTS.items()},
}
for _name, (_dtype, _size) in _EXPECTED_SIZES.items():
    assert _dtype.itemsize == _size, f"{_name} is {_dtype.itemsize} bytes, expected {_size}"


# --- world faces, lightmaps and displacements (leafcube.bsp.faces; source-faces-lightmaps.md) -------------------------

LUMP_TEXDATA: Final = 2
LUMP_VERTEXES: Final = 3
LUMP_TEXINFO: Final = 6
LUMP_FACES: Final = 7
LUMP_EDGES: Final = 12
LUMP_SURFEDGES: Final = 13
LUMP_DISPINFO: Final = 26
LUMP_DISP_VERTS: Final = 33
LUMP_PRIMITIVES: Final = 37
LUMP_PRIMINDICES: Final = 39
LUMP_TEXDATA_STRING_DATA: Final = 43
LUMP_TEXDATA_STRING_TABLE: Final = 44
LUMP_FACES_HDR: Final = 58
LUMP_NAMES.update(
    {
        LUMP_TEXDATA: "texdata",
        LUMP_VERTEXES: "vertexes",
        LUMP_TEXINFO: "texinfo",
        LUMP_FACES: "faces",
        LUMP_EDGES: "edges",
        LUMP_SURFEDGES: "surfedges",
        LUMP_DISPINFO: "dispinfo",
        LUMP_DISP_VERTS: "disp_verts",
        LUMP_PRIMITIVES: "primitives",
        LUMP_PRIMINDICES: "primindices",
        LUMP_TEXDATA_STRING_DATA: "texdata_string_data",
        LUMP_TEXDATA_STRING_TABLE: "texdata_string_table",
        LUMP_FACES_HDR: "faces_hdr",
    }
)

DVERTEX_T: Final = np.dtype([("point", "<f4", (3,))])  # 12 bytes
DEDGE_T: Final = np.dtype([("v", "<u2", (2,))])  # 4 bytes
SURFEDGE_T: Final = np.dtype([("edge", "<i4")])  # 4 bytes: negative = the edge walked backwards
DFACE_T: Final = np.dtype(
    [
        ("planenum", "<u2"),
        ("side", "u1"),
        ("onNode", "u1"),
        ("firstedge", "<i4"),
        ("numedges", "<i2"),
        ("texinfo", "<i2"),
        ("dispinfo", "<i2"),  # -1: not a displacement
        ("surfaceFogVolumeID", "<i2"),
        ("styles", "u1", (4,)),  # 255 = unused slot
        ("lightofs", "<i4"),  # byte offset into the lighting lump, -1 = none
        ("area", "<f4"),
        ("LightmapTextureMinsInLuxels", "<i4", (2,)),
        ("LightmapTextureSizeInLuxels", "<i4", (2,)),
        ("origFace", "<i4"),
        ("numPrims", "<u2"),  # low 15 bits; bit 15 = dynamic shadows off
        ("firstPrimID", "<u2"),
        ("smoothingGroups", "<u4"),
    ]
)  # 56 bytes
TEXINFO_T: Final = np.dtype(
    [("textureVecs", "<f4", (2, 4)), ("lightmapVecs", "<f4", (2, 4)), ("flags", "<i4"), ("texdata", "<i4")]
)  # 72 bytes
DTEXDATA_T: Final = np.dtype(
    [
        ("reflectivity", "<f4", (3,)),
        ("nameStringTableID", "<i4"),
        ("width", "<i4"),
        ("height", "<i4"),
        ("view_width", "<i4"),
        ("view_height", "<i4"),
    ]
)  # 32 bytes
STRING_TABLE_T: Final = np.dtype([("offset", "<i4")])  # 4 bytes: into lump 43
DPRIMITIVE_T: Final = np.dtype(
    [
        ("type", "u1"),  # 0: triangle list, 1: strip
        ("pad", "u1"),
        ("firstIndex", "<u2"),
        ("indexCount", "<u2"),
        ("firstVert", "<u2"),
        ("vertCount", "<u2"),
    ]
)  # 10 bytes
PRIMINDEX_T: Final = np.dtype([("index", "<u2")])  # 2 bytes
DDISPINFO_T: Final = np.dtype(
    [
        ("startPosition", "<f4", (3,)),
        ("DispVertStart", "<i4"),
        ("DispTriStart", "<i4"),
        ("power", "<i4"),
        ("minTess", "<i4"),
        ("smoothingAngle", "<f4"),
        ("contents", "<i4"),
        ("MapFace", "<u2"),
        ("pad", "<u2"),  # garbage in some maps
        ("LightmapAlphaStart", "<i4"),
        ("LightmapSamplePositionStart", "<i4"),
        ("edgeNeighbors", "u1", (48,)),  # [4][2] x 6 bytes, not decoded here
        ("cornerNeighbors", "u1", (40,)),  # [4] x 10 bytes
        ("allowedVerts", "<u4", (10,)),
    ]
)  # 176 bytes
DDISPVERT_T: Final = np.dtype([("vector", "<f4", (3,)), ("dist", "<f4"), ("alpha", "<f4")])  # 20 bytes

# texinfo.flags (bspflags.h SURF_*).
SURF_LIGHT: Final = 0x1
SURF_SKY2D: Final = 0x2
SURF_SKY: Final = 0x4
SURF_WARP: Final = 0x8
SURF_TRANS: Final = 0x10
SURF_NOPORTAL: Final = 0x20
SURF_TRIGGER: Final = 0x40
SURF_NODRAW: Final = 0x80
SURF_HINT: Final = 0x100
SURF_SKIP: Final = 0x200
SURF_NOLIGHT: Final = 0x400
SURF_BUMPLIGHT: Final = 0x800

for _name, (_dtype, _size) in {
    "dvertex_t": (DVERTEX_T, 12),
    "dedge_t": (DEDGE_T, 4),
    "dface_t": (DFACE_T, 56),
    "texinfo_t": (TEXINFO_T, 72),
    "dtexdata_t": (DTEXDATA_T, 32),
    "dprimitive_t": (DPRIMITIVE_T, 10),
    "ddispinfo_t": (DDISPINFO_T, 176),
    "CDispVert": (DDISPVERT_T, 20),
}.items():
    assert _dtype.itemsize == _size, f"{_name} is {_dtype.itemsize} bytes, expected {_size}"
