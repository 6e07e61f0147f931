"""The leafcube sidecar: a BSP's tree and leaf ambient cubes as zero-copy typed arrays.

Format version 1.3
==================

1.3 keeps only the ambient samples a lookup can reach: a leaf that no node of the tree points to
(the leafs of brush models such as doors and triggers, which have trees of their own that no lookup
walks, and leaf 0) is stored unlit, ``leafAmbient`` (-1, 0, 0), and the samples that no reached
leaf uses, its own or borrowed, are left out (see "Reachable samples"). Every lookup gives the same
bits as in 1.2, and leaf numbers, ``leafBounds`` and every other per-leaf row are unchanged; the
sidecar is smaller (pcollab_26_iambread_test keeps 2,894 of its 6,392 samples). A 1.2 reader reads a
1.3 sidecar unchanged.

1.2 adds every leaf's contents, so that a lookup can say when a point is in solid (outside the map
or inside a wall; see "Leaf contents"), and the map's static props with the point each is lit at and
their baked per-vertex lighting (see "Static props"); 1.1 added world lights (the direct light the engine adds on
top of the cube). Everything of 1.0 and 1.1 is unchanged: a reader of an older minor reads a newer
sidecar as the older sidecar it contains, and a newer reader gives an older sidecar's missing
arrays as zeros, which mean what the older sidecar means (no world lights, no leaf in solid).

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

The arrays, counts and manifest keys are declared once in :mod:`leafcube.sidecar.format`, which
the writer, the reader, the JS client (``client/src/format.js``), the schema and the README table
follow; the tables below are the prose of the same declaration (a test checks they agree).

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

Reachable samples (format 1.3)
------------------------------
A leaf is reached when some node's child is ``-1 - leaf``. Every other leaf is stored as
``(-1, 0, 0)``, as is every reached leaf that is unlit. The samples kept are those inside the range
``[first, first + count)`` of some reached, lit leaf, in their BSP order; each kept range is
renumbered to the same run of samples in the shorter arrays. A 1.2 sidecar holds every sample and the
BSP's ranges of every leaf; both give the same answer at every point.

The three BSP ambient layouts (inline version-0 cubes, the old one-cube-per-leaf lumps, the index +
samples lumps) all become this one: the old layouts give one sample per leaf, at quantised position
(0, 0, 0) (with one sample its position does not change the result).

Leaf contents (format 1.2)
--------------------------
``leafContents``    int32   [L]     dleaf_t's ``contents`` of every leaf, the CONTENTS_* bits of
                                    ``bspflags.h`` exactly as the BSP stores them (both leaf lump
                                    versions, the v19 inline-cube layout included).

A lookup's ``solid`` is ``(leafContents[leaf] & 0x1) != 0`` (CONTENTS_SOLID) for the leaf the walk
ends in: the point is outside the map or inside a world brush. It is the leaf's alone (a NaN or
infinite position is solid when the leaf its walk reaches is) and changes nothing else: the cube,
``lit`` and the lights are computed as before. A solid leaf is usually lit: VRAD places no samples in
it and gives it the nearest non-solid leaf's. This is the test Valve's tools apply to leafs (Source
SDK 2013): vbsp makes leaf 0, which no node of a compiled map points to, ``CONTENTS_SOLID`` and skips
``contents & CONTENTS_SOLID`` leafs when it bounds the world (``utils/vbsp/writebsp.cpp``), and VRAD
places no ambient samples in them (``utils/vrad/leaf_ambient_lighting.cpp``). No other bit makes a
point solid: CONTENTS_WINDOW (0x2) and CONTENTS_GRATE (0x8) leafs, water and clip brushes are inside
the map and VRAD samples them (``MASK_SOLID`` and ``MASK_PLAYERSOLID`` are masks for traces against
brushes, which the sidecar does not carry; the engine's own point-contents code is not public).
Clients may apply another mask to the raw value. Sidecars before 1.2 have no ``leafContents``; a
reader gives them zeros (CONTENTS_EMPTY): no leaf is solid, as no 1.1 client reports one.

Static props (format 1.2; R props, Q baked meshes, V baked vertices)
--------------------------------------------------------------------
The ``sprp`` game lump's records (lump 35; ``source-static-props.md``), one row per prop in lump
order (the prop index is the row, as in the ``sp_N.vhv`` file names). R is 0 when the map has no
``sprp`` lump or its layout is not decoded (``staticProps.reason`` says why; the map still builds).
R is 0 too, with a reason, when a record names a model outside the lump's dictionary: the engine
follows that index unchecked and a row cannot be dropped alone, so the records are taken as lying.

``propOrigins``     float32 [R, 3]  origin x, y, z (Source units).
``propAngles``      float32 [R, 3]  pitch, yaw, roll in degrees, as stored.
``propScales``      float32 [R]     uniform scale (v11, v12; v13's x scale, its three floats are
                                    applied to the lighting origin); 1 where the layout has none.
``propFades``       float32 [R, 2]  fadeMinDist, fadeMaxDist as stored.
``propInfo``        int32   [R, 4]  model (index into ``staticProps.models``), skin, flags (the
                                    STATIC_PROP_* bits as stored: the byte at 31 before v10, the
                                    uint32 at 64 from v10), lighting origin source (0 the stored
                                    ``lightingOrigin``, 1 the MDL's ``illumposition``, 2 the fallback).
``propLightingOrigins`` float32 [R, 3]  the point every consumer lights the prop at (Source units).
``propBaked``       int32   [R, 2]  first row in ``bakedMeshes`` and row count (0, 0: not baked).
``bakedMeshes``     int32   [Q, 3]  lod, first row in ``bakedColors``, vertex count: the ``.vhv``
                                    file's mesh headers in file order.
``bakedColors``     uint8   [V, 4]  r, g, b, a as the ``.vhv`` stores them (its BGRA reordered);
                                    a channel's linear value is ``(2 * c / 255) ** 2.2``.

The lighting origin, in the engine's order (Source SDK 2013 ``staticpropmgr.cpp`` /
``vradstaticprops.cpp``), computed in float64 and stored as float32:

0. flag 0x2 (STATIC_PROP_USE_LIGHTING_ORIGIN): the record's ``lightingOrigin`` (vbsp resolved the
   named ``info_lighting``). Without 0x2 that field is garbage and never read.
1. else, when the prop's MDL is found (the map's pakfile first, then ``--game-dir``) and its header
   reads: ``M * illumposition + origin``, ``M`` = Source's ``AngleMatrix(pitch, yaw, roll)`` (columns
   forward, left, up; ``illumposition`` scaled by the uniform scale first where the layout stores
   one). An MDL whose ``illumpositionattachmentindex`` is > 0 (illumposition relative to an
   attachment) is not resolved: the prop gets the fallback and ``modelFiles[m].problem`` says so.
2. else the fallback (``staticProps.fallback`` says it in words): when the MDL's header was read
   (the attachment case), ``M * (scale * (hull_min + hull_max) / 2) + origin``; otherwise
   the first of these points not in a solid leaf (the BSP tree's walk, on the point as stored in
   float32): ``M * (0, 0, 16 * scale) + origin``, the origin raised 16 units along the prop's up
   axis; the bare origin; ``M * (0, 0, -16 * scale) + origin``; the first point k/64 (k = 1..64) of
   the way from the raised point to the box centre of the non-solid leaf of the prop's sprp leaf
   list (its first 64 entries) whose box is nearest the raised point (ties: the lower leaf index);
   else the raised point, with a warning (the order and its measured error are in the README's
   "Static props"). A prop's origin is on the floor and often in its solid leaf; a wall sign's up
   axis can point into its wall.

``M * p + o`` is summed as mathlib's VectorTransform: ``p.x * M[i][0] + p.y * M[i][1] + p.z *
M[i][2] + o[i]`` for row i, with ``M`` from float64 sines and cosines of the angles in radians.

The manifest gains ``staticProps``: ``lumpVersion``, ``recordSize``, ``compressed``, ``reason``,
``models`` (the dictionary, paths as stored), ``modelFiles`` (per model: ``foundIn`` "pakfile" /
"gameDir" / null, ``illumPosition`` in model space or null, ``problem``), ``lightingOriginSources``
(``stored``, ``illumposition``, ``fallback``: how many props got each), ``fallback`` and ``baked``
(``flavour`` "hdr" for ``sp_hdr_N.vhv``, "ldr" for ``sp_N.vhv``, the sidecar's lighting flavour;
``props`` baked; ``refused``: ``prop``, ``file``, ``reason`` for every file not used, e.g. a checksum
that is not the MDL's; ``missing``: props that would be baked but have no file; ``reason`` when none
is baked; which props are baked is :mod:`leafcube.model.baked`'s rule). It also gains ``lightingOrigins``: every
entity with a ``lightingorigin`` keyvalue, in entity-lump order, with its ``targetname`` and
``classname`` (null when absent), ``infoLighting`` (the keyvalue) and that info_lighting's
``origin``, or null and ``problem`` (no such entity, several, or no well-formed origin).

The prop arrays come first in the buffer, before ``leafContents``; an older sidecar's reader gives
them zero rows (no props).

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

World lights (format 1.1; K lights, C clusters, M visible-light entries)
------------------------------------------------------------------------
The engine adds the map's world lights (LUMP_WORLDLIGHTS 15 / LUMP_WORLDLIGHTS_HDR 54, the same
flavour as the cube) at run time: up to four "local" lights shaded per model, every other candidate
folded into the cube. Valve's selection code is not public; what follows is the reading of the
public evidence in ``source-world-lights.md`` (Source SDK 2013, noclip.website), marked
**[inferred]** where it goes beyond the public code, and it is exactly what ``leafcube replay``
recomputes. Arrays (all present, possibly with zero rows, in every 1.1 sidecar):

``leafVis``         int16   [L, 2]  cluster (-1: none) and flags (dleaf_t's 7 flag bits: 0x1 SKY,
                                    0x2 RADIAL, 0x4 SKY2D) of every leaf.
``lightParams``     float32 [K, 16] origin x, y, z; intensity r, g, b (linear, the cube's scale);
                                    normal x, y, z (spot axis, surface normal, or the direction the
                                    sun's light travels); stopdot; stopdot2; exponent (a stored 0 is
                                    written as 1); radius (0: none); constant, linear, quadratic
                                    attenuation.
``lightInfo``       int32   [K, 3]  type (0 surface, 1 point, 2 spot, 3 skylight), style (0..63),
                                    flags (only 0x1 DWL_FLAGS_INAMBIENTCUBE is kept).
``clusterLights``   int32   [C + 1, 2]  first, count into ``visibleLights``. Row 0 is every light
                                    (leafs with cluster -1 or >= C, and maps without vis data,
                                    where C = 0); row ``c + 1`` lists the lights visible from
                                    cluster c. Identical lists share one range.
``visibleLights``   uint16  [M]     light indices, ascending within each list.

Skylights are in every list (the sun is gated by the leaf's sky flags, not by the PVS); other
lights are in the list of cluster c when their stored cluster is in c's PVS (a light with cluster -1
or out of range is in every list). Lump types 4 (quakelight, never written by VRAD) and 5
(skyambient, already in the cube) are dropped; the lights keep their lump order otherwise.

Counts gain ``lights`` (K), ``clusters`` (C) and ``visibleLights`` (M). The manifest gains
``worldLights`` (the flavour and lump version read, whether vis data was present, how many lights
were dropped) and ``lightStyles``: for every non-zero style a light uses, ascending, ``style``, its
default ``pattern`` (a string of 'a'..'z'), ``startsOn`` and the ``targetnames`` of the light
entities with that style. Styles 1..12 are the engine's built-in patterns (``world.cpp``); a style
>= 32 comes from its light entity as the server's ``CLight::Spawn`` does: ``pattern`` if set, else
the ``defaultstyle`` pattern when > 0, else "m"; spawnflag 1 starts it off (it plays "a" until
turned on; ``pattern`` is what it plays when on). Any
other style is "m" [inferred]. A style's value is ``(c - 'a') * 22 / 264`` for the current
character c ('m' = 1.0, 'a' = 0), played at 10 characters a second from time 0 [inferred]; a client
may also set a value directly.

The lighting arrays come first in the buffer, before the seven 1.0 arrays, so that a 1.0 reader
(which checks that the buffer ends right after the arrays it knows) reads a 1.1 sidecar unchanged.

Lighting at a point (the reference for every client; [inferred] where the engine is not public)
------------------------------------------------------------------------------------------------
Input: a point (x, y, z) in Source units and the 64 style values ``sv`` (float64). All arithmetic
in IEEE float64 from the stored values, left to right as written:

1. ``leaf``, ``lit`` and ``cube0`` (float32 [6, 3]) by the 1.0 lookup. A point with a NaN or
   infinite coordinate stops here: no lights, folded cube = ``cube0`` (zeros).
   ``(cluster, flags) = leafVis[leaf]``; the list is
   ``clusterLights[cluster + 1]`` when ``0 <= cluster < C``, else ``clusterLights[0]``.
2. For each light j of the list, in list order: skip it when it is a skylight and
   ``flags & 0x5 == 0``, or when ``lightInfo[j].flags & 1`` and ``lit`` (the cube already holds it).
   Otherwise its style is "touched" (styles != 0, for re-lighting when a style changes) and with
   ``s = sv[style]``, ``(ox, oy, oz)`` the origin, ``(nx, ny, nz)`` the normal:

   - skylight: ``(ux, uy, uz) = (-nx, -ny, -nz)``; ``k = s``.
   - else ``dx = ox - x`` (and y, z); ``d2 = dx*dx + dy*dy + dz*dz``; skip when ``d2 == 0``;
     ``d = sqrt(d2)``; ``ux = dx / d`` (and y, z); skip when ``radius > 0`` and ``d > radius``;
   - point, spot: ``den = constant + linear*d + quadratic*d2``; skip unless ``den > 0``;
     ``att = 1 / den``. surface: ``att = 1 / max(1, d2)``.
   - point: ``k = s * att``. spot: ``dot = -(ux*nx + uy*ny + uz*nz)``; skip when
     ``dot <= stopdot2``; ``cone = 1`` when ``dot >= stopdot``, else with
     ``t = (dot - stopdot2) / (stopdot - stopdot2)``, ``cone = t`` when ``exponent == 1``, else
     ``t ** exponent``; ``k = s * att * cone``. surface: ``e = -(ux*nx + uy*ny + uz*nz)``; skip
     when ``e <= 0.01`` (seen edge-on or from behind); ``k = s * att * e``.
   - ``(cr, cg, cb) = (r*k, g*k, b*k)`` from the intensity; ``score = 0.299*cr + 0.587*cg +
     0.114*cb``; skip unless ``score > 0`` (a style at 0 removes its lights here).
3. The candidates are ranked by score, highest first, ties by lower light index; the first four are
   the local lights, in that order.
4. ``acc = float64(cube0)``; for every other candidate, in list order, for each face f with
   ``t = (ux, -ux, uy, -uy, uz, -uz)[f]``, when ``t > 0``: ``acc[f][ch] += c_ch * t``. The folded
   cube is ``float32(acc)``.

A local light is returned as its type, index, position (the origin), direction (the normal),
colour ``intensity * s`` (float32) and its attenuation and cone parameters, for the shader to apply
per pixel: the same distance and cone terms, times ``max(0, N.L)``. A surface light is returned as a
spot with stopdot 1, stopdot2 0, exponent 1 and attenuation ``1 / max(1, d^2)``, but its per-pixel
emitter term is not that cone: it is ``e = -(D . direction)`` where ``e > 0.01`` and 0 where
``e <= 0.01``, a threshold at step 2's cut, not a ramp from it (the shader branches on the type;
the cone parameters stay 1, 0, 1, so that a shader evaluating every local light as a spot differs
only where ``0 < e <= 0.01``).
``t ** exponent`` is the one operation IEEE 754 does not round exactly: clients may differ there by
an ulp, so ``leafcube replay`` compares the folded cube to float32 precision and accepts two local
lights in swapped order only when their scores agree to 1e-9 (relative).

The surface cut is the engine's: VRAD's copy of its light functions, ``Engine_WorldLightAngle``
(Source SDK 2013, ``src/utils/vrad/leaf_ambient_lighting.cpp``), computes the float
``dot2 = -DotProduct(delta, lnormal)`` (``delta`` the unit vector from the point to the light,
``lnormal`` the light's normal) and returns 0 when ``dot2 <= ON_EPSILON/10``, ``ON_EPSILON`` being
the double ``0.1`` (``src/utils/common/polylib.h``, ``src/common/qlimits.h``): the float is
compared with the double ``0.1 / 10``, which is the float64 ``0.01``
(``FORMAT.constants["surfaceEmitterMin"]``). Here ``e`` is float64, compared with that float64
``0.01``. A shader's float32 ``e`` compared with float32(0.01) makes the engine's float-against-double
decision exactly: float32(0.01) lies just below 0.01 and no float32 lies between them.
"""

from leafcube.sidecar.format import FORMAT

FORMAT_NAME = FORMAT.name
FORMAT_VERSION = FORMAT.version
ALIGNMENT = FORMAT.alignment
MANIFEST_NAME = "manifest.json"
BUFFER_NAME = "arrays.bin"
BUFFER_NAME_ZSTD = "arrays.bin.zst"
