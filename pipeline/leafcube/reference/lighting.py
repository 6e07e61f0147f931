"""World lights at a point: the ambient cube plus up to four local lights, the rest folded in.

This is the Python reference of "Lighting at a point" in :mod:`leafcube.sidecar` (format 1.1),
vectorised over points: float64 throughout, each expression evaluated in the order the spec writes
it, so that it gives the JavaScript client's bits (``t ** exponent`` of a spot light aside, which
libm and V8 may round differently by an ulp). Valve's own selection code is not public: the
selection here is the reading of the public evidence the spec documents, and it is what
``leafcube replay`` checks clients against.

Positions are Source units; colours linear RGB; cube faces +X, -X, +Y, -Y, +Z, -Z.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Final, Protocol

import numpy as np

from leafcube.errors import LeafcubeError
from leafcube.reference.lookup import LookupResult, PreparedArrays, lookup
from leafcube.reference.threads import run_blocks
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.format import (
    BUILTIN_PATTERNS,
    LEAF_FLAGS_SKY,
    LEAF_FLAGS_SKY2D,
    LIGHT_FLAG_IN_AMBIENT_CUBE,
    LIGHT_POINT,
    LIGHT_SKY,
    LIGHT_SPOT,
    LIGHT_STYLE_COUNT,
    LIGHT_STYLE_RATE,
    LIGHT_SURFACE,
    LOCAL_LIGHTS,
    SURFACE_EMITTER_MIN,
    TESTING_STYLE,
)

STYLE_COUNT: Final = LIGHT_STYLE_COUNT
STYLE_FRAMES_PER_SECOND: Final = LIGHT_STYLE_RATE
LEAF_SKY_FLAGS: Final = LEAF_FLAGS_SKY | LEAF_FLAGS_SKY2D
SCORE_RTOL: Final = 1e-9  # scores closer than this may rank either way in another client (pow)


class StyleLike(Protocol):
    @property
    def style(self) -> int: ...
    @property
    def pattern(self) -> str: ...
    @property
    def starts_on(self) -> bool: ...


def pattern_value(character: str) -> float:
    """A style pattern character's value: ``(c - 'a') * 22 / 264`` ('m' = 1.0, 'a' = 0)."""
    return (ord(character) - 97) * 22 / 264


def style_values(styles: Iterable[StyleLike], seconds: float = 0.0) -> np.ndarray:
    """The 64 style values (float64) at ``seconds`` after the start, every light in its start state.

    ``styles`` (the manifest's ``lightStyles``) override the engine's defaults: the built-in patterns
    of styles 1..12, "a" for style 63 and "m" (1.0) for every other style, style 0 among them. A
    style that starts off plays "a"; a pattern plays at 10 characters a second and wraps.
    """
    values = np.ones(STYLE_COUNT, dtype=np.float64)
    frame = int(np.floor(seconds * STYLE_FRAMES_PER_SECOND))
    for style, pattern in enumerate(BUILTIN_PATTERNS):
        values[style] = pattern_value(pattern[frame % len(pattern)])
    values[TESTING_STYLE] = 0.0
    for entry in styles:
        pattern = entry.pattern if entry.starts_on else "a"
        values[entry.style] = pattern_value(pattern[frame % len(pattern)])
    return values


class NamedStyleLike(StyleLike, Protocol):
    @property
    def targetnames(self) -> tuple[str, ...]: ...


# A decimal number as both command lines (leafcube lookup, client/bin/trace.mjs) read one: digits, an
# optional fraction and exponent; no hex, no underscores, no "inf" or "nan", no spaces.
DECIMAL_NUMBER: Final = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"


def parse_decimal(text: str) -> float | None:
    """``text`` as a float when it is a :data:`DECIMAL_NUMBER` (possibly infinite when huge), else None."""
    import re

    return float(text) if re.fullmatch(DECIMAL_NUMBER, text) else None


@dataclass(frozen=True)
class StyleSetting:
    """One light-style setting, as the client's ``LightStyles`` applies it at time 0.

    ``kind``: "pattern" (``setPattern``: ``pattern`` plays from time 0), "value" (``setValue``: ``value``
    held, not animated), "on" (``setOn(true)``: the style's default pattern, from time 0: the manifest's,
    else the built-in one, else "m"; also for a style that starts off) or "off" (``setOn(false)``: "a").
    ``target``: a style number 0..63 (ASCII digits) or a targetname of the manifest's ``lightStyles``
    (every style of those lights)."""

    kind: str
    target: str
    pattern: str = ""
    value: float = 0.0


def parse_style_setting(text: str) -> StyleSetting:
    """``STYLE=PATTERN`` (a..z: plays from time 0) or ``STYLE=VALUE`` (a decimal number >= 0, held;
    1 = 'm'); STYLE a style number or a targetname, checked against a sidecar by :func:`styles_named`."""
    eq = text.find("=")
    if eq <= 0 or eq == len(text) - 1:
        raise LeafcubeError(f"--style {text}: expected STYLE=PATTERN or STYLE=VALUE")
    target, setting = text[:eq], text[eq + 1 :]
    if all("a" <= c <= "z" for c in setting):
        return StyleSetting("pattern", target, pattern=setting)
    value = parse_decimal(setting)
    if value is None or not np.isfinite(value) or value < 0:
        raise LeafcubeError(
            f"--style {text}: expected a pattern of 'a'..'z' or a finite number >= 0 (1 = 'm') after the '='"
        )
    return StyleSetting("value", target, value=value)


def styles_named(styles: Iterable[NamedStyleLike], target: str) -> list[int]:
    """The styles ``target`` names: a style number 0..63 (ASCII digits), or every style of the light
    entities with that targetname, ascending; a LeafcubeError for anything else."""
    import json

    if target.isascii() and target.isdigit():
        if int(target) >= STYLE_COUNT:
            raise LeafcubeError(f"style {target} is not in 0..{STYLE_COUNT - 1}")
        return [int(target)]
    entries = list(styles)
    found = sorted({e.style for e in entries if target in e.targetnames})
    if not found:
        names = sorted({n for e in entries for n in e.targetnames})
        known = ", ".join(json.dumps(n, ensure_ascii=False) for n in names[:10])
        known += f" and {len(names) - 10} more" if len(names) > 10 else ""
        raise LeafcubeError(
            f"no light style has the targetname {json.dumps(target, ensure_ascii=False)} "
            f"(this sidecar's targetnames: {known or 'none'}; or give a style number 0..{STYLE_COUNT - 1})"
        )
    return found


def style_values_after(
    styles: Iterable[NamedStyleLike], settings: Iterable[StyleSetting], seconds: float = 0.0
) -> np.ndarray:
    """The 64 style values (float64) at ``seconds`` (finite) after ``settings`` are applied in order at
    time 0 to the start state of :func:`style_values`: exactly what the client's ``LightStyles`` holds
    after the same ``setPattern``/``setValue``/``setOn`` calls and ``advance(seconds)``. With no
    settings it is :func:`style_values`."""
    entries = list(styles)
    defaults = ["m"] * STYLE_COUNT  # what setOn(style, true) plays
    defaults[: len(BUILTIN_PATTERNS)] = BUILTIN_PATTERNS
    defaults[TESTING_STYLE] = "a"
    for entry in entries:
        defaults[entry.style] = entry.pattern
    state: list[str | float] = list(defaults)  # a pattern playing from time 0, or a held value
    for entry in entries:
        state[entry.style] = entry.pattern if entry.starts_on else "a"
    for setting in settings:
        for style in styles_named(entries, setting.target):
            if setting.kind == "on":
                state[style] = defaults[style]
            elif setting.kind == "off":
                state[style] = "a"
            elif setting.kind == "pattern":
                state[style] = setting.pattern
            elif setting.kind == "value":
                state[style] = setting.value
            else:
                raise ValueError(f"style setting: unknown kind {setting.kind!r}")
    if not np.isfinite(seconds * STYLE_FRAMES_PER_SECOND):
        raise ValueError(f"style time: expected a finite number of seconds, got {seconds}")
    frame = int(np.floor(seconds * STYLE_FRAMES_PER_SECOND))
    values = np.empty(STYLE_COUNT, dtype=np.float64)
    for style, held in enumerate(state):
        values[style] = pattern_value(held[frame % len(held)]) if isinstance(held, str) else held
    return values


@dataclass(frozen=True)
class LightingResult:
    """Per point: ``leaf`` int32 [N], ``lit`` bool [N], ``ambient_cube`` float32 [N, 6, 3] (the 1.0
    cube), ``cube`` float32 [N, 6, 3] (the folded cube), ``lights`` int32 [N, 4] (local-light
    indices by rank, -1 padded), ``scores`` float64 [N, 4] (0 where unused), ``candidates`` int32
    [N] and ``style_mask`` uint64 [N] (bit s: a light of style s != 0 was considered)."""

    leaf: np.ndarray
    lit: np.ndarray
    ambient_cube: np.ndarray
    cube: np.ndarray
    lights: np.ndarray
    scores: np.ndarray
    candidates: np.ndarray
    style_mask: np.ndarray


@dataclass(frozen=True)
class _Lights:
    """The light arrays widened once: float64 parameters, int64 indices."""

    params: np.ndarray  # float64 [K, 16]
    kind: np.ndarray  # int64 [K]
    style: np.ndarray  # int64 [K]
    flags: np.ndarray  # int64 [K]
    leaf_vis: np.ndarray  # int64 [L, 2]
    cluster_lights: np.ndarray  # int64 [C + 1, 2]
    visible: np.ndarray  # int64 [M]
    leaf_bounds: np.ndarray  # float64 [L, 6]

    @classmethod
    def from_arrays(cls, arrays: SidecarArrays) -> _Lights | None:
        if len(arrays.lightParams) == 0:
            return None
        info = arrays.lightInfo.astype(np.int64)
        return cls(
            params=arrays.lightParams.astype(np.float64),
            kind=info[:, 0],
            style=info[:, 1],
            flags=info[:, 2],
            leaf_vis=arrays.leafVis.astype(np.int64),
            cluster_lights=arrays.clusterLights.astype(np.int64),
            visible=arrays.visibleLights.astype(np.int64),
            leaf_bounds=arrays.leafBounds.astype(np.float64),
        )


def _list_rows(lights: _Lights, leaves: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each point's clusterLights row and sky flag (spec step 1)."""
    cluster = lights.leaf_vis[leaves, 0]
    clusters = len(lights.cluster_lights) - 1
    row = np.where((cluster >= 0) & (cluster < clusters), cluster + 1, 0)
    sky = (lights.leaf_vis[leaves, 1] & LEAF_SKY_FLAGS) != 0
    return row, sky


def _gated(lights: _Lights, row: int, sky: bool, lit: bool) -> np.ndarray:
    """The light indices of list ``row`` that pass the sky and in-ambient-cube gates, in list order."""
    first, count = lights.cluster_lights[row]
    listed = lights.visible[first : first + count]
    keep = np.ones(len(listed), dtype=bool)
    if not sky:
        keep &= lights.kind[listed] != LIGHT_SKY
    if lit:
        keep &= (lights.flags[listed] & LIGHT_FLAG_IN_AMBIENT_CUBE) == 0
    return listed[keep]


def _reachable(lights: _Lights, leaf: int, cand: np.ndarray) -> np.ndarray:
    """``cand`` (a gated list) without the lights that are a candidate at no point of ``leaf``'s bounds
    (a closed box), in list order: exact culling, the rule of the JS client's ``cannotReach``
    (:func:`_reaches`)."""
    kept: np.ndarray = cand[_reaches(lights, np.full(len(cand), leaf), cand)]
    return kept


def _reaches(lights: _Lights, leaves: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """bool [P]: whether light ``cand[i]`` may be a candidate somewhere in leaf ``leaves[i]``'s bounds (a
    closed box); False only where it is a candidate at no point of the box:

    - radius: a non-sun light with ``radius > 0`` farther than ``radius`` from the box. The box distance
      ``sqrt(gx*gx + gy*gy + gz*gz)`` (``g`` the per-axis gap) is rounded as the per-point ``d`` is, and
      rounding is monotonic: for any point in the box ``d >= `` it ``> radius``, which step 2 skips.
    - behind: a surface light, or a spot with ``stopdot2 >= 1e-9``, whose plane has the whole box behind
      it (``(corner - origin) . normal < -1e-9 * scale`` at the worst corner): at every point of the box the
      exact emitter cosine / spot dot is negative, and the computed one is within ~2e-15 of it, so at most
      0.01 (surface) or ``stopdot2`` (spot): step 2 skips it.
    """
    p = lights.params[cand]
    kind = lights.kind[cand]
    lo, hi = lights.leaf_bounds[leaves, :3], lights.leaf_bounds[leaves, 3:]
    origin, normal = p[:, 0:3], p[:, 6:9]
    gap = np.where(origin < lo, lo - origin, np.where(origin > hi, origin - hi, 0.0))
    box_d = np.sqrt(gap[:, 0] * gap[:, 0] + gap[:, 1] * gap[:, 1] + gap[:, 2] * gap[:, 2])
    radius = p[:, 12]
    far = (kind != LIGHT_SKY) & (radius > 0) & (box_d > radius)
    near_end, far_end = (lo - origin) * normal, (hi - origin) * normal
    most = np.maximum(near_end, far_end).sum(axis=1)
    scale = 1 + (np.abs(near_end) + np.abs(far_end)).sum(axis=1)
    facing_away = (kind == LIGHT_SURFACE) | ((kind == LIGHT_SPOT) & (p[:, 10] >= 1e-9))
    behind = facing_away & (most < -1e-9 * scale)
    reaches: np.ndarray = ~(far | behind)
    return reaches


def _candidate_terms(
    lights: _Lights, points: np.ndarray, cand: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Spec step 2 for points [n, 3] x lights ``cand`` [m]: (valid, score, ux, uy, uz, colour [n, m, 3])."""
    p = lights.params[cand]
    kind = lights.kind[cand]
    ox, oy, oz = p[:, 0], p[:, 1], p[:, 2]
    nx, ny, nz = p[:, 6], p[:, 7], p[:, 8]
    stopdot, stopdot2, exponent, radius = p[:, 9], p[:, 10], p[:, 11], p[:, 12]
    constant, linear, quadratic = p[:, 13], p[:, 14], p[:, 15]
    x, y, z = points[:, 0:1], points[:, 1:2], points[:, 2:3]
    sun = kind == LIGHT_SKY
    point = kind == LIGHT_POINT
    spot = kind == LIGHT_SPOT
    surface = kind == LIGHT_SURFACE

    dx = ox - x
    dy = oy - y
    dz = oz - z
    d2 = dx * dx + dy * dy + dz * dz
    d = np.sqrt(d2)
    ux = np.where(sun, -nx, dx / d)
    uy = np.where(sun, -ny, dy / d)
    uz = np.where(sun, -nz, dz / d)
    valid = sun | ((d2 != 0) & ~((radius > 0) & (d > radius)))

    den = constant + linear * d + quadratic * d2
    valid &= ~((point | spot) & ~(den > 0))
    att = np.where(surface, 1 / np.maximum(1, d2), 1 / den)
    facing = -(ux * nx + uy * ny + uz * nz)  # spot: dot with the axis; surface: the emitter cosine
    valid &= ~(spot & (facing <= stopdot2))
    valid &= ~(surface & (facing <= SURFACE_EMITTER_MIN))  # edge-on or behind: Engine_WorldLightAngle's cut
    t = (facing - stopdot2) / (stopdot - stopdot2)
    cone = np.where(facing >= stopdot, 1.0, np.where(exponent == 1, t, np.power(t, exponent)))

    s = values[lights.style[cand]]
    k = np.where(sun, s, s * att)
    k = np.where(spot, k * cone, k)
    k = np.where(surface, k * facing, k)
    colour = p[:, 3:6][None, :, :] * k[:, :, None]
    cr, cg, cb = colour[:, :, 0], colour[:, :, 1], colour[:, :, 2]
    score = 0.299 * cr + 0.587 * cg + 0.114 * cb
    valid &= score > 0
    return valid, np.where(valid, score, -np.inf), ux, uy, uz, colour


def compute_lighting(
    arrays: SidecarArrays,
    points: np.ndarray,
    values: np.ndarray | None = None,
    *,
    prepared: PreparedArrays | None = None,
    base: LookupResult | None = None,
) -> LightingResult:
    """Spec steps 1-4 for each point (float64 [N, 3] Source units) under style values ``values``
    (float64 [64]; default all 1.0). A sidecar without lights gives the 1.0 cube and no lights.
    ``base``: the 1.0 lookup of these points, when the caller has it already (step 1).

    Points are grouped by their culled candidate list; groups with few points are merged into passes
    over the union of their lists, a light outside a point's own list masked off as never a candidate
    there (columns stay in ascending light index, so ranks, ties and the fold order are the list's).
    Lights whose style value is 0 leave every list: their score is 0 (or NaN), never a candidate.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    values = np.ones(STYLE_COUNT) if values is None else np.asarray(values, dtype=np.float64)
    if values.shape != (STYLE_COUNT,):
        raise ValueError(f"style values: expected {STYLE_COUNT} values, found shape {values.shape}")
    if base is None:
        base = lookup(prepared if prepared is not None else arrays, points)
    n = len(points)
    ambient = base.cube.reshape(n, 18)
    cube = ambient.copy()
    local = np.full((n, LOCAL_LIGHTS), -1, dtype=np.int32)
    scores = np.zeros((n, LOCAL_LIGHTS), dtype=np.float64)
    candidates = np.zeros(n, dtype=np.int32)
    style_mask = np.zeros(n, dtype=np.uint64)
    lights = _Lights.from_arrays(arrays)
    finite = np.all(np.isfinite(points), axis=1)
    if lights is not None and n:
        leaf = base.leaf.astype(np.int64)
        row, sky = _list_rows(lights, leaf)
        gate_key = (row * 2 + sky) * 2 + base.lit  # the gated list (and the style mask) of a point
        box = lights.leaf_bounds[leaf]
        inside = finite & np.all((points >= box[:, :3]) & (points <= box[:, 3:]), axis=1)
        # Inside its leaf's bounds a point gets the leaf's culled list (_reaches), elsewhere the gated one.
        key = np.where(inside, (leaf * 2 + base.lit) * 2 + 1, gate_key * 2)
        rows = np.flatnonzero(finite)
        # The distinct keys (small integers), ascending, and any one point of each: all its points share
        # the key's list (an outside key's points differ in leaf, which only an inside key's list uses).
        present = np.zeros(int(key.max()) + 2 if n else 1, dtype=bool)
        present[key[rows]] = True
        inverse = (np.cumsum(present) - 1)[key[rows]]
        at = np.empty(int(np.count_nonzero(present)), dtype=np.int64)
        at[inverse] = rows
        lists, list_of_key, mask_of_key = _candidate_lists(lights, values, at, row, sky, base.lit, leaf, inside)
        style_mask[rows] = mask_of_key[inverse]
        point_list = list_of_key[inverse]
        small = point_list.astype(np.uint16) if len(lists) <= 1 << 16 else point_list  # a radix sort
        by_list = np.argsort(small, kind="stable")
        order = rows[by_list]
        sorted_lists = point_list[by_list]
        group_starts = np.flatnonzero(np.diff(sorted_lists, prepend=-1))
        groups = [
            (lists[int(sorted_lists[b])], order[b:e])
            for b, e in itertools.pairwise([*group_starts.tolist(), len(order)])
            if lists[int(sorted_lists[b])].size
        ]
        out = _Outputs(cube, local, scores, candidates)

        def one(task: tuple[np.ndarray, np.ndarray, list[_Group]], _: None) -> None:
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):  # per thread
                _light_pass(lights, points, *task, values, ambient, out)

        run_blocks(list(_passes(groups, len(lights.kind))), lambda: None, one)
    return LightingResult(
        leaf=base.leaf,
        lit=base.lit,
        ambient_cube=base.cube,
        cube=cube.reshape(n, 6, 3),
        lights=local,
        scores=scores,
        candidates=candidates,
        style_mask=style_mask,
    )


def _segments(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """int64 [sum(counts)]: ``starts[i] .. starts[i] + counts[i] - 1`` for every segment i, in order."""
    ends = np.cumsum(counts)
    out: np.ndarray = np.arange(int(ends[-1]) if len(ends) else 0) - np.repeat(ends - counts - starts, counts)
    return out


def _candidate_lists(
    lights: _Lights,
    values: np.ndarray,
    at: np.ndarray,
    row: np.ndarray,
    sky: np.ndarray,
    lit: np.ndarray,
    leaf: np.ndarray,
    inside: np.ndarray,
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """The candidate list of each key, given one point ``at[k]`` of it: (the distinct lists, each key's list
    [K], each key's style mask [K]). A key's list is its point's gated list (:func:`_gated`), culled to the
    leaf (:func:`_reaches`) when the point is inside its leaf's bounds, without lights at style value 0 (never
    a candidate: their score is 0 or NaN); its style mask is the gated list's. Made for every key at once,
    as flat (key, light) pairs."""
    # The gated lists, one per (list row, sky, lit) among the keys.
    gate = (row[at] * 2 + sky[at]) * 2 + lit[at]
    _, gate_first, gate_of_key = np.unique(gate, return_index=True, return_inverse=True)
    g_at = at[gate_first]
    first, count = lights.cluster_lights[row[g_at]].T
    listed = lights.visible[_segments(first, count)]
    listed_gate = np.repeat(np.arange(len(g_at)), count)
    keep = (sky[g_at][listed_gate] | (lights.kind[listed] != LIGHT_SKY)) & ~(
        lit[g_at][listed_gate] & ((lights.flags[listed] & LIGHT_FLAG_IN_AMBIENT_CUBE) != 0)
    )
    gated, gated_of = listed[keep], listed_gate[keep]
    gate_count = np.bincount(gated_of, minlength=len(g_at))
    gate_start = np.cumsum(gate_count) - gate_count
    styles = lights.style[gated]
    bits = np.where(styles != 0, np.left_shift(np.uint64(1), styles.astype(np.uint64)), np.uint64(0))
    gate_mask = np.zeros(len(g_at), dtype=np.uint64)
    filled = gate_count > 0
    if filled.any():
        gate_mask[filled] = np.bitwise_or.reduceat(bits, gate_start[filled])
    # Every key's list as (key, light) pairs.
    sizes = gate_count[gate_of_key]
    pair_light = gated[_segments(gate_start[gate_of_key], sizes)]
    pair_key = np.repeat(np.arange(len(at)), sizes)
    keep = values[lights.style[pair_light]] != 0
    kind, radius, stopdot2 = lights.kind, lights.params[:, 12], lights.params[:, 10]
    spot_cut = (kind == LIGHT_SPOT) & (stopdot2 >= 1e-9)
    cullable = ((kind != LIGHT_SKY) & (radius > 0)) | (kind == LIGHT_SURFACE) | spot_cut
    culled = inside[at][pair_key] & cullable[pair_light]  # only these can _reaches drop
    keep[culled] &= _reaches(lights, leaf[at][pair_key][culled], pair_light[culled])
    ends = np.cumsum(sizes).tolist()
    list_ids: dict[bytes, int] = {}  # keys whose lists are equal share their passes
    lists: list[np.ndarray] = []
    list_of_key = np.empty(len(at), dtype=np.int64)
    for k, (begin, end) in enumerate(zip([0, *ends][: len(ends)], ends, strict=True)):
        cand = pair_light[begin:end][keep[begin:end]]
        list_of_key[k] = list_ids.setdefault(cand.tobytes(), len(lists))
        if list_of_key[k] == len(lists):
            lists.append(cand)
    return lists, list_of_key, gate_mask[gate_of_key]


# Points x candidate columns of one pass: its [m, n] temporaries (a dozen) stay within the L2 and L3 caches.
_PASS_ELEMENTS: Final = 1 << 15
_FOLD_ELEMENTS: Final = 1 << 16  # fold products made at once (512 KiB of float64)
_SORT_MAX: Final = 16  # candidate columns up to which a row sort ranks faster than four argmax rounds
_MERGE_MAX_POINTS: Final = 256  # groups smaller than this are merged with their neighbours into passes
_MERGE_SLACK: Final = 1.5  # a merged pass's columns: at most this times its largest own list


@dataclass(frozen=True)
class _Outputs:
    """compute_lighting's result arrays, written row by row by the passes."""

    cube: np.ndarray  # float32 [N, 18]
    local: np.ndarray  # int32 [N, 4]
    scores: np.ndarray  # float64 [N, 4]
    candidates: np.ndarray  # int32 [N]


_Group = tuple[np.ndarray, np.ndarray]  # (a candidate list, ascending light indices; its points' rows)


def _passes(groups: list[_Group], light_count: int) -> Iterable[tuple[np.ndarray, np.ndarray, list[_Group]]]:
    """The passes over ``groups``: (columns, point rows, the groups in it). A large group is its own
    passes (cut to :data:`_PASS_ELEMENTS`); small ones are merged in list order while the union of their
    lists stays within :data:`_MERGE_SLACK` of the largest and the pass within its element budget."""
    pending: list[_Group] = []
    union = np.zeros(light_count, dtype=bool)
    widest = points = 0

    def flush() -> Iterable[tuple[np.ndarray, np.ndarray, list[_Group]]]:
        if pending:
            cols = np.flatnonzero(union)
            yield cols, np.concatenate([rows for _, rows in pending]), list(pending)

    for cand, rows in groups:
        if len(rows) >= _MERGE_MAX_POINTS:
            step = max(1, _PASS_ELEMENTS // cand.size)
            for part in range(0, len(rows), step):
                yield cand, rows[part : part + step], [(cand, rows[part : part + step])]
            continue
        grown = union.copy()
        grown[cand] = True
        size = int(np.count_nonzero(grown))
        wide = max(widest, cand.size)
        if pending and (size > _MERGE_SLACK * wide or (points + len(rows)) * size > _PASS_ELEMENTS):
            yield from flush()
            pending, grown = [], np.zeros(light_count, dtype=bool)
            grown[cand] = True
            size, wide, points = cand.size, cand.size, 0
        pending.append((cand, rows))
        union, widest, points = grown, wide, points + len(rows)
    yield from flush()


def _light_pass(
    lights: _Lights,
    all_points: np.ndarray,
    cols: np.ndarray,
    rows: np.ndarray,
    groups: list[_Group],
    values: np.ndarray,
    all_ambient: np.ndarray,
    out: _Outputs,
) -> None:
    """Spec steps 2-4 for points ``rows`` over light columns ``cols`` (ascending; each point's own list,
    from ``groups``, is a subset); writes those rows of ``out``.

    The terms are [m, n] arrays (candidates by points), so each candidate's fold is contiguous. The fold
    adds, light by light in list order, every face's ``c_ch * t`` with ``t`` and ``c`` zeroed where the
    spec adds nothing: a zero changes no bit of a sum that is never -0 (it starts at a non-negative cube).
    That needs the folded lights' colours and directions finite, true of any real map; a pass where they
    are not is folded by :func:`_rank_and_fold`, term by term under the spec's own conditions.
    """
    points = all_points[rows]
    ambient = all_ambient[rows]
    m, n = len(cols), len(rows)
    valid, score, u, colour = _pass_terms(lights, points, cols, values)
    if len(groups) > 1:  # a merged pass: a column outside a point's own list is no candidate there
        member = np.zeros((m, n), dtype=bool)
        at = 0
        for cand, group_rows in groups:
            member[np.searchsorted(cols, cand), at : at + len(group_rows)] = True
            at += len(group_rows)
        valid &= member
    ranked_score = np.where(valid, score, -np.inf).T.copy()  # [n, m]: ties go to the lower index
    everywhere = np.arange(n)
    fold = valid.copy()
    width = min(LOCAL_LIGHTS, m)
    local = np.full((n, LOCAL_LIGHTS), -1, dtype=np.int32)
    top = np.zeros((n, LOCAL_LIGHTS))
    if m <= _SORT_MAX:  # few columns: one stable sort of each row (what this ranking was before)
        ranked = np.argsort(-ranked_score, axis=1, kind="stable")[:, :width]
        best = np.take_along_axis(ranked_score, ranked, axis=1)
        ok = np.isfinite(best)
        local[:, :width] = np.where(ok, cols[ranked], -1)
        top[:, :width] = np.where(ok, best, 0.0)
        for rank in range(width):
            fold[ranked[:, rank], everywhere] = False
    else:  # many: four rounds of argmax, which takes the first (lowest index) of equal scores
        for rank in range(width):
            pick = np.argmax(ranked_score, axis=1)
            best = ranked_score[everywhere, pick]
            if not np.any(best > -np.inf):  # no candidate left anywhere: the rest stay -1
                break
            ok = np.isfinite(best)
            local[:, rank] = np.where(ok, cols[pick], -1)
            top[:, rank] = np.where(ok, best, 0.0)
            ranked_score[everywhere, pick] = -np.inf
            fold[pick, everywhere] = False
    out.local[rows] = local
    out.scores[rows] = top
    out.candidates[rows] = np.count_nonzero(valid, axis=0)
    sun = lights.kind[cols] == LIGHT_SKY
    exact_zeros = (
        not np.any(score[valid] == np.inf)  # valid and finite score: finite colours
        and bool(np.all(np.isfinite(lights.params[cols[sun], 6:9])))  # a sun's direction is its normal
        and not np.any(np.signbit(ambient))  # the sums start at a non-negative cube, never -0
    )
    if not exact_zeros:
        for cand, group_rows in groups:
            idx = group_rows
            _rank_and_fold(
                lights,
                all_points[idx],
                cand,
                values,
                all_ambient[idx],
                idx,
                out.cube,
                out.local,
                out.scores,
                out.candidates,
            )
        return
    # Folded lights only (valid, not local); other columns' t and c are 0. A folded light's u is finite:
    # a valid non-sun light has 0 < d < inf.
    some = np.flatnonzero(fold.any(axis=1))
    f = len(some)
    folded = slice(None) if f == m else some  # all lights folded somewhere (the common case): views
    fold = fold[folded]
    t = np.empty((f, 6, 1, n))
    for axis in range(3):
        ua = np.where(fold, u[axis][folded], 0.0)
        positive = np.maximum(ua, 0.0, out=t[:, 2 * axis, 0])
        np.subtract(positive, ua, out=t[:, 2 * axis + 1, 0])  # max(-ua, 0), exactly
    c = np.where(fold, colour[:, folded], 0.0).transpose(1, 0, 2)[:, None]  # [f, 1, 3, n]
    acc = np.ascontiguousarray(ambient.T, dtype=np.float64).reshape(6, 3, n)
    step = max(1, _FOLD_ELEMENTS // (18 * n))  # lights whose products stay in the L2 cache
    terms = np.empty((min(step, f), 6, 3, n))
    for j0 in range(0, f, step):
        j1 = min(j0 + step, f)
        np.multiply(t[j0:j1], c[j0:j1], out=terms[: j1 - j0])  # every c_ch * t of these lights
        for term in terms[: j1 - j0]:  # light by light, in list order
            acc += term
    out.cube[rows] = acc.reshape(18, n).T


def _pass_terms(
    lights: _Lights, points: np.ndarray, cols: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """Spec step 2 for lights ``cols`` [m] x points [n, 3], each light kind's steps on its own rows only:
    (valid [m, n], score [m, n], (ux, uy, uz) [m, n] each, colour [3, m, n]). The same operations in the
    same order as :func:`_candidate_terms` (whose ``np.where`` evaluates every kind's formula everywhere)."""
    p = lights.params[cols]
    kind = lights.kind[cols]
    x, y, z = points[:, 0].copy(), points[:, 1].copy(), points[:, 2].copy()

    def col(i: int, at: np.ndarray | slice = slice(None)) -> np.ndarray:  # parameter i, a column [m, 1]
        out: np.ndarray = p[at, i : i + 1]
        return out

    dx = col(0) - x
    dy = col(1) - y
    dz = col(2) - z
    d2 = dx * dx
    tmp = dy * dy
    d2 += tmp
    np.multiply(dz, dz, out=tmp)
    d2 += tmp
    d = np.sqrt(d2)
    ux, uy, uz = np.divide(dx, d, out=dx), np.divide(dy, d, out=dy), np.divide(dz, d, out=dz)
    valid = d2 != 0
    radius = p[:, 12]
    far = np.flatnonzero(radius > 0)
    if far.size:
        valid[far] &= ~(d[far] > col(12, far))
    s = values[lights.style[cols]][:, None]
    lit_by = {kind_: np.flatnonzero(kind == kind_) for kind_ in (LIGHT_SPOT, LIGHT_SURFACE, LIGHT_SKY)}
    # Points and spots: den, its test and k = s * att over every row (views, not gathers of the rows of a kind);
    # the other kinds' rows are then given their own k, and their validity never depends on den.
    k = col(14) * d
    k += col(13)  # constant + linear * d (the sum's order does not change it)
    quadratic = col(15) * d2
    k += quadratic
    den_ok = k > 0
    den_ok[lit_by[LIGHT_SURFACE]] = True
    den_ok[lit_by[LIGHT_SKY]] = True
    valid &= den_ok
    np.divide(1, k, out=k)  # att
    k *= s  # s * att
    at = lit_by[LIGHT_SPOT]
    if at.size:
        facing = -(ux[at] * col(6, at) + uy[at] * col(7, at) + uz[at] * col(8, at))
        stopdot, stopdot2, exponent = col(9, at), col(10, at), col(11, at)
        valid[at] &= ~(facing <= stopdot2)
        t = (facing - stopdot2) / (stopdot - stopdot2)
        cone = np.where(facing >= stopdot, 1.0, np.where(exponent == 1, t, np.power(t, exponent)))
        k[at] *= cone
    at = lit_by[LIGHT_SURFACE]
    if at.size:
        facing = -(ux[at] * col(6, at) + uy[at] * col(7, at) + uz[at] * col(8, at))
        valid[at] &= ~(facing <= SURFACE_EMITTER_MIN)  # edge-on or behind: Engine_WorldLightAngle's cut
        k[at] = s[at] * (1 / np.maximum(1, d2[at])) * facing
    at = lit_by[LIGHT_SKY]
    if at.size:
        ux[at], uy[at], uz[at] = -col(6, at), -col(7, at), -col(8, at)
        valid[at] = True
        k[at] = s[at]
    colour = np.empty((3, *k.shape))  # channel-major [3, m, n]
    for ch in range(3):
        np.multiply(col(3 + ch), k, out=colour[ch])
    score = colour[0] * 0.299
    np.multiply(colour[1], 0.587, out=tmp)
    score += tmp
    np.multiply(colour[2], 0.114, out=tmp)
    score += tmp
    valid &= score > 0
    return valid, score, (ux, uy, uz), colour


def _rank_and_fold(
    lights: _Lights,
    points: np.ndarray,
    cand: np.ndarray,
    values: np.ndarray,
    ambient: np.ndarray,
    idx: np.ndarray,
    cube: np.ndarray,
    local: np.ndarray,
    scores: np.ndarray,
    candidates: np.ndarray,
) -> None:
    """Spec steps 3 and 4 for one group of points sharing a candidate list; writes rows ``idx``."""
    valid, score, ux, uy, uz, colour = _candidate_terms(lights, points, cand, values)
    # Columns are in ascending light index, so a stable sort on -score breaks ties by lower index.
    ranked = np.argsort(-score, axis=1, kind="stable")[:, :LOCAL_LIGHTS]
    top_scores = np.take_along_axis(score, ranked, axis=1)
    top_valid = np.isfinite(top_scores)
    width = ranked.shape[1]
    local[idx, :width] = np.where(top_valid, cand[ranked], -1)
    scores[idx, :width] = np.where(top_valid, top_scores, 0.0)
    candidates[idx] = np.count_nonzero(valid, axis=1)
    fold = valid.copy()
    rows = np.arange(len(points))[:, None]
    fold[rows, ranked] = False
    cols = np.flatnonzero(fold.any(axis=0))
    if cols.size == 0:
        cube[idx] = ambient
        return
    # Every fold term c_ch * t (0.0 where not folded or t <= 0: adding 0.0 changes no bit of a sum
    # that starts at a non-negative cube value), added light by light in list order (one += per
    # light over every point of the pass), so the sum is the spec's, bit for bit.
    t = np.stack([ux[:, cols], -ux[:, cols], uy[:, cols], -uy[:, cols], uz[:, cols], -uz[:, cols]], axis=2)
    keep = fold[:, cols, None] & (t > 0)  # [n, m, 6]
    acc = ambient.astype(np.float64)
    for c in range(cols.size):
        term = np.where(keep[:, c, :, None], colour[:, cols[c], None, :] * t[:, c, :, None], 0.0)  # [n, 6, 3]
        acc += term.reshape(len(points), 18)
    cube[idx] = acc.astype(np.float32)


def light_scores(
    arrays: SidecarArrays,
    points: np.ndarray,
    light_ids: np.ndarray,
    values: np.ndarray,
    leaves: np.ndarray,
    lit: np.ndarray,
) -> np.ndarray:
    """The spec's score of light ``light_ids[i, k]`` at ``points[i]`` (float64 [N, k]); NaN where that
    light is not a candidate there (not in the leaf's list, gated, skipped) or the index is -1.

    Used by the verifier to accept two near-equal scores ranked the other way by another client.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.full(light_ids.shape, np.nan)
    lights = _Lights.from_arrays(arrays)
    if lights is None:
        return out
    row, sky = _list_rows(lights, leaves.astype(np.int64))
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for i in np.flatnonzero(np.any(light_ids >= 0, axis=1) & np.all(np.isfinite(points), axis=1)):
            cand = _gated(lights, int(row[i]), bool(sky[i]), bool(lit[i]))
            valid, score, *_ = _candidate_terms(lights, points[i : i + 1], cand, values)
            by_light = {int(c): float(s) for c, s, v in zip(cand, score[0], valid[0], strict=True) if v}
            for k, light in enumerate(light_ids[i]):
                if light >= 0 and int(light) in by_light:
                    out[i, k] = by_light[int(light)]
    return out
