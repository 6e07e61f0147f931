"""The JavaScript client lights every static prop exactly as Python does (leafcube-client/props against
leafcube.reference.props), on a designed sidecar and on every shared map that has props.

``tests/client/props_trace.mjs`` lights the props with ``StaticPropLighting`` (styles set, advanced and refreshed
as a renderer does), records them with ``LookupRecorder.recordProps`` and dumps the baked run-time lighting and
the decoded baked colours. Compared as the client parity tests compare lookups: leaf, lit and the ambient cube
bit for bit, the same local lights in the same order, the folded cube to float32 precision (a spot's
``t ** exponent`` may round differently in V8 and numpy); the decode table and the decoded colours bit for bit.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT, SHARED_PROPS, real_map_params, require_node, require_real_maps, require_shared_props
from leafcube.build import build
from leafcube.reference.lighting import StyleSetting, style_values_after
from leafcube.reference.props import (
    baked_color_table,
    baked_prop_lighting,
    decode_baked_colors,
    light_props,
    static_props,
)
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.read import read_sidecar
from leafcube.verify.trace import read_trace
from props_maps import designed_map, props_sidecar

SCRIPT = Path(__file__).with_name("props_trace.mjs")
CUBE_RTOL = 2.5e-7


def compare_with_python(sidecar_dir: Path, tmp: Path, values: dict[int, float], seconds: float) -> int:
    """Run props_trace.mjs on ``sidecar_dir`` and compare everything with Python; the number of props."""
    trace_file, extra_file = tmp / "props.msgpack", tmp / "extra.bin"
    options = [*(x for s, v in values.items() for x in ("--value", f"{s}={v}")), "--time", str(seconds)]
    run = subprocess.run(
        [require_node(), str(SCRIPT), str(sidecar_dir), str(trace_file), str(extra_file), *options],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    sidecar = read_sidecar(sidecar_dir)
    arrays = sidecar.arrays
    settings = [StyleSetting("value", str(s), value=v) for s, v in values.items()]
    sv = style_values_after(sidecar.manifest.light_styles, settings, seconds)
    expected = light_props(arrays, sv)
    props = expected.props
    r = len(props)
    trace = read_trace(trace_file)
    assert trace.count == r
    assert trace.prop.tolist() == list(range(r)) if trace.prop is not None else r == 0  # no prop records: no field
    np.testing.assert_array_equal(trace.positions, props.lighting_origin)
    np.testing.assert_array_equal(trace.leaf, expected.lookup.leaf, err_msg="leaf")
    np.testing.assert_array_equal(trace.lit, expected.lookup.lit, err_msg="lit")
    np.testing.assert_array_equal(trace.cube, expected.lookup.cube, err_msg="cube")
    assert trace.lighting is not None
    np.testing.assert_array_equal(trace.lighting.style_values[trace.lighting.style_set], np.tile(sv, (r, 1)))
    np.testing.assert_array_equal(trace.lighting.lights, expected.lighting.lights, err_msg="local lights")
    np.testing.assert_allclose(trace.lighting.lit_cube, expected.lighting.cube, rtol=CUBE_RTOL, atol=0, err_msg="lit")
    _compare_extra(extra_file.read_bytes(), arrays, sv)
    return r


def _compare_extra(data: bytes, arrays: SidecarArrays, sv: np.ndarray) -> None:
    props = static_props(arrays)
    r = len(props)
    table = np.frombuffer(data, "<f4", 256)
    np.testing.assert_array_equal(table, baked_color_table(), err_msg="the decode table")
    per_prop = np.dtype([("lights", "<i4", 4), ("cube", "<f4", 18), ("mask", "<u4", 2)])
    baked = np.frombuffer(data, per_prop, r, offset=256 * 4)
    expected = baked_prop_lighting(arrays, sv)
    np.testing.assert_array_equal(baked["lights"], expected.lights, err_msg="baked run-time lights")
    np.testing.assert_allclose(baked["cube"], expected.cube.reshape(r, 18), rtol=CUBE_RTOL, atol=0)
    mask = baked["mask"].astype(np.uint64)
    np.testing.assert_array_equal(mask[:, 0] | (mask[:, 1] << np.uint64(32)), expected.style_mask)
    colors = np.frombuffer(data, "<f4", offset=256 * 4 + r * per_prop.itemsize).reshape(-1, 3)
    want = []  # the LOD-0 rows of each baked prop, in mesh order
    for i in np.flatnonzero(props.baked):
        first, count = props.baked_meshes[i]
        for lod, start, n in arrays.bakedMeshes[first : first + count]:
            if lod == 0:
                want.append(decode_baked_colors(arrays.bakedColors[start : start + n]))
    np.testing.assert_array_equal(colors, np.concatenate(want) if want else np.zeros((0, 3), np.float32))


@pytest.mark.parametrize(("values", "seconds"), [({}, 0.0), ({32: 0.25}, 0.5), ({0: 0.5, 32: 0.0}, 1.25)])
def test_js_lights_every_prop_as_python_on_a_designed_sidecar(
    tmp_path: Path, values: dict[int, float], seconds: float
) -> None:
    props_sidecar(designed_map(tmp_path), None, tmp_path / "sc", compression="zstd")
    assert compare_with_python(tmp_path / "sc", tmp_path, values, seconds) == 6


def _real_props_maps() -> list[object]:
    maps = [*real_map_params()]
    if (SHARED_PROPS / "maps").is_dir():
        maps += [pytest.param(p, id=f"props-{p.stem}") for p in sorted((SHARED_PROPS / "maps").glob("*.bsp"))]
    return maps


@pytest.mark.parametrize("bsp", _real_props_maps())
def test_js_lights_every_prop_as_python_on_every_shared_map(bsp: Path | None, tmp_path: Path) -> None:
    require_real_maps()
    assert bsp is not None
    game_dir = SHARED_PROPS if bsp.is_relative_to(SHARED_PROPS) else None
    result = build(bsp, tmp_path / "sc", compression="zstd", game_dir=game_dir)
    count = result.files.manifest.counts.get("staticProps", 0)
    # A map without props is compared too: the client must read none either.
    assert compare_with_python(tmp_path / "sc", tmp_path, {}, 0.65) == count


PLACEMENT_JS = """
import { loadSidecar } from './src/node.js';
import { staticPropMatrix } from './src/three/props.js';
import * as THREE from 'three';
const sidecar = await loadSidecar(process.argv[1]);
const props = sidecar.staticProps;
const files = props.manifestInfo.modelFiles;
const out = [];
const m = new THREE.Matrix4();
for (let i = 0; i < props.count; i++) {
  const illum = files[props.model(i)].illumPosition;
  if (props.lightingOriginSource(i) !== 1 || illum === null) { out.push(null); continue; }
  const [x, y, z] = illum;
  const p = new THREE.Vector3(x, z, -y).applyMatrix4(staticPropMatrix(props, i, 1, m));  // model space, three axes
  out.push([p.x, -p.z, p.y]);  // back to Source
}
process.stdout.write(JSON.stringify(out));
"""


def test_the_three_helper_places_models_where_the_pipeline_put_their_illumposition(tmp_path: Path) -> None:
    # The client's model matrix (staticPropMatrix) carries each MDL's illumposition to the prop's lighting origin
    # as the pipeline computed it (AngleMatrix, scale, origin): the two agree on where the model stands.
    bsp = SHARED_PROPS / "maps" / "elc_servers.bsp"
    require_shared_props(bsp)
    build(bsp, tmp_path / "sc", game_dir=SHARED_PROPS)
    run = subprocess.run(  # from client/, where 'three' resolves
        [require_node(), "--input-type=module", "-e", PLACEMENT_JS, str(tmp_path / "sc")],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT / "client",
    )
    assert run.returncode == 0, run.stderr
    placed = json.loads(run.stdout)
    origins = static_props(read_sidecar(tmp_path / "sc").arrays).lighting_origin
    checked = [i for i, p in enumerate(placed) if p is not None]
    assert len(checked) == 27
    for i in checked:
        np.testing.assert_allclose(placed[i], origins[i], atol=1e-3, err_msg=f"prop {i}")
