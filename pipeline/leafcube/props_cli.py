"""``leafcube props``: every static prop of a sidecar and its lighting at its lighting origin (the Python
reference of the client's ``StaticPropLighting``). Registered by :mod:`leafcube.cli`, which prints the
one-line errors and sets the exit codes; this module only builds the parser and runs the command.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np

from leafcube.cli import EXIT_OK, _add_style_options, _json_list, _lookup_columns, _sidecar_argument, _style_settings
from leafcube.cli import _time_argument as time_argument
from leafcube.errors import LeafcubeError, SidecarError

if TYPE_CHECKING:  # the reference is imported by the command alone: every other command starts without it
    from leafcube.reference.props import PropLighting

DESCRIPTION = (
    "Every static prop of a format 1.2 sidecar, and its lighting at its lighting origin exactly as "
    "`leafcube lookup` gives it at that point (same bits, same --time/--style/--on/--off). OUT (-o): an .npz of "
    "origin (N, 3) float32 Source units, angles (N, 3) float32 pitch, yaw, roll in degrees, scale (N,) float32, "
    "fades (N, 2) float32 fadeMinDist, fadeMaxDist, model (N,) int32 (index into models, (M,) str: the map's "
    "model dictionary as stored), skin (N,) int32, flags (N,) uint32 (STATIC_PROP_* as stored: 0x2 use "
    "lighting origin, 0x40 no per-vertex lighting, ...), lightingOrigin (N, 3) float64 (the point looked up), "
    "lightingOriginSource (N,) int8: 0 the stored lightingOrigin (flag 0x2, an info_lighting), 1 the MDL's "
    "illumposition through the prop's angles, origin and scale, 2 the fallback (no MDL found: see README, "
    "Static props); baked (N,) bool (VRAD's per-vertex colours are in the sidecar); and at the lighting origin "
    "leaf (N,) int32, lit (N,) bool, solid (N,) bool, cube (N, 6, 3) float32, lights (N, 4) int32, scores "
    "(N, 4) float64 and litCube (N, 6, 3) float32, as `leafcube lookup` names them. --json: one JSON document "
    'on stdout, one prop a line: {"count", "lighting", "time", "styleValues", "models", "props": [{"prop", '
    '"model", "skin", "flags", "origin", "angles", "scale", "fades", "lightingOrigin", "lightingOriginSource", '
    '"baked", "leaf", "lit", "solid", "cube", "lights", "scores", "litCube"}]}. Give -o and/or --json.'
)
EPILOG = (
    "A baked prop's cube and lights are given as for any prop; at run time the engine lights it with its "
    "vertex colours plus its styled lights alone [inferred] (client: StaticPropLighting.bakedLighting). "
    "Light styles as in `leafcube lookup`: --style, --on and --off apply in command-line order at time 0, then "
    "the styles advance to --time. OUT is written atomically at exactly OUT; an existing file there is "
    "replaced only when it is an earlier props .npz (anything else is refused, exit 2)."
)


def add_props_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``props`` subcommand's parser (its handler: :func:`cmd_props`)."""
    p = sub.add_parser(
        "props",
        help="every static prop of a sidecar and its lighting at its lighting origin",
        description=DESCRIPTION,
        epilog=EPILOG,
    )
    p.add_argument("sidecar", type=Path, help="a format 1.2 sidecar folder (leafcube build MAP.bsp -o DIR)")
    p.add_argument(
        "-o", "--output", type=Path, default=None, metavar="OUT", help="the .npz, written at exactly OUT, atomically"
    )
    p.add_argument("--json", action="store_true", help="print the props as one JSON document on stdout")
    _add_style_options(p)
    p._negative_number_matcher = re.compile(r"^-[0-9.]")  # "--time -1": a value (refused), as in lookup


def cmd_props(args: argparse.Namespace) -> int:
    """Run ``leafcube props``; LeafcubeErrors propagate to the CLI (one line, exit 2)."""
    from leafcube.reference.lighting import style_values_after
    from leafcube.reference.props import LIGHTING_ORIGIN_NAMES, light_props
    from leafcube.sidecar.read import read_sidecar
    from leafcube.sidecar.write import check_output_file, npz_holding, write_file_atomic

    seconds = time_argument(args.time)  # what the command line alone decides first, as lookup does
    settings = _style_settings(args)
    if args.output is None and not args.json:
        raise LeafcubeError("props: nothing to write: give -o OUT (an .npz file) and/or --json (to stdout)")
    if args.output is not None:  # an earlier props .npz is replaced, nothing else
        ours = npz_holding(("lightingOrigin", "lightingOriginSource"))
        check_output_file(args.output, command="props", kind="a props .npz", ours=ours)
    sidecar = read_sidecar(_sidecar_argument(args.sidecar, "props"))
    manifest = sidecar.manifest
    if "propInfo" not in manifest.arrays:
        raise LeafcubeError(
            f"{args.sidecar}: sidecar format {manifest.format_version} has no static props (format 1.2 adds them): "
            "build it again with this leafcube"
        )
    values = style_values_after(manifest.light_styles, settings, seconds)  # unknown targetnames: refused
    result = light_props(sidecar.arrays, values)
    models = list(manifest.static_props.models)
    beyond = np.flatnonzero((result.props.model < 0) | (result.props.model >= len(models)))
    if beyond.size:
        i = int(beyond[0])
        raise SidecarError(
            f"{args.sidecar}: propInfo[{i}, 0]: expected a model index into staticProps.models (0..{len(models) - 1}), "
            f"found {int(result.props.model[i])}"
        )
    out = props_arrays(result, models)
    where = []
    if args.output is not None:  # the file first: a failure to write it prints nothing
        write_file_atomic(args.output, lambda stream: np.savez(stream, **out))  # type: ignore[arg-type]
        where.append(str(args.output))
    if args.json:
        write_props_json(sys.stdout, result, models, values, seconds)
        sys.stdout.flush()
        where.append("stdout (JSON)")
    p = result.props
    sources = np.bincount(p.lighting_origin_source.astype(np.int64), minlength=len(LIGHTING_ORIGIN_NAMES))
    told = ", ".join(f"{int(n):,} {name}" for n, name in zip(sources, LIGHTING_ORIGIN_NAMES, strict=False))
    reason = manifest.static_props.reason
    summary = (
        f"{len(p):,} props ({told} lighting origins; {int(p.baked.sum()):,} baked): "
        f"{int(result.lookup.lit.sum()):,} lit, {int((result.lighting.lights >= 0).sum()):,} local lights"
        + (f" ({reason})" if not len(p) and reason else "")
        + f", -> {' and '.join(where)}"
    )
    print(summary, file=sys.stderr)
    return EXIT_OK


def props_arrays(result: PropLighting, models: list[str]) -> dict[str, np.ndarray]:
    """The .npz's arrays (see the command's description), by key."""
    p, base, lit = result.props, result.lookup, result.lighting
    return {
        "origin": np.asarray(p.origin, dtype=np.float32),
        "angles": np.asarray(p.angles, dtype=np.float32),
        "scale": np.asarray(p.scale, dtype=np.float32),
        "fades": np.asarray(p.fades, dtype=np.float32),
        "model": np.asarray(p.model, dtype=np.int32),
        "models": np.array(models, dtype=str),
        "skin": np.asarray(p.skin, dtype=np.int32),
        "flags": np.asarray(p.flags, dtype=np.uint32),
        "lightingOrigin": np.asarray(p.lighting_origin, dtype=np.float64),
        "lightingOriginSource": np.asarray(p.lighting_origin_source, dtype=np.int8),
        "baked": np.asarray(p.baked, dtype=bool),
        "leaf": base.leaf.astype(np.int32),
        "lit": base.lit,
        "solid": np.asarray(base.solid, dtype=bool),
        "cube": base.cube.astype(np.float32),
        "lights": lit.lights,
        "scores": lit.scores,
        "litCube": lit.cube,
    }


def write_props_json(
    stream: TextIO, result: PropLighting, models: list[str], values: np.ndarray, seconds: float
) -> None:
    """The --json document, one prop a line; the lookup fields are ``leafcube lookup --json``'s."""
    p = result.props
    n = len(p)
    head: dict[str, Any] = {
        "count": n,
        "lighting": True,
        "time": seconds,
        "styleValues": _json_list(values),
        "models": models,
    }
    stream.write(json.dumps(head, allow_nan=False, ensure_ascii=False)[:-1] + ', "props": [')
    looked_up = _lookup_columns(p.lighting_origin, result.lookup, result.lighting)
    looked_up.pop("position")  # it is lightingOrigin
    columns: dict[str, list[Any]] = {
        "prop": list(range(n)),
        "model": p.model.astype(np.int64).tolist(),
        "skin": p.skin.astype(np.int64).tolist(),
        "flags": p.flags.astype(np.int64).tolist(),
        "origin": _json_list(p.origin.astype(np.float64)),
        "angles": _json_list(p.angles.astype(np.float64)),
        "scale": _json_list(p.scale.astype(np.float64)),
        "fades": _json_list(p.fades.astype(np.float64)),
        "lightingOrigin": _json_list(p.lighting_origin),
        "lightingOriginSource": p.lighting_origin_source.astype(np.int64).tolist(),
        "baked": p.baked.tolist(),
        **looked_up,
    }
    names = list(columns)
    encode = json.JSONEncoder(allow_nan=False, ensure_ascii=False).encode
    for i, row in enumerate(zip(*columns.values(), strict=True)):
        stream.write(("\n" if i == 0 else ",\n") + encode(dict(zip(names, row, strict=True))))
    stream.write("\n]}\n" if n else "]}\n")
