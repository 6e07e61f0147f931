"""The sidecar format's one declaration (leafcube.sidecar.format): every copy agrees with it, its rules
hold, and a new array is one edit in it (the writer, both readers and the schema take a dummy one)."""

from __future__ import annotations

import copy
import json
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import leafcube.sidecar
from leafcube.build import build_in_memory
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import describe
from leafcube.sidecar.format import FORMAT, ArraySpec, CountSpec, FormatSpec
from leafcube.sidecar.generate import (
    JS_PATH,
    README_PATH,
    SCHEMA_PATH,
    generated,
    js_module,
    manifest_schema,
    readme_with_table,
)
from leafcube.sidecar.read import read_sidecar
from leafcube.sidecar.write import encode_sidecar, write_sidecar
from leafcube.testing.sample import sample_map_bytes

ROOT = Path(__file__).resolve().parents[2]
CLIENT = ROOT / "client"

# The dummy array of the next minor version: a count of its own, laid out first.
NEWEST = FORMAT.version
NEXT = f"{FORMAT.major}.{int(NEWEST.split('.')[1]) + 1}"
DUMMY = ArraySpec("dummyProps", "float32", ("X", 3), NEXT, "a test's array")
DUMMY_COUNT = CountSpec("X", "dummies", NEXT, "X dummies.")


@pytest.mark.parametrize("path", [JS_PATH, SCHEMA_PATH, README_PATH], ids=str)
def test_generated_copies_match_the_declaration(path: Path) -> None:
    expected = generated(ROOT)[path]
    assert (ROOT / path).read_text(encoding="utf-8") == expected, f"{path} drifted: run make generate"


def test_the_prose_spec_lists_every_array_as_declared() -> None:
    doc = leafcube.sidecar.__doc__ or ""
    rows = dict(re.findall(r"^``(\w+)``\s+(\w+\s+\[[^\]]*\])", doc, flags=re.MULTILINE))
    declared = {a.name: f"{a.dtype} {a.shape_text}" for a in FORMAT.arrays}
    assert {k: " ".join(v.split()) for k, v in rows.items()} == declared
    assert f"Format version {FORMAT.version}" in doc


def test_the_client_reads_the_same_declaration() -> None:
    script = "import('./src/format.js').then((m) => console.log(JSON.stringify(m.FORMAT)))"
    out = subprocess.run(["node", "-e", script], cwd=CLIENT, capture_output=True, text=True, timeout=60, check=True)
    assert json.loads(out.stdout) == FORMAT.to_json()


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda s: s.with_array(ArraySpec("late", "int8", ("L",), "1.0", "x")), "newer version's arrays"),
        (lambda s: s.with_array(ArraySpec("odd", "int8", ("Z",), NEWEST, "x")), "names no count"),
        (lambda s: s.with_array(ArraySpec("odd", "int8", (3, "L"), NEWEST, "x")), "first dimension"),
        (lambda s: s.with_array(ArraySpec("odd", "float64", ("L",), NEWEST, "x")), "dtype"),
        (lambda s: s.with_array(ArraySpec("planes", "int8", ("L",), NEWEST, "x")), "declared twice"),
        (lambda s: s.with_array(ArraySpec("odd", "int8", ("X",), NEWEST, "x"), counts=(DUMMY_COUNT,)), "after"),
        (lambda s: s.with_array(ArraySpec("late", "int8", ("L",), "1.1", "x")), "newer version's arrays"),
        (lambda s: s.with_array(ArraySpec("odd", "int8", ("L",), "2.0", "x")), "is not a 2.x"),
    ],
)
def test_the_declaration_refuses_what_would_break_readers(change: Any, words: str) -> None:
    with pytest.raises(ValueError, match=words):
        change(FORMAT)


def test_the_buffer_order_is_kept() -> None:
    # 1.2's static props and leafContents first, then bit for bit what 1.1 sidecars hold: the lighting arrays,
    # then 1.0's seven in their order (what the 1.0 and 1.1 readers check the buffer's end against).
    assert [a.name for a in FORMAT.arrays] == [
        "propOrigins", "propAngles", "propScales", "propFades", "propInfo", "propLightingOrigins", "propBaked",
        "bakedMeshes", "bakedColors", "leafContents",
        "leafVis", "lightParams", "lightInfo", "clusterLights", "visibleLights",
        "planes", "nodes", "leafBounds", "leafAmbient", "samplePositions", "sampleColors", "sampleExponents",
    ]  # fmt: skip


def test_versions_arrays_and_counts_by_version() -> None:
    assert FORMAT.versions == ("1.0", "1.1", "1.2", "1.3")
    assert [a.name for a in FORMAT.arrays_of("1.0")][-1] == "sampleExponents"
    assert len(FORMAT.arrays_of("1.0")) == 7 and len(FORMAT.arrays_of("1.1")) == 12
    assert len(FORMAT.arrays_of("1.2")) == 22 and FORMAT.arrays_of("1.2")[9].name == "leafContents"
    new_counts = FORMAT.counts_of("1.2")[len(FORMAT.counts_of("1.1")) :]
    assert [c.key for c in new_counts] == ["staticProps", "bakedMeshes", "bakedVertices"]  # R, Q, V
    assert FORMAT.arrays_of("1.9") == FORMAT.arrays  # a newer minor: every known array
    assert [c.key for c in FORMAT.counts_of("1.0")] == ["planes", "nodes", "leafs", "samples"]
    assert FORMAT.array("clusterLights").dims({"C": 5}) == (6, 2)


# --- a new array is one edit in the declaration ------------------------------------------------------


@pytest.fixture(scope="module")
def future(tmp_path_factory: pytest.TempPathFactory) -> tuple[FormatSpec, SidecarArrays, Any]:
    """The declaration plus DUMMY, and the sample map's arrays plus a dummy array under it."""
    spec = FORMAT.with_array(DUMMY, counts=(DUMMY_COUNT,))
    assert spec.version == NEXT and spec.arrays[0] is DUMMY
    bsp = tmp_path_factory.mktemp("future") / "leafcube_sample.bsp"
    bsp.write_bytes(sample_map_bytes())
    built = build_in_memory(bsp)
    dummy = np.arange(15, dtype=np.float32).reshape(5, 3) / 7
    arrays = SidecarArrays(spec, dummyProps=dummy, **{a.name: built.arrays[a.name] for a in FORMAT.arrays})
    return spec, arrays, built


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_a_dummy_array_round_trips_through_writer_and_readers(
    future: tuple[FormatSpec, SidecarArrays, Any], tmp_path: Path, compression: str
) -> None:
    spec, arrays, built = future
    files = encode_sidecar(arrays, describe(built.world), compression=compression)
    manifest = json.loads(files.manifest_bytes)
    assert manifest["formatVersion"] == NEXT and manifest["counts"]["dummies"] == 5
    assert next(iter(manifest["arrays"])) == "dummyProps"  # laid out first
    folder = write_sidecar(files, tmp_path / "future")

    # The Python reader with the new declaration has the array; today's reader reads the rest, as a
    # reader of one minor version must read the next one's sidecars.
    new = read_sidecar(folder, spec=spec)
    np.testing.assert_array_equal(new.arrays.dummyProps, arrays.dummyProps)
    old = read_sidecar(folder)
    assert not hasattr(old.arrays, "dummyProps")
    for a in FORMAT.arrays:
        np.testing.assert_array_equal(old.arrays[a.name], built.arrays[a.name], err_msg=a.name)

    # The schema made from the new declaration takes it, and so does today's (a newer minor may add keys).
    jsonschema = pytest.importorskip("jsonschema")
    today = json.loads((ROOT / SCHEMA_PATH).read_text())
    for schema in (manifest_schema(today, spec), today):
        jsonschema.Draft202012Validator(schema).validate(manifest)
    for kept in ("leafContents", "leafVis"):
        broken = copy.deepcopy(manifest)
        del broken["arrays"][kept]
        assert list(jsonschema.Draft202012Validator(today).iter_errors(broken)), f"a {NEXT} manifest keeps {kept}"

    # The JS reader, with the new declaration and with today's.
    _js_reads(folder, spec)


def _js_reads(folder: Path, spec: FormatSpec) -> None:
    if shutil.which("node") is None:
        pytest.fail("node is needed for the JS half of this test", pytrace=False)
    script = f"""
import {{ readFileSync }} from 'node:fs';
import {{ parseSidecar }} from './src/core.js';
const dir = {json.dumps(str(folder))};
const manifest = readFileSync(dir + '/manifest.json');
const uri = JSON.parse(manifest).buffer.uri;
const buffer = readFileSync(dir + '/' + uri);
const format = {json.dumps(spec.to_json())};
const withDummy = parseSidecar(manifest, buffer, {{ format }});
const today = parseSidecar(manifest, buffer);
console.log(JSON.stringify({{
  dummy: Array.from(withDummy.arrays.dummyProps ?? []),
  todayHasDummy: 'dummyProps' in today.arrays,
  leaf: [withDummy.findLeaf(100, 100, 64), today.findLeaf(100, 100, 64)],
}}));
"""
    out = subprocess.run(
        ["node", "--input-type=module", "-e", script], cwd=CLIENT, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    expected = (np.arange(15, dtype=np.float32) / np.float32(7)).tolist()
    assert got["dummy"] == pytest.approx(expected, rel=0, abs=0)
    assert got["todayHasDummy"] is False and got["leaf"][0] == got["leaf"][1]


def test_js_module_and_readme_table_come_from_the_declaration() -> None:
    spec = FORMAT.with_array(DUMMY, counts=(DUMMY_COUNT,))
    assert '"dummyProps"' in js_module(spec) and '"dummyProps"' not in js_module()
    readme = (ROOT / README_PATH).read_text()
    assert f"| `dummyProps` | float32 [X, 3] | {NEXT} |" in readme_with_table(readme, spec)
