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
- Everything else that is malformed raises :class:`~leafcube.errors.BspFormatError`: a lump over
  ``MAX_MAP_VISIBILITY`` (16 MiB, VVIS's own limit) or shorter than its header, a negative
  ``numclusters``, more than ``MAX_MAP_CLUSTERS`` (65,536) or so many that the decoded [C, C]
  matrix would exceed :func:`~leafcube.bsp.lzma.inflate_limit` of the file (the same allowance an
  LZMA lump gets; 874 clusters, the largest real map here, need 0.8 MB), an offset inside the
  header or past the lump, and a row whose data runs past the end of the lump. PAS offsets are
  range-checked too, though only the PVS is decoded.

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

from leafcube.bsp.lumps import BspFile
from leafcube.bsp.lzma import inflate_limit
from leafcube.bsp.structs import LUMP_VISIBILITY
from leafcube.errors import BspFormatError

__all__ = ["MAX_MAP_CLUSTERS", "MAX_MAP_VISIBILITY", "Visibility", "read_visibility"]

MAX_MAP_CLUSTERS: Final = 65536  # bspfile.h
MAX_MAP_VISIBILITY: Final = 0x1000000  # bspfile.h: the most VVIS writes (16 MiB)
_DVIS_PVS: Final = 0
_DVIS_PAS: Final = 1
_CHUNK: Final = 1 << 20  # decoded bytes gathered at a time (bounds the int64 index arrays)
# A stream is decoded whole when that is at most this much more than the rows it holds (a hostile one can
# decode to 127x its size; it takes the gather, which never decodes more than the rows).
_DECODE_WHOLE_SLACK: Final = 1 << 20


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
    if len(data) > MAX_MAP_VISIBILITY:
        raise BspFormatError(
            f"{where}: expected at most {MAX_MAP_VISIBILITY} bytes (MAX_MAP_VISIBILITY), found {len(data)}"
        )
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

    Kept per position, about 10 bytes each at the peak: ``is_start`` (a token starts here) and
    ``ends`` (uint32: decoded bytes up to and including the token here; at most 255 * n / 2, which
    fits for a lump within MAX_MAP_VISIBILITY).
    """

    def __init__(self, buf: np.ndarray[Any, np.dtype[np.uint8]]) -> None:
        n = len(buf)
        self.buf = buf
        zero = buf == 0
        # Offset parity of each zero byte in its run (from the last non-zero byte before it): the
        # parse starts a zero token at even offsets, and the byte after it is that token's count.
        index = np.arange(n, dtype=np.int32)
        parity = np.where(zero, np.int32(-1), index)
        np.maximum.accumulate(parity, out=parity)
        np.subtract(index, parity, out=parity)
        np.bitwise_and(parity, 1, out=parity)  # 1: even offset in the run (offset = index - last - 1)
        del index
        zero_token = zero & parity.astype(np.bool_)
        del parity
        self.is_start = zero_token | (~zero & ~np.concatenate(([False], zero_token[:-1])))
        del zero
        counts = self.is_start.view(np.uint8).copy()  # a literal yields one byte
        # A zero token's count is the next byte; one that ends the buffer has none and yields nothing.
        counts[zero_token] = np.concatenate((buf[1:], np.zeros(1, np.uint8)))[zero_token]
        del zero_token
        self.ends = np.cumsum(counts, dtype=np.uint32)
        self.counts = counts
        self.total = int(self.ends[-1]) if n else 0
        self._nonzero: np.ndarray[Any, np.dtype[np.int64]] | None = None

    def _decoded_at(self, positions: np.ndarray[Any, np.dtype[np.int64]]) -> np.ndarray[Any, np.dtype[np.int64]]:
        """Decoded offset where the token starting at each position begins (``len(buf)``: the total)."""
        inside = np.minimum(positions, len(self.buf) - 1)
        before = self.ends[inside].astype(np.int64) - self.counts[inside]
        return np.where(positions < len(self.buf), before, self.total)

    def _entry(self, pos: int) -> tuple[int, int, int]:
        """(prefix value, prefix count, position where the parse is rejoined) for a row off the parse."""
        buf, n = self.buf, len(self.buf)
        if buf[pos] != 0:  # the count byte of the parse's zero token before it: a literal here
            return int(buf[pos]), 1, pos + 1
        if self._nonzero is None:
            self._nonzero = np.flatnonzero(buf)
        after = int(np.searchsorted(self._nonzero, pos))
        end = int(self._nonzero[after]) if after < len(self._nonzero) else n  # pos is in the zero run up to here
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
        for r in np.flatnonzero(~self.is_start[starts]):  # never in a real map: rows start where one ends
            prefix_value[r], prefix_count[r], rejoin[r] = self._entry(int(starts[r]))
        main = self._decoded_at(rejoin)  # decoded offset where each row continues after its prefix
        needed = np.maximum(row_bytes - prefix_count, 0)
        lacking = np.maximum(main + needed - self.total, 0)
        out = np.zeros((count, row_bytes), dtype=np.uint8)
        if lacking.any():
            return out, lacking
        if not prefix_count.any() and self.total <= count * row_bytes + _DECODE_WHOLE_SLACK:
            # Every row starts on the parse (always so in a real map) and the stream decodes to about the rows'
            # size: decode it once (each token's value, count times) and copy each row out of it.
            decoded = np.repeat(self.buf, self.counts)
            out[:] = np.lib.stride_tricks.sliding_window_view(decoded, row_bytes)[main]
            return out, lacking
        columns = np.arange(row_bytes, dtype=np.int64)
        step = max(1, _CHUNK // row_bytes)
        for lo in range(0, count, step):
            hi = min(count, lo + step)
            # Column j is the prefix for j < prefix_count (a longer prefix is cut off at the row's
            # end, as the engine clamps an overrun), else decoded byte main + j - prefix_count: the
            # first position whose token ends past it holds it (a literal's value, or 0).
            pos = main[lo:hi, None] + columns[None, :] - prefix_count[lo:hi, None]
            in_prefix = pos < main[lo:hi, None]
            where = np.searchsorted(self.ends, np.where(in_prefix, 0, pos).astype(np.uint32), side="right")
            value = self.buf[np.minimum(where, len(self.buf) - 1)]
            out[lo:hi] = np.where(in_prefix, prefix_value[lo:hi, None], value)
        return out, lacking
