"""The README's "Static props" numbers, recomputed: how far the fallback lighting origin lies from the
engine's (illumposition through the prop's transform) on the 101 props whose models are public, and how
often each candidate point is in a solid leaf on every shared map."""

from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import IN_CI, ROOT, SHARED_MAPS, real_map_paths, require_real_maps
from leafcube.build import build_in_memory
from leafcube.model.mdl import parse_mdl_header
from leafcube.reference.lookup import lookup
from leafcube.sidecar.props import FALLBACK_HEIGHT, transform_points

PROPS = ROOT.parent / "shared" / "props"
WITH_MODELS = [
    SHARED_MAPS / "rc_deathmatch1.bsp",
    PROPS / "maps" / "rc_test_triggerfall.bsp",
    PROPS / "maps" / "elc_servers.bsp",
]


def _stats(d: np.ndarray) -> str:
    return f"{np.median(d):.1f} / p90 {np.percentile(d, 90):.1f} / max {np.max(d):.1f} units"


def _readme_section() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return text[text.index("## Static props") :].split("\n## ", 1)[0]


def test_the_readme_states_the_measured_fallback_error() -> None:
    require_real_maps()
    if not all(p.is_file() for p in WITH_MODELS):
        reason = "the static-prop test set (../shared/props) is missing"
        pytest.fail(reason) if IN_CI else pytest.skip(reason)
    up, bare, hull = [], [], []
    for path in WITH_MODELS:
        result = build_in_memory(path, game_dir=PROPS)
        a = result.arrays
        assert (a.propInfo[:, 3] == 1).all()  # every lighting origin here is the MDL's illumposition
        engine = a.propLightingOrigins.astype(np.float64)
        o, angles = a.propOrigins.astype(np.float64), a.propAngles.astype(np.float64)
        raised = transform_points(angles, o, np.tile([0.0, 0.0, FALLBACK_HEIGHT], (len(o), 1)))
        names = result.files.manifest.static_props.models
        models = [parse_mdl_header((PROPS / m.lower()).read_bytes(), where=m) for m in names]
        centre = np.array([(models[m].hull_min + models[m].hull_max) / 2 for m in a.propInfo[:, 0]])
        up.append(np.linalg.norm(raised - engine, axis=1))
        bare.append(np.linalg.norm(o - engine, axis=1))
        hull.append(np.linalg.norm(transform_points(angles, o, centre) - engine, axis=1))
    assert sum(len(d) for d in up) == 101
    solid_bare = solid_raised = total = 0
    for path in [*real_map_paths(), *WITH_MODELS[1:]]:
        a = build_in_memory(path).arrays
        if len(a.propOrigins) == 0:
            continue
        o, angles = a.propOrigins.astype(np.float64), a.propAngles.astype(np.float64)
        raised = transform_points(angles, o, np.tile([0.0, 0.0, FALLBACK_HEIGHT], (len(o), 1)))
        solid_bare += int(lookup(a, o).solid.sum())
        solid_raised += int(lookup(a, raised).solid.sum())
        total += len(o)
    section = " ".join(_readme_section().split())
    expected = {
        "up16": _stats(np.concatenate(up)),
        "origin": _stats(np.concatenate(bare)),
        "hull": _stats(np.concatenate(hull)),
        "solid": f"{solid_bare} bare origins and {solid_raised} raised points lie",
        "total": f"of the {total} props",
    }
    for key, text in expected.items():
        assert text in section, f"README 'Static props' should say {text!r} ({key})"
    assert f"raised {FALLBACK_HEIGHT:g} units" in section
    assert re.search(r"tests/sidecar/test_props_fallback\.py", section)
