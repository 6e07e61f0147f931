"""Flatten a map's static props into the format-1.2 prop arrays and the manifest's ``staticProps``
and ``lightingOrigins`` (the prose spec in :mod:`leafcube.sidecar`, "Static props").

The lighting origin of each prop, in the engine's order (``source-static-props.md``):

0. flag 0x2 (STATIC_PROP_USE_LIGHTING_ORIGIN): the stored ``lightingOrigin`` (garbage otherwise,
   never read then);
1. the MDL's ``illumposition`` through the prop's transform, ``AngleMatrix(pitch, yaw, roll)``
   (:func:`angle_matrix`) times ``scale * illumposition`` plus the origin;
2. otherwise :data:`FALLBACK_RULE`.

Everything here is a pure function of the BSP bytes and the game folder's files: the same input
gives the same arrays and manifest, byte for byte (the MDLs are read in dictionary order, once
each). A model that is missing or refused is a warning naming it and the props that use it, never
an error: the map still builds.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from typing import Final

import numpy as np

from leafcube.bsp.entities import parse_entities
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.mapflags import MapFlags, read_map_flags
from leafcube.bsp.pakfile import Pakfile, open_pakfile, pakfile_where
from leafcube.bsp.staticprops import StaticProps, read_static_props
from leafcube.bsp.structs import (
    LUMP_ENTITIES,
    STATIC_PROP_USE_LIGHTING_ORIGIN,
)
from leafcube.errors import BspFormatError
from leafcube.model.baked import collect_baked
from leafcube.model.files import ModelFiles
from leafcube.model.mdl import MdlHeader, parse_mdl_header
from leafcube.reference.lookup import PreparedArrays, find_leaves
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.manifest import (
    LIGHTING_ORIGIN_SOURCES,
    BakedInfo,
    BakedRefusal,
    EntityLightingOrigin,
    ModelFile,
    StaticPropsInfo,
)

# propInfo[:, 3], by position in the manifest's names (declared there once)
ORIGIN_STORED: Final = LIGHTING_ORIGIN_SOURCES.index("stored")
ORIGIN_ILLUMPOSITION: Final = LIGHTING_ORIGIN_SOURCES.index("illumposition")
ORIGIN_FALLBACK: Final = LIGHTING_ORIGIN_SOURCES.index("fallback")
FLOAT32_MAX: Final = float(np.finfo(np.float32).max)
# The fallback's height above the prop's origin along the prop's own up axis (Source units): see
# FALLBACK_RULE and the README's "Static props" for how it was chosen and what it costs.
FALLBACK_HEIGHT: Final = 16.0
# The fallback's candidate points, tried in this order (ordered by their measured distance to the engine's
# point, README "Static props"); the first whose leaf is not solid is the prop's lighting origin.
FALLBACK_CANDIDATES: Final = ("raised", "origin", "lowered", "leaf walk")
# The leaf walk's samples: k / FALLBACK_WALK_STEPS of the way from the raised point to a leaf's box centre.
FALLBACK_WALK_STEPS: Final = 64
# The leaf walk looks at the first FALLBACK_WALK_LEAVES entries of a prop's leaf list (the shared maps' longest
# has 10) and walks WALK_CHUNK props at a time, so a lying lump cannot make it allocate much.
FALLBACK_WALK_LEAVES: Final = 64
WALK_CHUNK: Final = 4096
FALLBACK_RULE: Final = (
    "A prop without flag 0x2 whose MDL is absent, refused or has an attachment-relative illumposition is lit "
    "at the centre of its MDL's hull box (hull_min..hull_max) through its transform when that header was "
    "read, else at the first of these points not in a solid leaf: its origin raised "
    f"{FALLBACK_HEIGHT:g} units along its own up axis (AngleMatrix(pitch, yaw, roll) x (0, 0, "
    f"{FALLBACK_HEIGHT:g}) x scale + origin); its bare origin; its origin lowered {FALLBACK_HEIGHT:g} units "
    f"along that axis; the first of the points k/{FALLBACK_WALK_STEPS} (k = 1..{FALLBACK_WALK_STEPS}) of the way "
    "from the raised point to the box centre of the non-solid leaf among the first "
    f"{FALLBACK_WALK_LEAVES} of its sprp leaf list whose box is nearest the raised "
    "point (ties: the lower leaf index). When every one is in a solid leaf (or the tree was not read), the "
    "raised point."
)
MAX_LISTED: Final = 5  # props named in one warning


def angle_matrix(angles: np.ndarray) -> np.ndarray:
    """float64 [R, 3, 3]: Source's ``AngleMatrix`` (mathlib) of each row of ``angles`` (pitch, yaw,
    roll in degrees). Its columns are the prop's forward, left and up axes in world space, so a
    model-space point ``p`` is at ``M @ p + origin``."""
    a = np.radians(np.asarray(angles, dtype=np.float64).reshape(-1, 3))
    sp, sy, sr = np.sin(a[:, 0]), np.sin(a[:, 1]), np.sin(a[:, 2])
    cp, cy, cr = np.cos(a[:, 0]), np.cos(a[:, 1]), np.cos(a[:, 2])
    m = np.empty((len(a), 3, 3), dtype=np.float64)
    m[:, 0, 0] = cp * cy
    m[:, 1, 0] = cp * sy
    m[:, 2, 0] = -sp
    m[:, 0, 1] = sp * sr * cy - cr * sy
    m[:, 1, 1] = sp * sr * sy + cr * cy
    m[:, 2, 1] = sr * cp
    m[:, 0, 2] = sp * cr * cy + sr * sy
    m[:, 1, 2] = sp * cr * sy - sr * cy
    m[:, 2, 2] = cr * cp
    return m


def transform_points(angles: np.ndarray, origins: np.ndarray, points: np.ndarray) -> np.ndarray:
    """float64 [R, 3]: each model-space ``points`` row through its prop's AngleMatrix, plus its origin,
    summed in mathlib's VectorTransform order: ``p.x * M[i][0] + p.y * M[i][1] + p.z * M[i][2] + o[i]``."""
    m = angle_matrix(angles)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    out: np.ndarray = p[:, 0:1] * m[:, :, 0] + p[:, 1:2] * m[:, :, 1] + p[:, 2:3] * m[:, :, 2] + o
    return out


class SolidTree:
    """Which points are in a solid leaf of the world, by the sidecar's own lookup
    (:func:`leafcube.reference.lookup.find_leaves`) over the arrays the build flattened from the World:
    the fallback's only use of the map's geometry, so a point gets the leaf a client's lookup gives it.

    Prepared on first use: most maps have no prop that needs it, and a build makes one for every map."""

    def __init__(self, arrays: SidecarArrays) -> None:
        self._source = arrays

    @classmethod
    def of(cls, arrays: SidecarArrays) -> SolidTree:
        """The tree of a sidecar's arrays (:func:`leafcube.sidecar.flatten.flatten` of the World)."""
        return cls(arrays)

    @cached_property
    def arrays(self) -> PreparedArrays:
        """The world's sidecar arrays (tree, leafContents, leafBounds), prepared once."""
        return PreparedArrays.from_arrays(self._source)

    @cached_property
    def _bounds(self) -> np.ndarray:
        return self._source.leafBounds.astype(np.float64)

    @property
    def leaf_mins(self) -> np.ndarray:
        """float64 [L, 3]."""
        return self._bounds[:, :3]

    @property
    def leaf_maxs(self) -> np.ndarray:
        """float64 [L, 3]."""
        return self._bounds[:, 3:]

    @property
    def solid(self) -> np.ndarray:
        """bool [L]: each leaf's ``contents & CONTENTS_SOLID``."""
        return self.arrays.solid

    def in_solid(self, points: np.ndarray) -> np.ndarray:
        """bool [N]: whether each point (float64 [N, 3]) is in a solid leaf; a NaN or infinite point counts
        as solid (it is no candidate)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        with np.errstate(invalid="ignore", over="ignore"):
            out: np.ndarray = self.solid[find_leaves(self.arrays, p)]
        out[~np.isfinite(p).all(axis=1)] = True
        return out


def _as_stored(points: np.ndarray) -> np.ndarray:
    """The float64 value of each point as the sidecar stores it (float32): its leaf is the client's."""
    with np.errstate(over="ignore", invalid="ignore"):
        out: np.ndarray = points.astype(np.float32).astype(np.float64)
    return out


def _leaf_walk(
    tree: SolidTree, start: np.ndarray, first: np.ndarray, count: np.ndarray, leaves: np.ndarray
) -> np.ndarray:
    """float64 [K, 3]: for each start point (its prop's leaf list ``leaves[first:first + count]``), the
    first point k / FALLBACK_WALK_STEPS (k = 1..) of the way to the box centre of the list's non-solid
    leaf whose box is nearest ``start`` (ties: the lower leaf index) that is not in a solid leaf; NaN where
    none is (no such leaf, or every sample is solid)."""
    out = np.full((len(start), 3), np.nan)
    k = len(start)
    lengths = np.clip(count, 0, None)
    row = np.repeat(np.arange(k), lengths)
    if row.size == 0:
        return out
    offset = np.arange(row.size) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    leaf = leaves[first[row] + offset].astype(np.int64)
    keep = (leaf < len(tree.solid)) & ~tree.solid[np.minimum(leaf, len(tree.solid) - 1)]
    row, leaf = row[keep], leaf[keep]
    if row.size == 0:
        return out
    mins, maxs = tree.leaf_mins[leaf], tree.leaf_maxs[leaf]
    gap = np.linalg.norm(np.clip(start[row], mins, maxs) - start[row], axis=1)
    order = np.lexsort((leaf, gap, row))  # per row: nearest box first, then the lower leaf index
    row, leaf = row[order], leaf[order]
    head = np.flatnonzero(np.r_[True, row[1:] != row[:-1]])
    rows, target = row[head], (tree.leaf_mins[leaf[head]] + tree.leaf_maxs[leaf[head]]) / 2
    t = np.arange(1, FALLBACK_WALK_STEPS + 1, dtype=np.float64) / FALLBACK_WALK_STEPS
    a = start[rows]
    samples = _as_stored(a[:, None, :] + t[None, :, None] * (target - a)[:, None, :])
    clear = ~tree.in_solid(samples.reshape(-1, 3)).reshape(len(rows), FALLBACK_WALK_STEPS)
    found = clear.any(axis=1)
    pick = np.argmax(clear, axis=1)
    out[rows[found]] = samples[found, pick[found]]
    return out


def fallback_points(
    angles: np.ndarray,
    origins: np.ndarray,
    scale: np.ndarray,
    tree: SolidTree | None,
    first_leaf: np.ndarray,
    leaf_count: np.ndarray,
    leaves: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(float64 [R, 3] points, int8 [R] candidate) of the fallback without a hull box (FALLBACK_RULE):
    the first of :data:`FALLBACK_CANDIDATES` whose point (as float32) is not in a solid leaf of ``tree``.
    ``candidate`` indexes FALLBACK_CANDIDATES, -1 where every one is solid (the raised point is kept);
    without a tree every prop gets the raised point (candidate 0). ``scale`` is float64 [R, 3]; the leaf
    list is the sprp's (``leaves[first_leaf[i]:first_leaf[i] + leaf_count[i]]``, a range past its end
    clipped to it)."""
    count = len(origins)
    up = np.tile([0.0, 0.0, FALLBACK_HEIGHT], (count, 1)) * scale
    raised = transform_points(angles, origins, up)
    chosen = np.zeros(count, dtype=np.int8)
    if tree is None or count == 0:
        return raised, chosen
    out = raised.copy()
    pending = tree.in_solid(_as_stored(raised))
    chosen[pending] = -1
    first = np.clip(first_leaf.astype(np.int64), 0, len(leaves))
    count_in = np.clip(np.minimum(leaf_count.astype(np.int64), len(leaves) - first), 0, FALLBACK_WALK_LEAVES)
    for index in range(1, len(FALLBACK_CANDIDATES)):
        rows = np.flatnonzero(pending)
        if rows.size == 0:
            break
        if index == 1:  # the bare origin
            points = origins[rows]
        elif index == 2:  # the origin lowered along the up axis
            points = transform_points(angles[rows], origins[rows], -up[rows])
        else:  # the leaf walk, WALK_CHUNK props at a time
            points = np.concatenate(
                [
                    _leaf_walk(tree, raised[part], first[part], count_in[part], leaves)
                    for part in np.array_split(rows, -(-rows.size // WALK_CHUNK))
                ]
            )
        clear = ~tree.in_solid(_as_stored(points))
        out[rows[clear]] = points[clear]
        chosen[rows[clear]] = index
        pending[rows[clear]] = False
    return out, chosen


@dataclass(frozen=True)
class ModelLookup:
    """One dictionary entry's MDL: the header when read, where it was found, and why not."""

    header: MdlHeader | None
    file: ModelFile


def look_up_models(models: tuple[str, ...], files: ModelFiles) -> tuple[list[ModelLookup], list[str]]:
    """Each model's MDL header (dictionary order) and a warning for every one missing or refused."""
    out: list[ModelLookup] = []
    warnings: list[str] = []
    for path in models:
        found = files.find(path)
        if found is None:
            searched = " and ".join(
                name
                for name, present in (("the pakfile", files.pakfile is not None), ("--game-dir", files.game_dir))
                if present
            )
            missing = f"not found in {searched or 'nothing (no pakfile, no --game-dir)'}"
            out.append(ModelLookup(None, ModelFile(None, None, missing)))
            continue
        try:
            data = files.read_found(found)
            header = parse_mdl_header(data, where=found.where)
        except BspFormatError as exc:  # the props that use it say so (lighting_origins)
            out.append(ModelLookup(None, ModelFile(None, None, f"refused: {exc}")))
            continue
        illum = tuple(float(v) for v in header.illum_position)
        problem = None
        if header.illum_attachment > 0:
            problem = (
                f"illumposition is relative to attachment {header.illum_attachment - 1} "
                "(studiohdr2_t.illumpositionattachmentindex), which is not resolved: the fallback is used"
            )
        out.append(ModelLookup(header, ModelFile(found.found_in, (illum[0], illum[1], illum[2]), problem)))
    return out, warnings


@dataclass(frozen=True)
class PropsFlattened:
    """The prop arrays (propOrigins ... propBaked; the baked rows come from :mod:`leafcube.model.baked`),
    the manifest's description and the warnings."""

    arrays: dict[str, np.ndarray]
    info: StaticPropsInfo
    lighting_origins: tuple[EntityLightingOrigin, ...]
    warnings: tuple[str, ...]
    props: StaticProps | None
    models: tuple[ModelLookup, ...]


def prop_arrays(sp: StaticProps) -> dict[str, np.ndarray]:
    """propOrigins, propAngles, propScales, propFades and propInfo (its source column 0) of the records."""
    p = sp.props
    count = len(p) if sp.decoded else 0
    names = p.dtype.names or ()
    if "uniformScale" in names:
        scales = p["uniformScale"].astype(np.float32)
    elif "scale" in names:
        scales = p["scale"][:, 0].astype(np.float32)
    else:
        scales = np.ones(count, dtype=np.float32)
    info = np.zeros((count, 4), dtype=np.int32)
    info[:, 0] = p["propType"]
    info[:, 1] = p["skin"]
    info[:, 2] = sp.flags.astype(np.uint32).view(np.int32)  # the uint32 bits as stored
    return {
        "propOrigins": np.ascontiguousarray(p["origin"], dtype=np.float32).reshape(count, 3),
        "propAngles": np.ascontiguousarray(p["angles"], dtype=np.float32).reshape(count, 3),
        "propScales": np.ascontiguousarray(scales.reshape(count)),
        "propFades": np.column_stack([p["fadeMinDist"], p["fadeMaxDist"]]).astype(np.float32).reshape(count, 2),
        "propInfo": info,
    }


def _props(indices: np.ndarray) -> str:
    """``prop 3 is`` / ``props 3, 4 are`` / ``120 props (0, 1, ... and 115 more) are``."""
    if len(indices) == 1:
        return f"prop {int(indices[0])} is"
    if len(indices) <= MAX_LISTED:
        return f"props {_listed(indices)} are"
    return f"{len(indices)} props ({_listed(indices)}) are"


def _listed(indices: np.ndarray) -> str:
    shown = ", ".join(str(int(i)) for i in indices[:MAX_LISTED])
    return shown + (f" and {len(indices) - MAX_LISTED} more" if len(indices) > MAX_LISTED else "")


def lighting_origins(
    sp: StaticProps, models: list[ModelLookup], where: str, tree: SolidTree | None = None
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(float32 [R, 3] lighting origins, int32 [R] sources, warnings) in the engine's order (module docstring).
    ``tree`` is the map's (:meth:`SolidTree.of`): the fallback's raised point moves out of a solid leaf
    (:func:`fallback_points`); without it the raised point is used as it is."""
    p = sp.props
    count = len(p) if sp.decoded else 0
    origins = p["origin"].astype(np.float64).reshape(count, 3)
    angles = p["angles"].astype(np.float64).reshape(count, 3)
    names = p.dtype.names or ()
    if "uniformScale" in names:
        scale = np.repeat(p["uniformScale"].astype(np.float64)[:, None], 3, axis=1)
    elif "scale" in names:
        scale = p["scale"].astype(np.float64)
    else:
        scale = np.ones((count, 3), dtype=np.float64)
    warnings: list[str] = []
    # A NaN or infinite origin, angle or scale places the prop nowhere: its lighting origin is NaN (not a
    # point; the lookup spec gives it no cube and no lights), and the transform runs on zeros in its stead
    # so that no sin(inf) or inf - inf is evaluated.
    placed = np.asarray(np.isfinite(np.concatenate([origins, angles, scale], axis=1)).all(axis=1))
    origins = np.where(placed[:, None], origins, 0.0)
    angles = np.where(placed[:, None], angles, 0.0)
    scale = np.where(placed[:, None], scale, 1.0)
    uneven = np.flatnonzero((scale != scale[:, :1]).any(axis=1))
    if uneven.size:
        warnings.append(
            f"{where}: {_props(uneven)} scaled unevenly (sprp v{sp.version}'s three scale floats): propScales "
            "holds the x scale; the lighting origin uses all three"
        )
    model_index = p["propType"].astype(np.int64)
    known = model_index < len(models)
    illum = np.zeros((count, 3), dtype=np.float64)
    hull_centre = np.zeros((count, 3), dtype=np.float64)
    has_illum = np.zeros(count, dtype=bool)
    has_hull = np.zeros(count, dtype=bool)
    for m, entry in enumerate(models):
        if entry.header is None:  # before the row mask: most maps' models are not found
            continue
        rows = known & (model_index == m)
        if not rows.any():
            continue
        hull_centre[rows] = (entry.header.hull_min + entry.header.hull_max) / 2
        has_hull[rows] = True
        if entry.header.illum_attachment == 0:
            illum[rows] = entry.header.illum_position
            has_illum[rows] = True
    from_mdl = transform_points(angles, origins, illum * scale)
    from_hull = transform_points(angles, origins, hull_centre * scale)
    raised = transform_points(angles, origins, np.tile([0.0, 0.0, FALLBACK_HEIGHT], (count, 1)) * scale)
    out = np.where(has_illum[:, None], from_mdl, np.where(has_hull[:, None], from_hull, raised))
    out[~placed] = np.nan
    # A finite record can still land outside float32 (a scale of 1e38 times an illumposition of 30): no
    # float32 point holds it, so it is not a point either.
    beyond = placed & (np.abs(out) > FLOAT32_MAX).any(axis=1)
    out[beyond] = np.nan
    source = np.where(has_illum, ORIGIN_ILLUMPOSITION, ORIGIN_FALLBACK).astype(np.int32)

    stored_flag = (sp.flags & STATIC_PROP_USE_LIGHTING_ORIGIN) != 0
    flagged = np.flatnonzero(stored_flag)
    stored = p["lightingOrigin"][flagged].reshape(-1, 3)  # only these rows: the others hold garbage
    good = np.isfinite(stored).all(axis=1)
    bad_stored = np.zeros(count, dtype=bool)
    bad_stored[flagged[~good]] = True
    out[flagged[good]] = stored[good].astype(np.float64)
    source[flagged[good]] = ORIGIN_STORED
    if bad_stored.any():
        warnings.append(
            f"{where}: {_props(np.flatnonzero(bad_stored))} flagged 0x2 (use lighting origin) with a NaN or "
            "infinite lightingOrigin, which is not used: the MDL's illumposition or the fallback is"
        )
    fallback = source == ORIGIN_FALLBACK
    # Only the raised-point fallback moves; the other rows keep their point bit for bit.
    movable = np.flatnonzero(fallback & placed & ~beyond & ~has_hull)
    if tree is not None and movable.size:
        leaf_range = (p["firstLeaf"][movable], p["leafCount"][movable])
        points, chosen = fallback_points(
            angles[movable], origins[movable], scale[movable], tree, *leaf_range, sp.leaves
        )
        out[movable] = points
        if (chosen < 0).any():
            warnings.append(
                f"{where}: {_props(movable[chosen < 0])} lit at the raised fallback point in a solid leaf: "
                "the bare origin, the lowered point and the leaf walk are in solid leaves too"
            )
    missing: list[int] = []
    for m in sorted(set(model_index[fallback].tolist())):
        if (
            m < len(models)
            and models[m].file.found_in is None
            and models[m].header is None
            and not str(models[m].file.problem).startswith("refused")
        ):
            missing.append(m)  # not found: one warning for all of them, below
            continue
        rows = np.flatnonzero(fallback & (model_index == m))
        if m >= len(models):
            why = f"model {m} is outside the {len(models)}-entry dictionary"
        else:
            why = f"{sp.models[m]}: {models[m].file.problem}"
        warnings.append(f"{where}: {_props(rows)} lit at the fallback point ({why})")
    if missing:
        rows = np.flatnonzero(fallback & np.isin(model_index, missing))
        shown = ", ".join(sp.models[m] for m in missing[:MAX_LISTED])
        more = f" and {len(missing) - MAX_LISTED} more" if len(missing) > MAX_LISTED else ""
        warnings.append(
            f"{where}: {len(missing)} of {len(models)} models {models[missing[0]].file.problem} ({shown}{more}): "
            f"{_props(rows)} lit at the fallback point"
        )
    unplaced = ~placed & ~(source == ORIGIN_STORED)
    if unplaced.any():
        warnings.append(
            f"{where}: {_props(np.flatnonzero(unplaced))} stored with a NaN or infinite origin, angle or scale: "
            "lighting origin NaN (not a point: no cube, no lights), the record kept as stored"
        )
    beyond &= source != ORIGIN_STORED
    if beyond.any():
        warnings.append(
            f"{where}: {_props(np.flatnonzero(beyond))} transformed to a lighting origin outside the float32 range "
            "(origin, scale and illumposition as stored): lighting origin NaN (not a point: no cube, no lights)"
        )
    return out.astype(np.float32), source, warnings


def entity_lighting_origins(entities: list[dict[str, str]]) -> tuple[EntityLightingOrigin, ...]:
    """Every entity with a ``lightingorigin`` keyvalue, in entity-lump order, resolved to the origin of
    the entity it names (the first in lump order, as the server's FindEntityByName; names compare
    case-insensitively, as entity names do)."""
    by_name: dict[str, list[dict[str, str]]] = {}
    for entity in entities:
        name = _key(entity, "targetname")
        if name:
            by_name.setdefault(name.lower(), []).append(entity)
    out: list[EntityLightingOrigin] = []
    for entity in entities:
        target = _key(entity, "lightingorigin")
        if target is None:
            continue
        named = by_name.get(target.lower(), []) if target else []
        origin: tuple[float, float, float] | None = None
        problem = None
        if not target:
            problem = "the lightingorigin keyvalue is empty"
        elif not named:
            problem = f"no entity is named {target!r}"
        else:
            first = named[0]
            origin = _origin(first)
            kind = _key(first, "classname")
            if origin is None:
                problem = f"{target!r} ({kind}) has no well-formed origin"
            elif len(named) > 1:
                problem = f"{len(named)} entities are named {target!r}; the first in the entity lump is used"
            elif kind != "info_lighting":
                problem = f"{target!r} is a {kind}, not an info_lighting; its origin is used"
        out.append(EntityLightingOrigin(_key(entity, "targetname"), _key(entity, "classname"), target, origin, problem))
    return tuple(out)


def _key(entity: dict[str, str], key: str) -> str | None:
    """A keyvalue by case-insensitive key (entity keys are case-insensitive), None when absent."""
    if key in entity:
        return entity[key]
    for k, v in entity.items():
        if k.lower() == key:
            return v
    return None


def _origin(entity: dict[str, str]) -> tuple[float, float, float] | None:
    parts = (_key(entity, "origin") or "").split()
    if len(parts) != 3:
        return None
    try:
        x, y, z = (float(v) for v in parts)
    except ValueError:
        return None
    if not all(np.isfinite((x, y, z))):
        return None
    return (x, y, z)


def flatten_props(
    bsp: BspFile,
    *,
    game_dir: str | os.PathLike[str] | None = None,
    files: ModelFiles | None = None,
    flavour: str | None = None,
    tree: SolidTree,
) -> PropsFlattened:
    """The static props of the open map ``bsp``: records, lighting origins, entity lighting origins.

    MDLs are looked up in ``files`` (default: the map's pakfile, then ``game_dir``). ``flavour`` is the
    sidecar's lighting flavour ("hdr", "ldr", None: unlit), which picks the baked files. ``tree`` is the
    world's (:meth:`SolidTree.of` the arrays :func:`~leafcube.sidecar.flatten.flatten` made of the same
    map's World): the fallback lighting origins are moved out of its solid leafs. A static-prop
    lump that is not decoded (unknown or ambiguous layout, a lying directory or count) gives no
    props, ``staticProps.reason`` and a warning; the rest of the map is unaffected.
    """
    warnings: list[str] = []
    where = f"{bsp.name}: static props"
    sp: StaticProps | None
    try:
        sp = read_static_props(bsp)
        reason = sp.reason
        if sp.reason is not None and sp.version is not None:
            warnings.append(f"{where}: built without props: {sp.reason}")
    except BspFormatError as exc:
        sp = None
        reason = f"the sprp game lump was refused: {exc}"
        warnings.append(f"{where}: built without props: {reason}")
    try:
        text = bsp.lump_bytes(LUMP_ENTITIES)
        # Only an entity with a lightingorigin key (any case) is listed: a lump without that word has none and
        # is not parsed. Exact: bytes.lower() lowers what str.lower() lowers to ASCII in a latin-1 key.
        entity_origins = entity_lighting_origins(parse_entities(text)) if b"lightingorigin" in text.lower() else ()
    except BspFormatError as exc:  # only the lightingorigin list needs it here: the map still builds
        warnings.append(f"{exc}; no entity lighting origins listed")
        entity_origins = ()
    lying = _lying_model(sp)
    if lying is not None:
        reason = lying
        warnings.append(f"{where}: built without props: {reason}")
    if sp is None or not sp.decoded or len(sp.props) == 0 or lying is not None:
        if sp is not None:
            warnings.extend(sp.warnings)
        arrays = _no_prop_arrays()
        unused = "not looked up: no prop record was decoded" if reason else "not looked up: no prop uses it"
        models_stored = () if sp is None else sp.models
        info = StaticPropsInfo(
            lump_version=None if sp is None else sp.version,
            record_size=None if sp is None else sp.record_size,
            compressed=False if sp is None else sp.compressed,
            reason=reason,
            models=models_stored,
            model_files=tuple(ModelFile(None, None, unused) for _ in models_stored),
            fallback=FALLBACK_RULE,
            baked=BakedInfo(reason="the map has no static props" if reason is None else "no prop record was decoded"),
        )
        return PropsFlattened(arrays, info, entity_origins, tuple(warnings), sp, ())
    warnings.extend(sp.warnings)
    pak = _pakfile(bsp, warnings)
    if files is None:
        files = ModelFiles(pak if len(pak) else None, game_dir)
    models, model_warnings = look_up_models(sp.models, files)
    warnings.extend(f"{where}: {w}" for w in model_warnings)
    arrays = prop_arrays(sp)
    origins, source, origin_warnings = lighting_origins(sp, models, where, tree)
    warnings.extend(origin_warnings)
    warnings.extend(files.warnings)
    arrays["propInfo"][:, 3] = source
    arrays["propLightingOrigins"] = origins
    baked_info = _baked(bsp, sp, pak, files, flavour, arrays, warnings)
    counts = np.bincount(source, minlength=3)
    info = StaticPropsInfo(
        lump_version=sp.version,
        record_size=sp.record_size,
        compressed=sp.compressed,
        reason=None,
        models=sp.models,
        model_files=tuple(m.file for m in models),
        origin_sources=(int(counts[0]), int(counts[1]), int(counts[2])),
        fallback=FALLBACK_RULE,
        baked=baked_info,
    )
    return PropsFlattened(arrays, info, entity_origins, tuple(warnings), sp, tuple(models))


def _baked(
    bsp: BspFile,
    sp: StaticProps,
    pak: Pakfile,
    files: ModelFiles,
    flavour: str | None,
    arrays: dict[str, np.ndarray],
    warnings: list[str],
) -> BakedInfo:
    """Fill propBaked, bakedMeshes and bakedColors from the sidecar flavour's ``.vhv`` files
    (:func:`leafcube.model.baked.collect_baked`); an unlit sidecar looks for none."""
    if flavour not in ("hdr", "ldr"):
        return BakedInfo(reason="the sidecar has no lighting flavour (unlit): no baked files are looked for")
    try:
        map_flags = read_map_flags(bsp)
    except BspFormatError as exc:
        warnings.append(f"{exc}; taken as no flags set (no prop is baked)")
        map_flags = MapFlags(0, False)
    warnings.extend(map_flags.warnings)
    baked = collect_baked(
        flags=sp.flags,
        prop_models=sp.props["propType"],
        models=sp.models,
        pakfile=pak,
        map_flags=map_flags,
        flavour="hdr" if flavour == "hdr" else "ldr",
        read_model_file=files.read,
        where=bsp.name,
    )
    warnings.extend(baked.warnings)
    arrays["propBaked"] = np.ascontiguousarray(baked.prop_baked, dtype=np.int32).reshape(-1, 2)
    arrays["bakedMeshes"] = np.ascontiguousarray(baked.meshes, dtype=np.int32).reshape(-1, 3)
    arrays["bakedColors"] = np.ascontiguousarray(baked.colors, dtype=np.uint8).reshape(-1, 4)
    return BakedInfo(
        flavour=baked.flavour,
        props=baked.props_baked,
        refused=tuple(BakedRefusal(r.prop, r.file, r.reason) for r in baked.refused),
        missing=tuple(int(i) for i in baked.missing),
        reason=baked.reason,
    )


def _lying_model(sp: StaticProps | None) -> str | None:
    """Why the decoded records cannot be kept when a prop names a model outside the dictionary, else None.

    The engine indexes its model dictionary with propType unchecked (staticpropmgr.cpp), so such a
    record has no meaning to follow; and a row cannot be dropped alone, since the prop index is the
    row (the ``sp_N.vhv`` names): the lump is taken as lying, as a layout that does not decode is.
    """
    if sp is None or not sp.decoded or len(sp.props) == 0:
        return None
    beyond = np.flatnonzero(sp.props["propType"].astype(np.int64) >= len(sp.models))
    if not beyond.size:
        return None
    i = int(beyond[0])
    return (
        f"{len(beyond)} of {len(sp.props)} props name a model outside the {len(sp.models)}-entry dictionary "
        f"(first: prop {i}, propType {int(sp.props['propType'][i])}): the records lie; not guessed"
    )


def _no_prop_arrays() -> dict[str, np.ndarray]:
    return {
        "propOrigins": np.zeros((0, 3), dtype=np.float32),
        "propAngles": np.zeros((0, 3), dtype=np.float32),
        "propScales": np.zeros(0, dtype=np.float32),
        "propFades": np.zeros((0, 2), dtype=np.float32),
        "propInfo": np.zeros((0, 4), dtype=np.int32),
        "propLightingOrigins": np.zeros((0, 3), dtype=np.float32),
    }


def _pakfile(bsp: BspFile, warnings: list[str]) -> Pakfile:
    """The map's pakfile; a damaged one is a warning and taken as empty (models are then looked up in
    --game-dir only, and no prop is baked)."""
    try:
        pak = open_pakfile(bsp)
    except BspFormatError as exc:
        warnings.append(f"{exc}; taken as empty: models are looked up in --game-dir only, no prop is baked")
        return Pakfile(None, 0, pakfile_where(bsp))
    warnings.extend(pak.warnings)
    return pak
