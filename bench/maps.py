"""Generated benchmark maps: balanced kd-trees up to the format's limits, and a >100 MB file.

Every map is made with :func:`leafcube.testing.testmap.build_map` (and, for the big file,
:func:`leafcube.testing.builder.write_bsp` with extra lumps) and cached under ``bench/.cache/maps/``
in a file whose name holds every parameter and a version tag, so changing the recipe makes new
files instead of reusing stale ones.

The tree (``kd_map``): ``leaves`` tree leaves in pairs. Every pair is a node splitting at z = 0
(one shared "floor" plane for all of them): the open upper leaf holds ``samples_per_leaf`` ambient
samples, the solid lower leaf borrows them (as real maps' solid leaves do). Above the pairs the
tree alternates x/y splits at a random position in the middle half of each region, so each of
those nodes has a plane of its own. With 65534 leaves that is 65533 nodes, 65535 leafs (with
vbsp's error leaf 0), 65534 planes (32767 distinct splits as plane pairs) and 65534 samples: the
16-bit limits of the format (65536).
"""

from __future__ import annotations

import os
import struct
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from leafcube.bsp import structs as s
from leafcube.testing.builder import Lump, write_bsp
from leafcube.testing.testmap import Borrow, Leaf, Sample, Split, build_map

RECIPE = "r3"  # bump when the recipe below changes: cached files are keyed by it
CACHE = Path(__file__).resolve().parent / ".cache" / "maps"
HALF_XY = 16000.0  # world box: x, y in [-16000, 16000], z in [-512, 512]
HALF_Z = 512.0


@dataclass(frozen=True)
class GeneratedMap:
    name: str
    path: Path
    params: dict[str, object]
    note: str


def _tree(
    rng: np.random.Generator,
    lo: list[float],
    hi: list[float],
    leaves: int,
    depth: int,
    samples_per_leaf: int,
    counter: list[int],
) -> Split | Leaf:
    if leaves == 2:  # a floor pair: open above z = 0 (lit), solid below (borrows the open leaf's samples)
        counter[0] += 1
        name = f"open{counter[0]}"
        samples = []
        for k in range(samples_per_leaf):
            q = tuple(int(v) for v in rng.integers(0, 256, size=3))
            r, g, b = (int(v) for v in rng.integers(16, 256, size=3))
            cube = tuple((max(0, r - 8 * f), max(0, g - 6 * f), max(0, b - 4 * f), -8 + (k % 2)) for f in range(6))
            samples.append(Sample(q, cube))  # type: ignore[arg-type]
        return Split(2, 0.0, Leaf(samples=samples, name=name), Leaf(contents=1, samples=Borrow(name)))
    if leaves == 1:
        counter[0] += 1
        return Leaf(samples=[Sample((128, 128, 128), ((100, 100, 100, -8),) * 6)], name=f"single{counter[0]}")
    axis = depth % 2
    span = hi[axis] - lo[axis]
    # a random split in the middle half, on a 1/64 grid: each node gets a plane of its own
    dist = float(np.round((lo[axis] + span * rng.uniform(0.25, 0.75)) * 64) / 64)
    front_leaves = 2 * ((leaves // 2 + 1) // 2)  # both halves even: every leaf ends in a floor pair
    back_leaves = leaves - front_leaves
    flo, fhi = list(lo), list(hi)
    blo, bhi = list(lo), list(hi)
    flo[axis] = dist
    bhi[axis] = dist
    front = _tree(rng, flo, fhi, front_leaves, depth + 1, samples_per_leaf, counter)
    back = _tree(rng, blo, bhi, back_leaves, depth + 1, samples_per_leaf, counter)
    return Split(axis, dist, front, back)


def kd_map(
    leaves: int, samples_per_leaf: int = 2, *, compress: bool = False, seed: int = 0, log: bool = True
) -> GeneratedMap:
    """A balanced kd-tree map with ``leaves`` tree leaves (even), cached."""
    if leaves % 2:
        raise ValueError("leaves must be even (they come in floor pairs)")
    tag = f"kd_l{leaves}_s{samples_per_leaf}_seed{seed}{'_lzma' if compress else ''}_{RECIPE}"
    path = CACHE / f"{tag}.bsp"
    params: dict[str, object] = {"leaves": leaves, "samples_per_leaf": samples_per_leaf, "lzma": compress}
    note = f"kd-tree, {leaves} tree leaves" + (", every lump LZMA" if compress else "")
    if not path.exists():
        if log:
            print(f"  generating {path.name} ...", file=sys.stderr, flush=True)
        sys.setrecursionlimit(10000)
        rng = np.random.default_rng(seed)
        tree = _tree(rng, [-HALF_XY, -HALF_XY, -HALF_Z], [HALF_XY, HALF_XY, HALF_Z], leaves, 0, samples_per_leaf, [0])
        built = build_map(
            tree,
            ((-HALF_XY, -HALF_XY, -HALF_Z), (HALF_XY, HALF_XY, HALF_Z)),
            hdr="none",
            compress=compress,
            error_leaf=Leaf(contents=1, samples=Borrow("open1")),
        )
        _write(path, write_bsp(_compiled_extras(built.lumps, len(built.leaves)), version=20))
    return GeneratedMap(tag, path, params, note)


def big_file_map(pak_mb: int = 96, lighting_mb: int = 16, leaves: int = 4096) -> GeneratedMap:
    """A map over 100 MB whose unneeded lumps are huge: ``pak_mb`` MiB of random bytes in the pakfile
    lump (40) and ``lighting_mb`` MiB in the LDR lighting lump (8); the tree is :func:`kd_map`'s."""
    tag = f"big_pak{pak_mb}_light{lighting_mb}_l{leaves}_{RECIPE}"
    path = CACHE / f"{tag}.bsp"
    params: dict[str, object] = {"leaves": leaves, "pak_mb": pak_mb, "lighting_mb": lighting_mb}
    note = f"kd-tree, {leaves} tree leaves, + {pak_mb} MiB pakfile and {lighting_mb} MiB lighting of random bytes"
    if not path.exists():
        print(f"  generating {path.name} ...", file=sys.stderr, flush=True)
        rng = np.random.default_rng(1)
        tree = _tree(rng, [-HALF_XY, -HALF_XY, -HALF_Z], [HALF_XY, HALF_XY, HALF_Z], leaves, 0, 2, [0])
        built = build_map(
            tree,
            ((-HALF_XY, -HALF_XY, -HALF_Z), (HALF_XY, HALF_XY, HALF_Z)),
            hdr="none",
            error_leaf=Leaf(contents=1, samples=Borrow("open1")),
        )
        lumps = _compiled_extras(built.lumps, len(built.leaves))
        lumps[s.LUMP_LIGHTING] = Lump(rng.bytes(lighting_mb << 20), 1)
        lumps[40] = Lump(rng.bytes(pak_mb << 20))
        _write(path, write_bsp(lumps, version=20))
    return GeneratedMap(tag, path, params, note)


def _compiled_extras(lumps: Mapping[int, Lump], leaf_count: int) -> dict[int, Lump]:
    """The lumps every compiled map has and build_map leaves empty: an empty game lump directory
    (lump 35: count 0), an empty physics collision list (lump 29: the -1 terminator) and one
    uint16 min-distance-to-water per leaf (lump 46: 65535, no water). Without them srctools
    refuses the file or drops its leafs, though no compiled map lacks them. leafcube reads none."""
    out = dict(lumps)
    out[35] = Lump(struct.pack("<i", 0))
    out[29] = Lump(struct.pack("<4i", -1, 0, 0, 0))
    out[46] = Lump(np.full(leaf_count, 0xFFFF, dtype="<u2").tobytes())
    return out


def _write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_bytes(data)
    os.replace(tmp, path)


# The maps the benchmark uses: the scaling series (the last one at the format's limits), an LZMA
# map (no shared PC map has LZMA lumps) and the big file.
SCALING_LEAVES = (1024, 4096, 16384, 65534)


def all_generated() -> list[GeneratedMap]:
    maps = [kd_map(n) for n in SCALING_LEAVES]
    maps.append(kd_map(4096, compress=True))
    maps.append(big_file_map())
    return maps


if __name__ == "__main__":
    for m in all_generated():
        print(m.name, m.path.stat().st_size)
