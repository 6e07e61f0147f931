"""Replay a client's recorded lookups against the BSP itself and report every disagreement.

The expected answers are recomputed from the BSP (read, flatten, look up), never from the sidecar
the client used: a client bug and a stale sidecar both show. The leaf and the lit flag must match
exactly and the cube to float32 precision (the same float32 value).
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.bsp.world import FlavourChoice, read_world
from pipeline.errors import FlavourError
from pipeline.lookup import lookup
from pipeline.sidecar.flatten import SidecarArrays, flatten
from pipeline.sidecar.write import DEFAULT_ZSTD_LEVEL, encode_sidecar
from pipeline.verify.trace import Trace

STAGES = ("leaf", "lit", "borrowed leaf", "cube")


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

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "stage": self.stage,
            "position": list(self.position),
            "expected": {"leaf": self.expected_leaf, "lit": self.expected_lit, "cube": self.expected_cube},
            "recorded": {"leaf": self.recorded_leaf, "lit": self.recorded_lit, "cube": self.recorded_cube},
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
            )
        )
    return counts, shown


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
        lines.append(
            f"  #{m.index} [{m.stage}] at ({m.position[0]:.6g}, {m.position[1]:.6g}, {m.position[2]:.6g}):"
        )
        lines.append(
            f"      expected leaf {m.expected_leaf} lit {m.expected_lit} cube {_cube_text(m.expected_cube)}"
        )
        lines.append(
            f"      recorded leaf {m.recorded_leaf} lit {m.recorded_lit} cube {_cube_text(m.recorded_cube)}"
        )
    lines.append("  OK" if report.ok else "  FAILED")
    return "\n".join(lines)


def _cube_text(cube: list[float]) -> str:
    faces = ["+X", "-X", "+Y", "-Y", "+Z", "-Z"]
    return " ".join(
        f"{f}({cube[3 * i]:.5g},{cube[3 * i + 1]:.5g},{cube[3 * i + 2]:.5g})" for i, f in enumerate(faces)
    )
