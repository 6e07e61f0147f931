"""LUMP_VISIBILITY (4): the potentially visible set (PVS) VVIS computes between clusters.

Layout: int32 numclusters, int32 bitofs[numclusters][2] ([0] PVS, [1] PAS: byte offsets from the
start of the lump), then run-length coded rows of ``(numclusters + 7) >> 3`` bytes, cluster j being
bit ``j & 7`` of byte ``j >> 3``. A non-zero byte is copied; a zero byte is followed by a count n
of zero bytes (VVIS writes 1..255). Big-endian (Xbox 360) files store the ints big-endian.

What is accepted, and why
-------------------------
- An empty lump means vvis did not run: :func:`read_visibility` returns ``None`` (everything
  visible).
- A zero run that overshoots the end of its row is clamped to the row, as the engine's decoder does
  (it warns "Vis decompression overrun"). VVIS never writes one: none of the 14 real maps with vis
  data has one (measured: every row ends exactly on a token boundary, and rows lie back to back).
- Everything else that is malformed raises :class:`~pipeline.errors.BspFormatError`: a lump shorter
  than its header, a negative ``numclusters``, more than ``MAX_MAP_CLUSTERS`` (65,536) or so many
  that the decoded [C, C] matrix would exceed :func:`~pipeline.bsp.lzma.inflate_limit` of the file
  (the same allowance an LZMA lump gets; 874 clusters, the largest real map here, need 0.8 MB), an
  offset inside the header or past the lump, and a row whose data runs past the end of the lump.
  PAS offsets are range-checked too, though only the PVS is decoded.

Decoding is vectorised: the token stream from the first PVS row to as far as the PVS rows can reach
is parsed once, and each row is a gather from it (cs_crackhouse, 874 clusters: about 4 ms). A row may
start anywhere (rows may share data or start inside another row's token); such starts are resolved
in O(1) each, so hostile input costs about what its decoded matrix costs, never a Python loop per
byte (4,096 clusters sharing one row, a 16 MiB matrix from a 34 KB lump: under 0.1 s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from pipeline.bsp.lumps import BspFile
from pipeline.bsp.lzma import inflate_limit
from pipeline.bsp.structs import LUMP_VISIBILITY
from pipeline.errors import BspFormatError

__all__ = ["MAX_MAP_CLUSTERS", "Visibility", "read_visibility"]

MAX_MAP_CLUSTERS: Final = 65536  # bspfile.h
_DVIS_PVS: Final = 0
_DVIS_PAS: Final = 1
_CHUNK: Final = 1 << 20  # decoded bytes gathered at a time (bounds the int64 index arrays)


@dataclass(frozen=True)
class Visibility:
    """The decoded PVS: ``pvs[a, b]`` is True when cluster b is potentially visible from cluster a."""

    num_clusters: int
    pvs: np.ndarray[Any, np.dtype[np.bool_]]  # bool [num_clusters, num_clusters]


def read_visibility(bsp: BspFile) -> Visibility | None:
    """The map's PVS, or ``None`` when the visibility lump is empty (vvis was not run)."""
    data = bsp.lump_bytes(LUMP_VISIBILITY)
    if not data:
        return None
    where = bsp.where(LUMP_VISIBILITY)
    int32 = np.dtype(">i4" if bsp.big_endian else "<i4")
    if len(data) < 4:
        raise BspFormatError(f"{where}: expected at least 4 bytes (int32 numclusters), found {len(data)}")
    clusters = int(np.frombuffer(data, dtype=int32, count=1)[0])
    if clusters < 0:
        raise BspFormatError(f"{where}: expected numclusters >= 0, found {clusters}")
    header = 4 + 8 * clusters
    if header > len(data):
        raise BspFormatError(
            f"{where}: numclusters {clusters} needs a {header}-byte header (int32 numclusters + "
            f"{clusters} PVS/PAS offset pairs), but the lump is {len(data)} bytes"
        )
    limit = inflate_limit(bsp.size)
    if clusters > MAX_MAP_CLUSTERS or clusters * clusters > limit:
        raise BspFormatError(
            f"{where}: numclusters {clusters} is over the limit: expected at most {MAX_MAP_CLUSTERS} clusters "
            f"and a decoded {clusters}x{clusters} PVS of at most {limit} bytes for this {bsp.size}-byte file"
        )
    if clusters == 0:
        return Visibility(0, np.zeros((0, 0), dtype=np.bool_))

    offsets = np.frombuffer(data, dtype=int32, count=2 * clusters, offset=4).reshape(clusters, 2).astype(np.int64)
    for column, name in ((_DVIS_PVS, "PVS"), (_DVIS_PAS, "PAS")):
        bad = np.flatnonzero((offsets[:, column] < header) | (offsets[:, column] >= len(data)))
        if bad.size:
            first = int(bad[0])
            raise BspFormatError(
                f"{where}: expected {name} row offsets in {header}..{len(data) - 1} (after the header, inside "
                f"the lump), found {int(offsets[first, column])} for cluster {first} ({bad.size} bad offsets)"
            )
    row_bytes = (clusters + 7) >> 3
    pvs_rows = offsets[:, _DVIS_PVS]
    # Parse only as far as the PVS rows can reach (2 bytes per decoded byte at most, with VVIS's
    # counts of 1..255), so the PAS after them costs nothing; all the data if that is not enough.
    first = int(pvs_rows.min())
    reach = min(len(data), int(pvs_rows.max()) + 2 * row_bytes + 2)
    for stop in dict.fromkeys((reach, len(data))):
        stream = _TokenStream(np.frombuffer(data, dtype=np.uint8, offset=first, count=stop - first))
        rows, lacking = stream.rows(pvs_rows - first, row_bytes)
        if not lacking.any():
            break
    else:
        short = np.flatnonzero(lacking)
        r = int(short[0])
        raise BspFormatError(
            f"{where}: the PVS row of cluster {r} at byte {int(pvs_rows[r])} runs past the end of the lump: "
            f"expected {row_bytes} decoded bytes, found {row_bytes - int(lacking[r])} ({short.size} rows affected)"
        )
    pvs = np.unpackbits(rows, axis=1, count=clusters, bitorder="little").view(np.bool_)
    return Visibility(clusters, pvs)


class _TokenStream:
    """The run-length tokens of ``buf``, parsed as if decoding from its first byte.

    Every position that follows a non-zero byte starts a token whatever byte decoding began at (a
    decoder steps over a position only from a zero byte just before it), so all parses agree from
    there on and differ only inside runs of zero bytes, by parity. A row that starts off this parse
    rejoins it within one token, which :meth:`_entry` works out from the end of the zero run.
    """

    def __init__(self, buf: np.ndarray[Any, np.dtype[np.uint8]]) -> None:
        n = len(buf)
        self.buf = buf
        zeros = np.flatnonzero(buf == 0)  # few: VVIS writes a zero only to start a zero run
        first = np.flatnonzero(np.diff(zeros, prepend=-2) != 1)  # index in zeros of each run's first zero
        self.run_start = zeros[first]
        run_length = np.diff(first, append=len(zeros))
        self.run_end = self.run_start + run_length  # exclusive
        # Inside a run the parse starts a token at even offsets; after an odd run the next byte is the
        # count of the run's last zero token, not a token.
        in_run = zeros - np.repeat(self.run_start, run_length)
        is_start = buf != 0
        odd = self.run_end[(run_length % 2 == 1) & (self.run_end < n)]
        is_start[odd] = False
        is_start[zeros[in_run % 2 == 0]] = True
        self.starts = np.flatnonzero(is_start)
        self.values = buf[self.starts]
        counts = np.ones(len(self.starts), dtype=np.int64)
        zero_tokens = np.flatnonzero(self.values == 0)
        count_at = self.starts[zero_tokens] + 1
        # A zero byte that ends the buffer has no count: it yields nothing, so a row needing it runs out.
        counts[zero_tokens] = np.where(count_at < n, buf[np.minimum(count_at, n - 1)], 0)
        self.ends = np.cumsum(counts)  # decoded offset just past each token
        self.total = int(self.ends[-1]) if len(self.ends) else 0

    def _decoded_at(self, positions: np.ndarray[Any, np.dtype[np.int64]]) -> np.ndarray[Any, np.dtype[np.int64]]:
        """Decoded offset where the parse's token at each position starts (``len(buf)``: the total)."""
        token = np.searchsorted(self.starts, positions)
        before = np.concatenate(([0], self.ends))
        return before[token]

    def _entry(self, pos: int) -> tuple[int, int, int]:
        """(prefix value, prefix count, position where the parse is rejoined) for a row off the parse."""
        buf, n = self.buf, len(self.buf)
        if buf[pos] != 0:  # the count byte of the parse's zero token before it: a literal here
            return int(buf[pos]), 1, pos + 1
        run = int(np.searchsorted(self.run_start, pos, side="right")) - 1
        end = int(self.run_end[run])  # pos is inside this zero run, off the parse's parity
        if end >= n:
            return 0, 0, n  # the run (and the data) ends without a count
        if (end - pos) % 2 == 1:  # the last zero token here takes the byte after the run as its count
            return 0, int(buf[end]), end + 1
        return int(buf[end]), 1, end + 1  # the byte after the run is a literal here

    def rows(
        self, starts: np.ndarray[Any, np.dtype[np.int64]], row_bytes: int
    ) -> tuple[np.ndarray[Any, np.dtype[np.uint8]], np.ndarray[Any, np.dtype[np.int64]]]:
        """One decoded ``row_bytes`` row from each start (positions in ``buf``): uint8 [R, row_bytes],
        and how many bytes each row lacks because the data ends first (0: complete)."""
        count = len(starts)
        prefix_value = np.zeros(count, dtype=np.uint8)
        prefix_count = np.zeros(count, dtype=np.int64)
        rejoin = starts.copy()
        token = np.searchsorted(self.starts, starts)
        off_parse = np.flatnonzero(self.starts[np.minimum(token, len(self.starts) - 1)] != starts)
        for r in off_parse:  # never in a real map: VVIS rows start where the previous one ends
            prefix_value[r], prefix_count[r], rejoin[r] = self._entry(int(starts[r]))
        main = self._decoded_at(rejoin)  # decoded offset where each row continues after its prefix
        needed = np.maximum(row_bytes - prefix_count, 0)
        lacking = np.maximum(main + needed - self.total, 0)
        out = np.zeros((count, row_bytes), dtype=np.uint8)
        if lacking.any():
            return out, lacking
        columns = np.arange(row_bytes, dtype=np.int64)
        step = max(1, _CHUNK // row_bytes)
        for lo in range(0, count, step):
            hi = min(count, lo + step)
            # Column j is the prefix for j < prefix_count (a longer prefix is cut off at the row's
            # end, as the engine clamps an overrun), else decoded byte main + j - prefix_count.
            pos = main[lo:hi, None] + columns[None, :] - prefix_count[lo:hi, None]
            in_prefix = pos < main[lo:hi, None]
            token = np.searchsorted(self.ends, np.where(in_prefix, 0, pos), side="right")
            literal = self.values[np.minimum(token, len(self.values) - 1)]
            out[lo:hi] = np.where(in_prefix, prefix_value[lo:hi, None], literal)
        return out, lacking
