"""Leaf ambient lighting in the three layouts real maps use, read into one form.

Layouts (see ``source-leaf-ambient.md``):

``inline``
    Leaf lump version 0 (v19 maps): a CompressedLightCube inside every 56-byte leaf. LDR only.
``per-leaf``
    Older v20 maps: the index lump is empty and the sample lump holds one bare 24-byte cube per
    leaf (its lump version field is garbage, often its own length).
``indexed``
    The current layout: an index lump (one ``dleafambientindex_t`` per leaf) and 28-byte samples.

Each side (HDR or LDR) that a map has is read as an :class:`AmbientSide`: one index entry per leaf
and an array of ``dleafambientlighting_t`` samples. The old layouts become one sample per leaf at
quantised position (0, 0, 0); with one sample the weighted average does not depend on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

import numpy as np

from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import (
    COMPRESSED_LIGHT_CUBE,
    DLEAF_AMBIENT_INDEX_T,
    DLEAF_AMBIENT_LIGHTING_T,
    LUMP_LEAF_AMBIENT_INDEX,
    LUMP_LEAF_AMBIENT_INDEX_HDR,
    LUMP_LEAF_AMBIENT_LIGHTING,
    LUMP_LEAF_AMBIENT_LIGHTING_HDR,
    LUMP_LIGHTING,
    LUMP_LIGHTING_HDR,
)
from leafcube.errors import BspFormatError

# VRAD writes 1..16 samples for a leaf it lights; the engine reads any ambientSampleCount.
MAX_LEAF_SAMPLES: Final = 16

Flavour = Literal["hdr", "ldr"]
Layout = Literal["inline", "per-leaf", "indexed"]

_LUMPS: dict[Flavour, tuple[int, int]] = {
    "hdr": (LUMP_LEAF_AMBIENT_INDEX_HDR, LUMP_LEAF_AMBIENT_LIGHTING_HDR),
    "ldr": (LUMP_LEAF_AMBIENT_INDEX, LUMP_LEAF_AMBIENT_LIGHTING),
}
LIGHTMAP_LUMP: dict[Flavour, int] = {"hdr": LUMP_LIGHTING_HDR, "ldr": LUMP_LIGHTING}


@dataclass(frozen=True)
class AmbientSide:
    """One flavour's ambient data as the BSP holds it, before borrowing is resolved.

    ``counts`` and ``firsts`` (int64, one per leaf) are the index's ``ambientSampleCount`` and
    ``firstAmbientSample``; ``samples`` are ``dleafambientlighting_t`` records.

    ``all_zero``: every cube of every sample is zero. ``placeholder``: the side VRAD did not compute,
    what vbsp writes in its place: one all-zero sample per leaf *and* an empty lightmap lump for that
    side (8 LDR, 53 HDR), since VRAD writes a side's lightmaps with its cubes. All-zero cubes beside
    a non-empty lightmap lump (or more than one sample in a leaf) are a side VRAD computed black:
    real data (``all_zero`` and not ``placeholder``). Non-zero cubes are real whatever lump 8/53 holds.
    """

    flavour: Flavour
    layout: Layout
    counts: np.ndarray
    firsts: np.ndarray
    samples: np.ndarray
    placeholder: bool
    lumps: tuple[int, ...]
    all_zero: bool = False


def _side(
    flavour: Flavour,
    layout: Layout,
    counts: np.ndarray,
    firsts: np.ndarray,
    samples: np.ndarray,
    lumps: tuple[int, ...],
    lightmaps: bool,
) -> AmbientSide:
    all_zero = len(samples) > 0 and not np.ascontiguousarray(samples["cube"]).view(np.uint8).any()
    one_per_leaf = bool(np.all(counts == 1))
    placeholder = all_zero and one_per_leaf and not lightmaps
    return AmbientSide(flavour, layout, counts, firsts, samples, placeholder, lumps, all_zero)


def _one_sample_per_leaf(
    flavour: Flavour, layout: Layout, cubes: np.ndarray, lumps: tuple[int, ...], lightmaps: bool
) -> AmbientSide:
    count = len(cubes)
    counts = np.ones(count, dtype=np.int64)
    firsts = np.arange(count, dtype=np.int64)
    samples = np.zeros(count, dtype=DLEAF_AMBIENT_LIGHTING_T)
    samples["cube"] = cubes
    return _side(flavour, layout, counts, firsts, samples, lumps, lightmaps)


def has_lightmaps(bsp: BspFile, flavour: Flavour) -> bool:
    """Whether the side's lightmap lump (8 LDR, 53 HDR) is non-empty: VRAD computed that side."""
    return bsp.stored_length(LIGHTMAP_LUMP[flavour]) > 0


def read_inline_side(bsp: BspFile, leafs: np.ndarray, leaf_lump: int) -> AmbientSide:
    """The LDR side of a map whose leaf lump is version 0 (cube inline in each leaf)."""
    return _one_sample_per_leaf("ldr", "inline", leafs["ambient"], (leaf_lump,), has_lightmaps(bsp, "ldr"))


def read_side(bsp: BspFile, flavour: Flavour, leaf_count: int) -> AmbientSide | None:
    """One flavour's ambient side from lumps 51/55 (HDR) or 52/56 (LDR); None when both are empty."""
    index_lump, sample_lump = _LUMPS[flavour]
    if bsp.stored_length(index_lump) == 0:
        if bsp.stored_length(sample_lump) == 0:
            return None
        data = bsp.lump_bytes(sample_lump)
        if len(data) != leaf_count * COMPRESSED_LIGHT_CUBE.itemsize:
            raise BspFormatError(
                f"{bsp.where(sample_lump)}: the index lump {index_lump} is empty, so expected one 24-byte cube "
                f"per leaf ({leaf_count * COMPRESSED_LIGHT_CUBE.itemsize} bytes for {leaf_count} leafs), "
                f"found {len(data)} bytes"
            )
        cubes = np.frombuffer(data, dtype=COMPRESSED_LIGHT_CUBE)
        return _one_sample_per_leaf(flavour, "per-leaf", cubes, (sample_lump,), has_lightmaps(bsp, flavour))
    index = bsp.lump_array(index_lump, DLEAF_AMBIENT_INDEX_T)
    samples = bsp.lump_array(sample_lump, DLEAF_AMBIENT_LIGHTING_T)
    if len(index) != leaf_count:
        raise BspFormatError(f"{bsp.where(index_lump)}: expected one entry per leaf ({leaf_count}), found {len(index)}")
    counts = index["ambientSampleCount"].astype(np.int64)
    firsts = index["firstAmbientSample"].astype(np.int64)
    return _side(flavour, "indexed", counts, firsts, samples, (index_lump, sample_lump), has_lightmaps(bsp, flavour))


@dataclass(frozen=True)
class ResolvedAmbient:
    """Per-leaf ambient after borrowing: ``leaf_ambient`` int32 [L, 3] = (source leaf, first, count).

    Source leaf -1 with count 0 means the leaf has no ambient light.
    """

    leaf_ambient: np.ndarray
    warnings: tuple[str, ...]


def resolve_borrowing(side: AmbientSide, where: str) -> ResolvedAmbient:
    """Resolve zero-sample leaves to the leaf they borrow from, as the engine's lookup does.

    A leaf with ``ambientSampleCount == 0`` stores a leaf index in ``firstAmbientSample``: the
    leaf whose samples (and bounds) light it. One pointing to itself has no ambient light.
    """
    warnings: list[str] = []
    counts, firsts = side.counts, side.firsts
    leaf_count = len(counts)
    sample_count = len(side.samples)
    if side.layout == "indexed" and sample_count > 0xFFFF:
        warnings.append(
            f"{where}: {sample_count} ambient samples overflow the 16-bit firstAmbientSample; "
            "using the stored 16-bit values as the engine does"
        )
    own = counts > 0
    crowded = np.flatnonzero(counts > MAX_LEAF_SAMPLES) if side.layout == "indexed" else np.zeros(0, np.int64)
    if crowded.size:
        i = int(crowded[0])
        warnings.append(
            f"{where}: {crowded.size} leaf(s) hold more than the {MAX_LEAF_SAMPLES} ambient samples VRAD writes "
            f"(leaf {i}: {counts[i]}); using them all, as the engine does"
        )
    ends = firsts + counts
    bad = np.flatnonzero(own & (ends > sample_count))
    if bad.size:
        i = int(bad[0])
        raise BspFormatError(
            f"{where}: leaf {i}'s ambient samples {firsts[i]}..{ends[i] - 1} run past the {sample_count} samples"
        )
    leaves = np.arange(leaf_count, dtype=np.int64)
    lender = np.where(own, leaves, firsts)
    borrowing = ~own & (lender != leaves)
    out_of_range = np.flatnonzero(borrowing & (lender >= leaf_count))
    if out_of_range.size:
        i = int(out_of_range[0])
        raise BspFormatError(f"{where}: leaf {i} borrows ambient light from leaf {lender[i]}, of {leaf_count}")
    lender_in = np.where(borrowing, lender, leaves)
    chained = np.flatnonzero(borrowing & ~own[lender_in])
    if chained.size:
        i = int(chained[0])
        raise BspFormatError(
            f"{where}: leaf {i} borrows ambient light from leaf {lender[i]}, which has no samples of its own"
        )
    lit = own | borrowing
    out = np.empty((leaf_count, 3), dtype=np.int32)
    out[:, 0] = np.where(lit, lender_in, -1)
    out[:, 1] = np.where(lit, firsts[lender_in], 0)
    out[:, 2] = np.where(lit, counts[lender_in], 0)
    return ResolvedAmbient(out, tuple(warnings))
