"""leafcube.bsp.faces: the face lumps of designed maps read back as written; broken indices refused
with the lump and record named; the reference's invariants on the shared maps."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from conftest import real_map_params, require_real_maps
from designed_maps import build_rooms
from leafcube.bsp.faces import decode_luxels, read_faces
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import (
    DDISPINFO_T,
    DFACE_T,
    LUMP_DISPINFO,
    LUMP_EDGES,
    LUMP_FACES,
    LUMP_FACES_HDR,
    LUMP_LIGHTING,
    LUMP_LIGHTING_HDR,
    LUMP_SURFEDGES,
    LUMP_TEXINFO,
    TEXINFO_T,
)
from leafcube.errors import BspFormatError
from leafcube.testing.builder import Lump, write_bsp
from leafcube.testing.faces import DesignedDisplacement, DesignedFace, face_lumps

LUX = np.arange(3 * 3 * 4, dtype=np.uint8).reshape(3, 3, 4)
SQUARE = ((0.0, 0.0, 0.0), (0.0, 32.0, 0.0), (32.0, 32.0, 0.0), (32.0, 0.0, 0.0))
TRIANGLE = ((64.0, 0.0, 0.0), (64.0, 16.0, 0.0), (80.0, 0.0, 0.0))


def _faces() -> list[DesignedFace]:
    disp = DesignedFace(
        vertices=tuple((x, y, 50.0) for x, y, _ in SQUARE),  # type: ignore[misc]
        normal=(0, 0, 1),
        luxels=np.zeros((5, 5, 4), np.uint8),
        displacement=DesignedDisplacement(power=2, offsets=np.zeros((25, 3))),
    )
    return [
        DesignedFace(vertices=SQUARE, normal=(0, 0, 1), luxels=LUX),
        DesignedFace(vertices=TRIANGLE, normal=(0, 0, 1), luxels=LUX[:2, :2]),  # odd: negative surfedges
        disp,
    ]


def _write(tmp_path: Path, change: Callable[[dict[int, Lump]], None] | None = None, **kw: object) -> Path:
    built = build_rooms("indexed", **kw)  # type: ignore[arg-type]
    lumps = face_lumps(built, _faces())
    if change is not None:
        change(lumps)
    path = tmp_path / "faces.bsp"
    path.write_bytes(write_bsp(lumps, version=built.version))
    return path


def test_designed_faces_read_back(tmp_path: Path) -> None:
    with BspFile(_write(tmp_path)) as bsp:
        m = read_faces(bsp, "ldr")
    assert len(m.faces) == 3 and m.geometry_lump == LUMP_FACES
    assert int(m.models[0]["numfaces"]) == 3
    verts, starts = m.face_vertices(np.arange(3))
    assert starts.tolist() == [0, 4, 7, 11]
    np.testing.assert_array_equal(m.vertexes[verts[:4]], SQUARE)
    np.testing.assert_array_equal(m.vertexes[verts[4:7]], TRIANGLE)  # walked through negative surfedges
    assert np.all(m.surfedges[m.faces["firstedge"][1] : m.faces["firstedge"][1] + 3] < 0)
    assert m.names == ("DEV/DEV_MEASUREGENERIC01",) * 3
    assert m.lighting_flavour == "ldr"
    ofs = int(m.faces["lightofs"][0])
    assert m.lighting[ofs : ofs + LUX.size].tobytes() == LUX.tobytes()
    assert m.luxels_per_map(np.arange(3)).tolist() == [9, 4, 25]
    assert m.faces["dispinfo"].tolist() == [-1, -1, 0] and m.dispinfo["power"].tolist() == [2]


@pytest.mark.parametrize(
    ("raw", "want"),
    [
        ((255, 128, 0, 0), (1.0, 128 / 255, 0.0)),
        ((10, 20, 30, 2), (40 / 255, 80 / 255, 120 / 255)),
        ((200, 100, 50, 0xFE), (50 / 255, 25 / 255, 12.5 / 255)),  # exponent -2
        ((0, 0, 0, 0x80), (0.0, 0.0, 0.0)),
    ],
)
def test_decode_luxels(raw: tuple[int, int, int, int], want: tuple[float, float, float]) -> None:
    np.testing.assert_allclose(decode_luxels(np.array([raw], np.uint8)), [want], rtol=1e-12)


def test_lighting_sides_pair_with_their_face_lumps(tmp_path: Path) -> None:
    def hdr_differs(lumps: dict[int, Lump]) -> None:
        faces = np.frombuffer(lumps[LUMP_FACES_HDR].data, DFACE_T).copy()
        faces["lightofs"] += 8  # the HDR side's offsets, in a lump 8 bytes longer
        lumps[LUMP_FACES_HDR] = Lump(faces.tobytes(), 1)
        lumps[LUMP_LIGHTING_HDR] = Lump(b"\x07" * 8 + lumps[LUMP_LIGHTING_HDR].data, 1)

    path = _write(tmp_path, hdr_differs)
    with BspFile(path) as bsp:
        ldr, hdr, none = read_faces(bsp, "ldr"), read_faces(bsp, "hdr"), read_faces(bsp, None)
    assert int(hdr.faces["lightofs"][0]) == int(ldr.faces["lightofs"][0]) + 8
    assert hdr.lighting.tobytes()[8:] == ldr.lighting.tobytes()
    assert none.lighting_flavour is None and np.all(none.faces["lightofs"] == -1)


def test_one_sided_compile_leaves_the_other_side_unlit(tmp_path: Path) -> None:
    with BspFile(_write(tmp_path, hdr="none")) as bsp:
        m = read_faces(bsp, "hdr")
    assert m.lighting_flavour is None and np.all(m.faces["lightofs"] == -1)
    assert any("lump 53" in w and "empty" in w for w in m.warnings)


def test_geometry_from_faces_hdr_when_lump_7_is_empty(tmp_path: Path) -> None:
    """The Xbox 360 layout: lump 7 empty, FACES_HDR holds the geometry."""

    def drop_7(lumps: dict[int, Lump]) -> None:
        lumps[LUMP_FACES] = Lump(b"")
        lumps[LUMP_LIGHTING] = Lump(b"")

    with BspFile(_write(tmp_path, drop_7)) as bsp:
        m = read_faces(bsp, "hdr")
    assert m.geometry_lump == LUMP_FACES_HDR and len(m.faces) == 3 and m.lighting_flavour == "hdr"


def _patch(lump: int, dtype: np.dtype, field: str, index: int, value: int) -> Callable[[dict[int, Lump]], None]:
    def change(lumps: dict[int, Lump]) -> None:
        for target in (lump, LUMP_FACES_HDR) if lump == LUMP_FACES else (lump,):
            arr = np.frombuffer(lumps[target].data, dtype).copy()
            arr[field][index] = value
            lumps[target] = Lump(arr.tobytes(), lumps[target].version)

    return change


def _raw(lump: int, data: Callable[[bytes], bytes]) -> Callable[[dict[int, Lump]], None]:
    def change(lumps: dict[int, Lump]) -> None:
        lumps[lump] = Lump(data(lumps[lump].data), lumps[lump].version)

    return change


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (_patch(LUMP_FACES, DFACE_T, "planenum", 1, 60000), "faces): face 1: planenum outside"),
        (_patch(LUMP_FACES, DFACE_T, "texinfo", 0, 9), "face 0: texinfo outside -1..2"),
        (_patch(LUMP_FACES, DFACE_T, "firstedge", 2, 10), "face 2: edges past 11 surfedges"),
        (_patch(LUMP_FACES, DFACE_T, "dispinfo", 0, 3), "face 0: dispinfo outside -1..1"),
        (_patch(LUMP_FACES, DFACE_T, "lightofs", 0, 10**6), "face 0: expected its lightmaps at bytes 1000000"),
        (_patch(LUMP_TEXINFO, TEXINFO_T, "texdata", 1, 5), "texinfo 1: texdata outside the 3 texdata"),
        (_patch(LUMP_DISPINFO, DDISPINFO_T, "power", 0, 5), "displacement 0: expected power 2..4, found 5"),
        (_raw(LUMP_SURFEDGES, lambda d: d[:-4] + np.int32(-99).tobytes()), "surfedge 10: edge 99 outside the 12"),
        (_raw(LUMP_EDGES, lambda d: d[:-4] + np.array([0, 999], "<u2").tobytes()), "edge 11: a vertex outside"),
        (_raw(LUMP_FACES, lambda d: d[:-3]), "expected a multiple of 56 bytes"),
    ],
)
def test_broken_indices_are_refused(tmp_path: Path, change: Callable[[dict[int, Lump]], None], message: str) -> None:
    path = _write(tmp_path, change)
    with BspFile(path) as bsp, pytest.raises(BspFormatError, match=r".*") as caught:
        read_faces(bsp, "ldr")
    assert message in str(caught.value) and "faces.bsp" in str(caught.value)


# --- shared maps: the reference's invariants (source-faces-lightmaps.md section 5) ------------------------------


@pytest.mark.parametrize("path", real_map_params())
def test_real_map_face_invariants(path: Path | None) -> None:
    require_real_maps()
    assert path is not None
    with BspFile(path) as bsp:
        m = read_faces(bsp, None)
        original = bsp.lump_array(27, DFACE_T)
        hdr = bsp.lump_array(LUMP_FACES_HDR, DFACE_T) if bsp.stored_length(LUMP_FACES) else None
        plain = bsp.lump_array(LUMP_FACES, DFACE_T)
    # surfedges: faces and original faces tile them exactly
    ranges = np.concatenate([np.stack([f["firstedge"], f["numedges"]], 1) for f in (m.faces, original)])
    ranges = ranges[np.argsort(ranges[:, 0], kind="stable")]
    assert ranges[0, 0] == 0 and np.all(ranges[1:, 0] == ranges[:-1, 0] + ranges[:-1, 1])
    assert ranges[-1].sum() == len(m.surfedges)
    # every chain closes: the end of edge k is the start of edge k + 1
    e = m.surfedges.astype(np.int64)
    start = np.where(e >= 0, m.edges[np.abs(e), 0], m.edges[np.abs(e), 1])
    end = np.where(e >= 0, m.edges[np.abs(e), 1], m.edges[np.abs(e), 0])
    verts, starts = m.face_vertices(np.arange(len(m.faces)))
    nxt = np.arange(len(verts)) + 1
    nxt[starts[1:] - 1] = starts[:-1]
    firsts = np.repeat(m.faces["firstedge"].astype(np.int64), np.diff(starts))
    k = firsts + np.arange(len(verts)) - np.repeat(starts[:-1], np.diff(starts))
    assert np.array_equal(end[k], start[k[nxt]])
    assert np.array_equal(m.faces["side"], m.faces["planenum"] & 1)
    if hdr is not None and len(hdr):  # FACES_HDR = FACES but for the lighting fields
        same = [n for n in DFACE_T.names if n not in ("lightofs", "styles")]
        for name in same:
            assert np.array_equal(hdr[name], plain[name]), name


def test_corrupted_face_lumps_raise_only_leafcube_errors(tmp_path: Path) -> None:
    """Random bytes over each face lump: the preview either builds or refuses with a LeafcubeError (no traceback,
    no NaN in the GLB's JSON)."""
    from leafcube.errors import LeafcubeError
    from leafcube.preview.build import preview

    rng = np.random.default_rng(7)
    lumps_hit = (LUMP_FACES, LUMP_TEXINFO, LUMP_EDGES, LUMP_SURFEDGES, LUMP_DISPINFO, 3, 33, 37, 39, LUMP_LIGHTING)
    outcomes = {"built": 0, "refused": 0}
    for trial in range(60):
        lump = lumps_hit[trial % len(lumps_hit)]

        def scramble(lumps: dict[int, Lump], lump: int = lump) -> None:
            data = bytearray(lumps[lump].data if lump in lumps else b"")
            for _ in range(1 + int(rng.integers(0, 8))):
                if data:
                    data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
            lumps[lump] = Lump(bytes(data), lumps[lump].version if lump in lumps else 0)

        path = _write(tmp_path, scramble)
        try:
            preview(path)
            outcomes["built"] += 1
        except LeafcubeError:
            outcomes["refused"] += 1
    assert outcomes["built"] > 0 and outcomes["refused"] > 0, outcomes
