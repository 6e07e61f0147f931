"""Shared fixtures: where the real maps are, and the rule that CI may not skip them."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_MAPS = Path(os.environ.get("LEAFCUBE_SHARED_MAPS", ROOT.parent / "shared" / "maps"))
SCHEMAS = ROOT / "schemas"
IN_CI = os.environ.get("CI", "").lower() == "true"

sys.path.insert(0, str(Path(__file__).resolve().parent))  # plain_reference, points


def real_map_paths() -> list[Path]:
    """The real PC maps (not edge/), sorted; empty when the folder is absent."""
    return sorted(SHARED_MAPS.glob("*.bsp")) if SHARED_MAPS.is_dir() else []


def require_real_maps() -> None:
    """Skip with a visible reason when the shared maps are absent; in CI that is a failure."""
    if not real_map_paths():
        reason = f"real maps not found in {SHARED_MAPS}"
        if IN_CI:
            pytest.fail(f"{reason}: CI must run the real-map tests", pytrace=False)
        pytest.skip(reason)


def real_map_params() -> list[object]:
    """Parametrize values for the real maps; one failing/skipping placeholder when absent."""
    paths = real_map_paths()
    if paths:
        return [pytest.param(p, id=p.stem) for p in paths]
    return [pytest.param(None, id="no-real-maps")]


@pytest.fixture(scope="session")
def manifest_validator():  # type: ignore[no-untyped-def]
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((SCHEMAS / "manifest.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)
