"""Replay a client's recorded lookups against the BSP itself and report every disagreement.

The expected answers are recomputed from the BSP (read, flatten, look up), never from the sidecar
the client used: a client bug and a stale sidecar both show. The leaf and the lit flag must match
exactly and the cube to float32 precision (the same float32 value).

A trace with world lighting (trace 1.1) is also checked for the local lights, which must be the
same lights in the same order (two lights may trade places only when their scores agree to
``SCORE_RTOL``: the spec's one inexact operation, a spot's ``t ** exponent``, may round either way
in another client), and for the folded cube, to float32 precision (``CUBE_RTOL``).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from leafcube.bsp.world import FlavourChoice, read_world
from leafcube.errors import FlavourError
from leafcube.reference.lighting import SCORE_RTOL, compute_lighting, light_scores
from leafcube.reference.lookup import LookupResult, lookup
from leafcube.sidecar.flatten import SidecarArrays, flatten
from leafcube.sidecar.write import DEFAULT_ZSTD_LEVEL, encode_sidecar
from leafcube.verify.trace import Trace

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

    def to_dict(self) -> dict[str, Any]:
        expected: dict[str, Any] = {"leaf": self.expected_leaf, "lit": self.expected_lit, "cube": self.expected_cube}
        recorded: dict[str, Any] = {"leaf": self.recorded_leaf, "lit": self.recorded_lit, "cube": self.recorded_cube}
        if self.recorded_lights is not None:
            expected.update(lights=self.expected_lights, foldedCube=self.expected_folded)
            recorded.update(lights=self.recorded_lights, foldedCube=self.recorded_folded)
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


def identify_sidecar(bsp_path: str | os.PathLike[str], manifest_sha256: str) -> dict[str, Any]:
    """Which build of this BSP (flavour, compression) has this manifest sha256, if any.

    Rebuilds the manifest in memory for every flavour the map has and both compressions (zstd
    at the default level); a trace whose sha256 matches none came from a stale or foreign sidecar.
    """
    candidates: list[dict[str, Any]] = []
    for choice in ("auto", "hdr", "ldr"):
        try:
            world = read_world(bsp_path, choice)
        except FlavourError:  # a flavour the map lacks is simply not a candidate
            continue
        arrays, _ = flatten(world)
        for compression in ("none", "zstd"):
            files = encode_sidecar(world, arrays, compression=compression, zstd_level=DEFAULT_ZSTD_LEVEL)
            sha = hashlib.sha256(files.manifest_bytes).hexdigest()
            candidates.append({"flavour": choice, "compression": compression, "sha256": sha})
            if sha == manifest_sha256:
                return {
                    "matches": True,
                    "flavour": choice,
                    "builtFlavour": world.flavour,
                    "compression": compression,
                    "manifestSha256": manifest_sha256,
                }
    return {
        "matches": False,
        "manifestSha256": manifest_sha256,
        "reason": "stale or foreign sidecar: no build of this BSP has this manifest",
    }


def compare(arrays: SidecarArrays, trace: Trace, limit: int = 5) -> tuple[dict[str, int], list[Mismatch]]:
    """Count disagreements by stage and keep the first ``limit`` of them."""
    expected = lookup(arrays, trace.positions)
    leaf_bad = expected.leaf != trace.leaf
    lit_bad = ~leaf_bad & (expected.lit != trace.lit)
    cube_differs = np.any(expected.cube.reshape(-1, 18) != trace.cube.reshape(-1, 18), axis=1)
    cube_bad = ~leaf_bad & ~lit_bad & cube_differs
    leaves = np.clip(expected.leaf.astype(np.int64), 0, len(arrays.leafAmbient) - 1)
    borrowing = arrays.leafAmbient[leaves, 0].astype(np.int64) != leaves
    stage = np.full(trace.count, "", dtype=object)
    stage[cube_bad] = "cube"
    stage[cube_bad & borrowing] = "borrowed leaf"
    stage[lit_bad] = "lit"
    stage[leaf_bad] = "leaf"
    recorded_lights = None
    if trace.lighting is not None:
        ok = stage == ""
        lights_bad, folded_bad, expected_lights = _compare_lighting(arrays, trace, ok, expected)
        stage[ok & lights_bad] = "lights"
        stage[ok & ~lights_bad & folded_bad] = "folded cube"
        recorded_lights = trace.lighting.lights
    counts = {name: int(np.count_nonzero(stage == name)) for name in STAGES}
    shown = []
    for i in np.flatnonzero(stage != "")[:limit]:
        shown.append(
            Mismatch(
                index=int(i),
                stage=str(stage[i]),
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
    bsp_path: str | os.PathLike[str], trace: Trace, *, flavour: FlavourChoice | None = None, limit: int = 5
) -> ReplayReport:
    """Recompute every lookup of ``trace`` from the BSP and compare.

    The flavour is the one of the sidecar the trace names; with a stale or foreign sidecar it is
    ``flavour`` (default auto), and the report fails whatever the lookups say.
    """
    sidecar = identify_sidecar(bsp_path, trace.manifest_sha256)
    choice: FlavourChoice = flavour or (sidecar["flavour"] if sidecar["matches"] else "auto")
    world = read_world(bsp_path, choice)
    arrays, _ = flatten(world)
    counts, shown = compare(arrays, trace, limit)
    return ReplayReport(str(bsp_path), trace.count, sidecar, counts, shown)


def format_report(report: ReplayReport) -> str:
    """The human-readable report."""
    lines = [f"replay {report.bsp}: {report.lookups:,} lookups checked"]
    s = report.sidecar
    if s["matches"]:
        lines.append(
            f"  sidecar: built from this BSP ({s['flavour']} -> {s['builtFlavour'] or 'unlit'}, "
            f"{s['compression']}), manifest {s['manifestSha256'][:12]}..."
        )
    else:
        lines.append(f"  sidecar: {s['reason']} (manifest {s['manifestSha256'][:12]}...)")
    total = sum(report.counts.values())
    lines.append(f"  mismatches: {total:,}" + "".join(f", {k} {v:,}" for k, v in report.counts.items()))
    for m in report.mismatches:
        lines.append(f"  #{m.index} [{m.stage}] at ({m.position[0]:.6g}, {m.position[1]:.6g}, {m.position[2]:.6g}):")
        lines.append(f"      expected leaf {m.expected_leaf} lit {m.expected_lit} cube {_cube_text(m.expected_cube)}")
        lines.append(f"      recorded leaf {m.recorded_leaf} lit {m.recorded_lit} cube {_cube_text(m.recorded_cube)}")
        if m.recorded_lights is not None and m.stage in ("lights", "folded cube"):
            assert m.expected_folded is not None and m.recorded_folded is not None
            lines.append(f"      expected lights {m.expected_lights} folded {_cube_text(m.expected_folded)}")
            lines.append(f"      recorded lights {m.recorded_lights} folded {_cube_text(m.recorded_folded)}")
    lines.append("  OK" if report.ok else "  FAILED")
    return "\n".join(lines)


def _cube_text(cube: list[float]) -> str:
    faces = ["+X", "-X", "+Y", "-Y", "+Z", "-Z"]
    return " ".join(f"{f}({cube[3 * i]:.5g},{cube[3 * i + 1]:.5g},{cube[3 * i + 2]:.5g})" for i, f in enumerate(faces))
