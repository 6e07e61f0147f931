"""The leafcube sidecar: a BSP's tree and leaf ambient cubes as zero-copy typed arrays.

Format version 1.0
==================

A sidecar is a directory holding two files:

``manifest.json``
    UTF-8 JSON, described by ``schemas/manifest.schema.json``. Readers check ``format`` and
    ``formatVersion`` before anything else: a reader of major version M reads any ``M.x``; a
    different major version is refused.
``arrays.bin`` or ``arrays.bin.zst``
    One buffer holding every array back to back. Every number in it is **little-endian** (stated
    once, here and as ``byteOrder`` in the manifest). Each array starts at a multiple of 16 bytes
    from the start of the (uncompressed) buffer, so ``new Float32Array(buffer, byteOffset, count)``
    and ``np.frombuffer`` views need no copy; gaps are zero bytes. With
    ``buffer.compression == "zstd"`` the file is one zstd frame with the content size in its header
    and a content checksum; a browser decodes it in JavaScript (no ``Content-Encoding`` set-up), and
    ``buffer.byteLength`` is the decoded length.

The manifest's ``arrays`` object maps each array name to ``dtype``, ``shape``, ``count`` (number of
elements, the product of the shape), ``byteOffset`` and ``byteLength`` within the uncompressed
buffer, and the ``sha256`` of those bytes. ``buffer.sha256`` hashes the whole uncompressed buffer,
``buffer.storedSha256`` the file as stored.

Arrays (P planes, N nodes, L leafs, S samples)
----------------------------------------------
``planes``          float32 [P, 4]  normal x, y, z and dist of each plane a node uses (renumbered).
``nodes``           int32   [N, 3]  plane index, children[0] (front), children[1] (back). A child
                                    ``c >= 0`` is a node index into this array; ``c < 0`` is the
                                    leaf ``-1 - c`` (BSP leaf numbering, unchanged). Node 0 is the
                                    root (the world model's head node); the nodes are those reached
                                    from it, in depth-first pre-order, front child first.
``leafBounds``      int16   [L, 6]  mins x, y, z, maxs x, y, z of every leaf, in Source units.
``leafAmbient``     int32   [L, 3]  source leaf, first sample, sample count. Borrowing is resolved:
                                    a leaf without samples of its own names the leaf it borrows from
                                    and that leaf's sample range. Source leaf -1 (and count 0) means
                                    no ambient light ("unlit").
``samplePositions`` uint8   [S, 3]  sample position quantised in the source leaf's bounds.
``sampleColors``    uint8   [S, 6, 3]  r, g, b of each cube face, faces +X, -X, +Y, -Y, +Z, -Z.
``sampleExponents`` int8    [S, 6]  the signed exponent of each face.

The three BSP ambient layouts (inline version-0 cubes, the old one-cube-per-leaf lumps, the index +
samples lumps) all become this one: the old layouts give one sample per leaf, at quantised position
(0, 0, 0) (with one sample its position does not change the result).

Lookup (the engine's semantics; the reference for every client)
----------------------------------------------------------------
All arithmetic in IEEE float64 from the stored values, in exactly this order, so that every client
gets the same bits:

1. Walk: ``i = 0``; loop: ``(p, c0, c1) = nodes[i]``, ``(nx, ny, nz, dist) = planes[p]``;
   ``d = nx*x + ny*y + nz*z - dist`` (evaluated left to right); next is ``c0`` when ``d >= 0``
   else ``c1``; a negative next ends the walk at leaf ``-1 - next``. At most N steps.
   A NaN position compares false and goes to ``c1``: clients report NaN/inf positions unlit.
2. ``(src, first, count) = leafAmbient[leaf]``; ``src < 0`` or ``count == 0``: unlit, cube zeros.
3. ``mins = leafBounds[src][0:3]``, ``maxs = leafBounds[src][3:6]``. For ``k = 0 .. count-1``,
   ``s = first + k``: ``pos_a = mins_a + (q_a / 255) * (maxs_a - mins_a)`` for a in x, y, z with
   ``q = samplePositions[s]``; ``dx = x - pos_x`` (and y, z); ``d2 = dx*dx + dy*dy + dz*dz``;
   ``w = 1 / (d2 + 1)``; ``sumW += w``; for each face f and channel ch:
   ``acc[f][ch] += w * (sampleColors[s][f][ch] * 2 ** sampleExponents[s][f])``
   (sums start at 0 and run in k order).
4. ``cube[f][ch] = float32(acc[f][ch] / sumW)``: linear RGB, 1.0 about full brightness.

Coordinates: Source units (16 per foot), right-handed, Z up. Cube faces +X, -X, +Y, -Y, +Z, -Z.
"""

FORMAT_NAME = "leafcube.sidecar"
FORMAT_VERSION = "1.0"
ALIGNMENT = 16
MANIFEST_NAME = "manifest.json"
BUFFER_NAME = "arrays.bin"
BUFFER_NAME_ZSTD = "arrays.bin.zst"
