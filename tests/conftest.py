"""Shared fixtures: where the real maps are, and the rule that CI may not skip them."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHARED_MAPS = Path(os.environ.get("LEAFCUBE_SHARED_MAPS", ROOT.parent / "shared" / "maps"))
SHARED_PROPS = ROOT.parent / "shared" / "props"  # maps and the models their static props use, as a game folder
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


def require_shared_props(*paths: Path) -> None:
    """Skip with a visible reason when the static-prop test set (or any of ``paths`` in it) is absent; in CI
    that is a failure."""
    missing = [p for p in (SHARED_PROPS, *paths) if not p.exists()]
    if missing:
        reason = f"the static-prop test set is not complete: {missing[0]} not found"
        if IN_CI:
            pytest.fail(f"{reason}: CI must run the real-map tests", pytrace=False)
        pytest.skip(reason)


def require_node() -> str:
    """The node executable, for tests that run the JS client: skip with the reason when node or
    client/node_modules is missing (in CI a failure)."""
    node = shutil.which("node")
    if node is None or not (ROOT / "client" / "node_modules").is_dir():
        reason = "node or client/node_modules missing (run make test, which runs npm ci)"
        if IN_CI:
            pytest.fail(reason, pytrace=False)
        pytest.skip(reason)
    return node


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


@pytest.fixture(autouse=True)
def _every_manifest_validates(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    """After each test, every manifest.json it wrote under its tmp_path validates against the schema,
    whatever its version (a "1.0" manifest against the 1.0 rules, a newer minor against the rules
    for newer minors).

    Tests that break a manifest on purpose carry ``@pytest.mark.invalid_manifest``; a file that is
    not JSON, or not a leafcube manifest at all, is a test's garbage on purpose and is not checked.
    """
    yield
    tmp = request.node.funcargs.get("tmp_path")
    if tmp is None:
        return
    manifests = [
        p
        for p in Path(tmp).rglob("manifest.json")
        if not any(part.startswith(".") for part in p.parts) and p.is_file() and p.stat().st_size <= 1 << 20
    ]  # regular, manifest-sized files only: a hostile test may leave a FIFO or a sparse giant named so
    if not manifests:
        return
    jsonschema = pytest.importorskip("jsonschema")
    validator = jsonschema.Draft202012Validator(json.loads((SCHEMAS / "manifest.schema.json").read_text()))
    for path in manifests:
        try:
            data = json.loads(path.read_bytes())
        except ValueError:
            continue  # a test that corrupts a manifest on purpose
        if not isinstance(data, dict) or data.get("format") != "leafcube.sidecar":
            continue  # a test's garbage on purpose
        errors = sorted(validator.iter_errors(data), key=str)
        if errors and request.node.get_closest_marker("invalid_manifest") is None:
            pytest.fail(f"{path}: manifest fails the schema: {errors[0].message}", pytrace=False)
