"""Replay a client's recorded lookups against the BSP itself and report every disagreement.

The expected answers are recomputed from the BSP (read, flatten, look up), never from the sidecar
the client used: a client bug and a stale sidecar both show. The leaf and the lit flag must match
exactly and the cube to float32 precision (the same float32 value).

A trace with world lighting (trace 1.1) is also checked for the local lights, which must be the
same lights in the same order (two lights may trade places only when their scores agree to
``SCORE_RTOL``: the spec's one inexact operation, a spot's ``t ** exponent``, may round either way
in another client), and for the folded cube, to float32 precision (``CUBE_RTOL``).

Which sidecar the lookups used: a trace 1.2 carries what the sidecar holds (its uncompressed
buffer's sha256, its source BSP's sha256 and file name, its flavour); replay rebuilds that flavour
once, in memory, and the same arrays both identify the sidecar and answer the lookups. Compression
and zstd level never matter. A legacy trace (1.0, 1.1) names the sidecar only by its manifest's
sha256, which replay looks for among the builds at the default options.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from leafcube.bsp.world import FlavourChoice
from leafcube.build import build_in_memory
from leafcube.errors import FlavourError
from leafcube.reference.lighting import SCORE_RTOL, compute_lighting, light_scores
from leafcube.reference.lookup import LookupResult, lookup
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.verify.props import PROP_STAGE, check_props
from leafcube.verify.trace import Trace, TraceIdentity

STAGES = ("leaf", "lit", "borrowed leaf", "cube", "lights", "folded cube")
CUBE_RTOL = 2.5e-7  # two float32 ulps: the folded cube may differ by the rounding of one pow


@dataclass(frozen=True)
class Mismatch:
    """One disagreeing lookup: where, at which stage, what the BSP says and what was recorded."""

    index: int
    stage: str
    position: tuple[float, float, float]
    expected_leaf: int
    recorded_leaf: int
    expected_lit: bool
    recorded_lit: bool
    expected_cube: list[float]
    recorded_cube: list[float]
    expected_lights: list[int] | None = None  # trace 1.1 only
    recorded_lights: list[int] | None = None
    expected_folded: list[float] | None = None
    recorded_folded: list[float] | None = None
    prop: int | None = None  # a static prop's record (verify/props.py); its lighting origin by the BSP:
    expected_position: list[float] | None = None

    def to_dict(self) -> dict[str, Any]:
        expected: dict[str, Any] = {"leaf": self.expected_leaf, "lit": self.expected_lit, "cube": self.expected_cube}
        recorded: dict[str, Any] = {"leaf": self.recorded_leaf, "lit": self.recorded_lit, "cube": self.recorded_cube}
        if self.recorded_lights is not None:
            expected.update(lights=self.expected_lights, foldedCube=self.expected_folded)
            recorded.update(lights=self.recorded_lights, foldedCube=self.recorded_folded)
        if self.prop is not None:
            expected.update(prop=self.prop, position=self.expected_position)
            recorded.update(prop=self.prop, position=list(self.position))
        return {
            "index": self.index,
            "stage": self.stage,
            "position": list(self.position),
            "expected": expected,
            "recorded": recorded,
        }


@dataclass(frozen=True)
class ReplayReport:
    """The outcome of a replay; ``ok`` only when every lookup matches and the sidecar is this BSP's."""

    bsp: str
    lookups: int
    sidecar: dict[str, Any]
    counts: dict[str, int]
    mismatches: list[Mismatch] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.sidecar["matches"] and not any(self.counts.values())

    def to_dict(self) -> dict[str, Any]:
        return {
            "bsp": self.bsp,
            "ok": self.ok,
            "lookups": self.lookups,
            "sidecar": self.sidecar,
            "mismatches": dict(self.counts),
            "firstMismatches": [m.to_dict() for m in self.mismatches],
        }


@dataclass(frozen=True)
class _Build:
    """One in-memory build of the BSP: its arrays, its parsed manifest and the manifest's sha256."""

    arrays: SidecarArrays
    manifest: dict[str, Any]
    sha256: str

    @property
    def flavour(self) -> str | None:
        flavour: str | None = self.manifest["lighting"]["flavour"]
        return flavour


GameDir = str | os.PathLike[str] | None  # the game folder the sidecar's props were built with (build --game-dir)


def _build(
    bsp_path: str | os.PathLike[str], flavour: FlavourChoice, compression: str = "none", game_dir: GameDir = None
) -> _Build:
    """Read and flatten the BSP (one read) and encode it as ``build`` would, in memory."""
    result = build_in_memory(bsp_path, flavour=flavour, compression=compression, game_dir=game_dir)
    data = result.files.manifest_bytes
    return _Build(result.arrays, json.loads(data), hashlib.sha256(data).hexdigest())


_Identified = tuple[dict[str, Any], SidecarArrays, FlavourChoice]  # the report's sidecar, the arrays, their choice


def identify_sidecar(
    bsp_path: str | os.PathLike[str], trace: Trace, *, flavour: FlavourChoice | None = None, game_dir: GameDir = None
) -> _Identified:
    """Whether the trace's sidecar was built from this BSP; the arrays to replay against and their flavour choice.

    A trace 1.2 names its sidecar by content (:func:`_identify_by_content`); a legacy trace only by
    its manifest sha256 (:func:`_identify_by_manifest`). ``flavour`` forces the replay's flavour
    (default: the sidecar's own). The returned dict is the report's ``sidecar``.
    """
    if trace.identity is not None:
        return _identify_by_content(bsp_path, trace.identity, trace.manifest_sha256, flavour, game_dir)
    return _identify_by_manifest(bsp_path, trace, flavour, game_dir)


def _identify_by_content(
    bsp_path: str | os.PathLike[str],
    ident: TraceIdentity,
    manifest_sha256: str,
    forced: FlavourChoice | None,
    game_dir: GameDir = None,
) -> _Identified:
    """Rebuild the sidecar's own flavour once and compare what it holds: the uncompressed buffer's
    sha256 (the arrays: compression and zstd level never change it) and the source BSP's sha256.

    The sidecar's flavour is rebuilt as an explicit choice, which gives the same arrays as the
    auto build that picked it and also reproduces a placeholder side built on request; an unlit
    sidecar (flavour None) is what auto builds. One read of the BSP, unless the trace names a
    flavour this BSP lacks (then auto, for the report) or ``forced`` asks for another flavour
    than the sidecar's (then the sidecar's too, to identify it).
    """
    own: FlavourChoice = ident.flavour or "auto"  # type: ignore[assignment]  # "hdr" | "ldr" | None
    choice: FlavourChoice = forced or own
    lacks = False  # the BSP has no side of the sidecar's flavour
    try:
        replayed = _build(bsp_path, choice, game_dir=game_dir)
    except FlavourError:
        if forced is not None:
            raise
        lacks, choice = True, "auto"
        replayed = _build(bsp_path, choice, game_dir=game_dir)
    reference = None if lacks else replayed  # this BSP built in the sidecar's flavour
    if not lacks and choice != own and replayed.flavour != ident.flavour:  # forced to another flavour
        try:
            reference = _build(bsp_path, own, game_dir=game_dir)
        except FlavourError:
            lacks, reference = True, None
    source = replayed.manifest["source"]
    rebuilt_buffer = reference.manifest["buffer"]["sha256"] if reference is not None else None
    built = ident.flavour or "unlit"
    if ident.source_sha256 == source["sha256"]:
        if rebuilt_buffer == ident.buffer_sha256:
            status, reason = "this BSP", None
        elif lacks:
            status = "stale"
            reason = f"stale sidecar: built from this BSP as {built}, a flavour this leafcube does not find in it"
        else:
            status = "stale"
            reason = (
                f"stale sidecar: built from this BSP, but its arrays (buffer {ident.buffer_sha256[:12]}...) differ "
                f"from a fresh {built} build's ({str(rebuilt_buffer)[:12]}...): another leafcube version built it"
            )
    elif ident.source_file_name == source["fileName"]:
        status = "stale"
        reason = (
            f"stale sidecar: built from another revision of {_name(source['fileName'])} "
            f"(source sha256 {ident.source_sha256[:12]}..., this BSP {source['sha256'][:12]}...)"
        )
    else:
        status = "foreign"
        reason = (
            f"foreign sidecar: built from {_name(ident.source_file_name)} (source sha256 "
            f"{ident.source_sha256[:12]}...), not from {_name(source['fileName'])}"
        )
    sidecar: dict[str, Any] = {
        "matches": status == "this BSP",
        "status": status,
        "identifiedBy": "content",
        "flavour": choice,
        "builtFlavour": ident.flavour,
        "replayedFlavour": replayed.flavour,
        "manifestSha256": manifest_sha256,
        "bufferSha256": ident.buffer_sha256,
        "sourceSha256": ident.source_sha256,
        "sourceFileName": ident.source_file_name,
        "rebuilt": {  # this BSP, built in the sidecar's flavour
            "bufferSha256": rebuilt_buffer,
            "sourceSha256": source["sha256"],
            "sourceFileName": source["fileName"],
        },
    }
    if reason is not None:
        sidecar["reason"] = reason
    return sidecar, replayed.arrays, choice


def _identify_by_manifest(
    bsp_path: str | os.PathLike[str], trace: Trace, forced: FlavourChoice | None, game_dir: GameDir = None
) -> _Identified:
    """A legacy trace (1.0, 1.1) names its sidecar by the manifest sha256 alone: rebuild the
    manifest of every flavour the map has, uncompressed and zstd at the default level, until one
    has that sha256. The manifest holds the stored (compressed) buffer's size and sha256, so a
    sidecar built at another zstd level is not recognised (record the trace again: 1.2 identifies it).

    Each candidate is one read of the BSP; the first (``forced`` or auto, uncompressed) is also
    the one replayed unless another flavour matches, so the common case, an auto build, takes one
    read (uncompressed) or two (zstd); a stale or foreign sidecar, two per flavour.
    """
    target = trace.manifest_sha256
    first_choice: FlavourChoice = forced or "auto"
    first = _build(bsp_path, first_choice, game_dir=game_dir)
    present = first.manifest["lighting"]["flavoursPresent"]
    version = first.manifest["formatVersion"]

    def found(build: _Build, choice: FlavourChoice, compression: str) -> _Identified:
        replayed = build if forced is None else first
        sidecar = {
            "matches": True,
            "status": "this BSP",
            "identifiedBy": "manifest",
            "flavour": forced or choice,
            "builtFlavour": build.flavour,
            "replayedFlavour": replayed.flavour,
            "compression": compression,
            "manifestSha256": target,
        }
        return sidecar, replayed.arrays, forced or choice

    tried: set[str | None] = set()  # the flavours built (None: unlit)
    candidates: tuple[FlavourChoice, ...] = (first_choice, "auto", "hdr", "ldr")
    for choice in dict.fromkeys(candidates):
        if choice != "auto" and (choice not in present or choice in tried):
            continue
        build = first if choice == first_choice else _build(bsp_path, choice, game_dir=game_dir)
        if build.flavour in tried:  # auto builds what an explicit choice already built
            continue
        tried.add(build.flavour)
        if build.sha256 == target:
            return found(build, choice, "none")
        if _build(bsp_path, choice, "zstd", game_dir).sha256 == target:
            return found(build, choice, "zstd")
    reason = (
        "stale or foreign sidecar: no build of this BSP at the default options has this manifest (a legacy "
        "trace cannot name a sidecar built with another --zstd-level: record it again with a current client)"
    )
    if trace.sidecar_format_version != version:
        reason += f"; the trace says sidecar format {trace.sidecar_format_version}, this leafcube builds {version}"
    sidecar = {
        "matches": False,
        "status": "stale or foreign",
        "identifiedBy": "manifest",
        "flavour": first_choice,
        "replayedFlavour": first.flavour,
        "manifestSha256": target,
        "reason": reason,
    }
    return sidecar, first.arrays, first_choice


def _name(file_name: str) -> str:
    """A file name for a message: a hostile trace's name may be long or hold control characters."""
    text = file_name if len(file_name) <= 80 else file_name[:77] + "..."
    return repr(text) if not text.isprintable() else text


def _rows_differing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """bool [N]: rows of ``a`` and ``b`` ([N, k] float) with any value ``!=`` (NaN differs; -0 == 0). One scan
    for the whole array and a scatter of the (usually none) differing values, instead of a reduction over
    each short row."""
    differ = np.zeros(len(a), dtype=bool)
    if a.size:
        differ[np.flatnonzero(a.reshape(len(a), -1) != b.reshape(len(b), -1)) // (a.size // len(a))] = True
    return differ


def compare(arrays: SidecarArrays, trace: Trace, limit: int = 5) -> tuple[dict[str, int], list[Mismatch]]:
    """Count disagreements by stage and keep the first ``limit`` of them."""
    expected = lookup(arrays, trace.positions)
    leaf_bad = expected.leaf != trace.leaf
    lit_bad = ~leaf_bad & (expected.lit != trace.lit)
    cube_bad = ~leaf_bad & ~lit_bad & _rows_differing(expected.cube, trace.cube)
    props = check_props(arrays, trace)  # None without prop records
    stages = STAGES if props is None else (PROP_STAGE, *STAGES)
    code = {name: i + 1 for i, name in enumerate(stages)}  # 0: no mismatch
    stage = np.zeros(trace.count, dtype=np.int8)
    bad_cube = np.flatnonzero(cube_bad)
    leaves = np.clip(expected.leaf[bad_cube].astype(np.int64), 0, len(arrays.leafAmbient) - 1)
    borrowing = arrays.leafAmbient[leaves, 0].astype(np.int64) != leaves
    stage[bad_cube] = np.where(borrowing, code["borrowed leaf"], code["cube"])
    stage[lit_bad] = code["lit"]
    stage[leaf_bad] = code["leaf"]
    if props is not None:
        stage[props.bad] = code[PROP_STAGE]  # a prop lit elsewhere than its lighting origin, first of all
    recorded_lights = None
    if trace.lighting is not None:
        ok = stage == 0
        lights_bad, folded_bad, expected_lights = _compare_lighting(arrays, trace, ok, expected)
        stage[ok & lights_bad] = code["lights"]
        stage[ok & ~lights_bad & folded_bad] = code["folded cube"]
        recorded_lights = trace.lighting.lights
    tally = np.bincount(stage, minlength=len(stages) + 1)
    counts = {name: int(tally[code[name]]) for name in stages}
    shown = []
    for i in np.flatnonzero(stage)[:limit]:
        shown.append(
            Mismatch(
                index=int(i),
                stage=stages[int(stage[i]) - 1],
                position=tuple(float(v) for v in trace.positions[i]),  # type: ignore[arg-type]
                expected_leaf=int(expected.leaf[i]),
                recorded_leaf=int(trace.leaf[i]),
                expected_lit=bool(expected.lit[i]),
                recorded_lit=bool(trace.lit[i]),
                expected_cube=[float(v) for v in expected.cube[i].ravel()],
                recorded_cube=[float(v) for v in trace.cube[i].ravel()],
                expected_lights=None if recorded_lights is None else [int(v) for v in expected_lights.lights[i]],
                recorded_lights=None if recorded_lights is None else [int(v) for v in recorded_lights[i]],
                expected_folded=None
                if recorded_lights is None
                else [float(v) for v in expected_lights.cube[i].ravel()],
                recorded_folded=None
                if trace.lighting is None
                else [float(v) for v in trace.lighting.lit_cube[i].ravel()],
                prop=None if trace.prop is None or trace.prop[i] < 0 else int(trace.prop[i]),
                expected_position=None if props is None else props.expected_position(int(i)),
            )
        )
    return counts, shown


def _compare_lighting(
    arrays: SidecarArrays, trace: Trace, rows: np.ndarray, base: LookupResult
) -> tuple[np.ndarray, np.ndarray, Any]:
    """(lights differ [N], folded cube differs [N], the expected LightingResult) for the 1.1 stages."""
    assert trace.lighting is not None
    rec = trace.lighting
    n = trace.count
    lights = np.full((n, 4), -1, dtype=np.int32)
    scores = np.zeros((n, 4))
    folded = np.zeros((n, 6, 3), dtype=np.float32)
    for set_index in np.unique(rec.style_set):  # one pass per style-value snapshot
        members = np.flatnonzero(rec.style_set == set_index)
        part = LookupResult(base.leaf[members], base.lit[members], base.cube[members])
        result = compute_lighting(arrays, trace.positions[members], rec.style_values[set_index], base=part)
        lights[members], scores[members], folded[members] = result.lights, result.scores, result.cube
    lights_bad = np.any(lights != rec.lights, axis=1) & rows
    for i in np.flatnonzero(lights_bad):  # near-equal scores may rank the other way elsewhere
        values = rec.style_values[rec.style_set[i]]
        theirs = light_scores(
            arrays,
            trace.positions[i : i + 1],
            rec.lights[i : i + 1],
            values,
            trace.leaf[i : i + 1],
            trace.lit[i : i + 1],
        )[0]
        used = rec.lights[i] >= 0
        same_slots = np.array_equal(used, lights[i] >= 0) and len(set(rec.lights[i][used])) == int(used.sum())
        close = np.abs(theirs[used] - scores[i][used]) <= SCORE_RTOL * np.abs(scores[i][used])
        if same_slots and bool(np.all(close)):
            lights_bad[i] = False
    a, b = folded.reshape(n, 18), rec.lit_cube.reshape(n, 18)
    folded_bad = ~np.all(np.isclose(a, b, rtol=CUBE_RTOL, atol=0.0, equal_nan=True), axis=1)
    return lights_bad, folded_bad, _Expected(lights, folded)


@dataclass(frozen=True)
class _Expected:
    lights: np.ndarray
    cube: np.ndarray


def replay(
    bsp_path: str | os.PathLike[str],
    trace: Trace,
    *,
    flavour: FlavourChoice | None = None,
    limit: int = 5,
    game_dir: GameDir = None,
) -> ReplayReport:
    """Recompute every lookup of ``trace`` from the BSP and compare.

    The flavour is the one of the sidecar the trace names (``flavour`` forces another); the arrays
    that identify the sidecar are the ones the lookups are compared against (a trace 1.2 reads the
    BSP once). With a stale or foreign sidecar the report fails whatever the lookups say. ``game_dir``: the
    game folder the sidecar was built with (``build --game-dir``), whose MDLs its props' lighting origins
    came from: without it the rebuilt props differ and the sidecar reads as stale.
    """
    sidecar, arrays, _ = identify_sidecar(bsp_path, trace, flavour=flavour, game_dir=game_dir)
    counts, shown = compare(arrays, trace, limit)
    return ReplayReport(str(bsp_path), trace.count, sidecar, counts, shown)


def format_report(report: ReplayReport) -> str:
    """The human-readable report."""
    lines = [f"replay {report.bsp}: {report.lookups:,} lookups checked"]
    s = report.sidecar
    replayed = s["replayedFlavour"] or "unlit"
    replayed = replayed if s["flavour"] == replayed else f"{s['flavour']} -> {replayed}"
    if s["identifiedBy"] == "content":
        how = f"by content: buffer {s['bufferSha256'][:12]}..., source {s['sourceSha256'][:12]}..."
    else:
        how = f"legacy trace, by manifest {s['manifestSha256'][:12]}..."
    if s["matches"]:
        built = s["builtFlavour"] or "unlit"
        if s["identifiedBy"] == "manifest":
            built += f", {s['compression']}"
        lines.append(f"  sidecar: built from this BSP ({built}; {how}; replayed as {replayed})")
    else:
        lines.append(f"  sidecar: {s['reason']} ({how}; replayed as {replayed})")
    total = sum(report.counts.values())
    lines.append(f"  mismatches: {total:,}" + "".join(f", {k} {v:,}" for k, v in report.counts.items()))
    for m in report.mismatches:
        lines.append(f"  #{m.index} [{m.stage}] at ({m.position[0]:.6g}, {m.position[1]:.6g}, {m.position[2]:.6g}):")
        lines.append(f"      expected leaf {m.expected_leaf} lit {m.expected_lit} cube {_cube_text(m.expected_cube)}")
        lines.append(f"      recorded leaf {m.recorded_leaf} lit {m.recorded_lit} cube {_cube_text(m.recorded_cube)}")
        if m.stage == PROP_STAGE:
            where = "no such prop in this BSP" if m.expected_position is None else f"at {m.expected_position}"
            lines.append(f"      static prop {m.prop}: its lighting origin is {where}")
        if m.recorded_lights is not None and m.stage in ("lights", "folded cube"):
            assert m.expected_folded is not None and m.recorded_folded is not None
            lines.append(f"      expected lights {m.expected_lights} folded {_cube_text(m.expected_folded)}")
            lines.append(f"      recorded lights {m.recorded_lights} folded {_cube_text(m.recorded_folded)}")
    lines.append("  OK" if report.ok else "  FAILED")
    return "\n".join(lines)


def _cube_text(cube: list[float]) -> str:
    faces = ["+X", "-X", "+Y", "-Y", "+Z", "-Z"]
    return " ".join(f"{f}({cube[3 * i]:.5g},{cube[3 * i + 1]:.5g},{cube[3 * i + 2]:.5g})" for i, f in enumerate(faces))
