"""Summaries of a BSP or a sidecar for people (``leafcube inspect``) and machines (``--json``)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from leafcube.bsp.lumps import BspFile
from leafcube.bsp.staticprops import read_static_props
from leafcube.bsp.structs import HEADER_SIZE, LUMP_NAMES
from leafcube.bsp.world import World, read_world
from leafcube.errors import BspFormatError
from leafcube.reference.lookup import solid_leaves
from leafcube.sidecar import MANIFEST_NAME
from leafcube.sidecar.flatten import describe, flatten
from leafcube.sidecar.manifest import LIGHTING_ORIGIN_SOURCES
from leafcube.sidecar.read import Sidecar, read_sidecar

LIGHT_TYPE_NAMES = ("surface", "point", "spot", "skylight", "quakelight", "skyambient")
MODELS_LISTED = 8  # model lines in the human summary of a sidecar (--json lists every model)


def inspect_bsp(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Version, lump order, lumps used, counts, flavours present and chosen, and sizes of a BSP."""
    world = read_world(path)
    arrays, warnings = flatten(world)
    with BspFile(path) as bsp:
        lumps = {
            LUMP_NAMES[i]: {
                "index": i,
                "storedBytes": bsp.entry(i).length,
                "compressed": bsp.entry(i).compressed,
                "version": bsp.entry(i).version,
            }
            for i in world.lumps_used
        }
        sized = {
            LUMP_NAMES[i]: {"index": i, "storedBytes": bsp.entry(i).length, "compressed": bsp.entry(i).compressed}
            for i in world.lumps_sized
        }
        props = _static_prop_summary(bsp)
    return {
        "kind": "bsp",
        "file": world.file_name,
        "byteLength": world.byte_length,
        "bspVersion": world.header.version,
        "mapRevision": world.header.map_revision,
        "lumpOrder": world.header.lump_order,
        "byteOrder": world.header.byte_order,
        "leafLumpVersion": world.leaf_lump_version,
        "lumpsUsed": lumps,  # the lumps read: bytesRead is the header and these
        "lumpsSized": sized,  # lumps whose size alone was looked at (not read)
        "bytesRead": world.bytes_read,
        "counts": {
            "planes": len(world.planes),
            "nodes": len(world.nodes),
            "leafs": len(world.leaf_bounds),
            "worldNodes": len(arrays.nodes),
            "worldPlanes": len(arrays.planes),
        },
        "solidLeafs": int(np.count_nonzero(solid_leaves(arrays))),  # leafContents & CONTENTS_SOLID
        "flavours": {
            name: {
                "layout": side.layout,
                "samples": len(side.samples),
                "placeholder": side.placeholder,
                "allZero": side.all_zero,
                "lightmaps": world.lightmaps[name],
            }
            for name, side in sorted(world.sides.items())
        },
        "autoFlavour": world.flavour,
        "worldLights": _light_summary(world),
        "staticProps": props,  # read apart from the world: not in bytesRead
        "warnings": list(world.warnings + warnings),
    }


def _static_prop_summary(bsp: BspFile) -> dict[str, Any]:
    """Count, sprp version and record size, model and leaf counts of the static props, or why none were read.

    A game lump that cannot be read is reported here (``reason``), not raised: the world still inspects.
    """
    before = bsp.bytes_read
    try:
        sp = read_static_props(bsp)
    except BspFormatError as exc:
        return {
            "count": 0,
            "version": None,
            "recordSize": None,
            "models": 0,
            "leaves": 0,
            "compressed": False,
            "reason": f"not read: {exc}",
            "warnings": [],
            "bytesRead": bsp.bytes_read - before,
        }
    return {
        "count": len(sp.props),
        "version": sp.version,
        "recordSize": sp.record_size,
        "models": len(sp.models),
        "leaves": len(sp.leaves),
        "compressed": sp.compressed,
        "reason": sp.reason,
        "warnings": list(sp.warnings),
        "bytesRead": bsp.bytes_read - before,  # lump 35's directory and the sprp lump
    }


def _light_summary(world: World) -> dict[str, Any]:
    """Counts by type of the chosen world-light lump, the clusters and the styles in use."""
    kinds = np.bincount(world.lights["type"].clip(0, len(LIGHT_TYPE_NAMES) - 1), minlength=len(LIGHT_TYPE_NAMES))
    return {
        "flavour": world.lights_flavour,
        "lumpVersion": world.lights_lump_version,
        "byType": {name: int(n) for name, n in zip(LIGHT_TYPE_NAMES, kinds, strict=True) if n},
        "clusters": world.visibility.num_clusters if world.visibility is not None else None,
        "styles": [entry.to_dict() for entry in describe(world).light_styles],
    }


def inspect_sidecar(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Source, flavour, counts, sizes and compression ratio of a sidecar directory."""
    sidecar = read_sidecar(path)
    m = sidecar.manifest
    return {
        "kind": "sidecar",
        "path": str(path),
        "formatVersion": m.format_version,
        "generator": m.generator,
        "source": m.source.to_dict(),
        "lighting": m.lighting.to_dict(),
        "counts": dict(m.counts),
        "solidLeafs": int(np.count_nonzero(solid_leaves(sidecar.arrays))),  # 0 before format 1.2
        "compression": m.buffer.compression,
        "bufferBytes": m.buffer.byte_length,
        "storedBytes": m.buffer.stored_byte_length,
        "compressionRatio": round(m.buffer.byte_length / max(1, m.buffer.stored_byte_length), 3),
        "fractionOfBsp": round(m.buffer.stored_byte_length / max(1, m.source.byte_length), 5),
        "manifestSha256": sidecar.manifest_sha256,
        "arrays": {
            name: {"dtype": a.dtype, "shape": list(a.shape), "bytes": a.byte_length} for name, a in m.arrays.items()
        },
        "worldLights": m.world_lights.to_dict() if m.world_lights is not None else None,
        "lightStyles": [entry.to_dict() for entry in m.light_styles],
        "staticProps": _sidecar_prop_summary(sidecar),
    }


def _sidecar_prop_summary(sidecar: Sidecar) -> dict[str, Any]:
    """A sidecar's static props: count, the sprp lump read, each model with its prop count and where its
    MDL was found, the lighting-origin sources, the baked lighting, the entities lit at an info_lighting
    and why there are none (``reason``). Before format 1.2 every count is 0 and ``reason`` says so."""
    sp = sidecar.manifest.static_props
    info = sidecar.arrays.propInfo
    uses = np.bincount(info[:, 0], minlength=len(sp.models)) if len(info) else np.zeros(len(sp.models), np.int64)
    baked = sp.baked
    return {
        "count": len(info),
        "lumpVersion": sp.lump_version,
        "recordSize": sp.record_size,
        "compressed": sp.compressed,
        "reason": sp.reason,
        "models": [
            {"path": path, "props": int(n), "foundIn": f.found_in, "problem": f.problem}
            for path, n, f in zip(sp.models, uses.tolist(), sp.model_files, strict=True)
        ],
        "lightingOriginSources": dict(zip(LIGHTING_ORIGIN_SOURCES, sp.origin_sources, strict=True)),
        "baked": {
            "flavour": baked.flavour,
            "props": baked.props,
            "meshes": len(sidecar.arrays.bakedMeshes),
            "vertices": len(sidecar.arrays.bakedColors),
            "refused": len(baked.refused),
            "missing": len(baked.missing),
            "reason": baked.reason,
        },
        "entityLightingOrigins": len(sidecar.manifest.lighting_origins),
    }


def inspect_path(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Inspect a sidecar directory or a BSP file, whichever ``path`` is."""
    p = Path(path)
    if p.is_dir() or p.name == MANIFEST_NAME:
        return inspect_sidecar(p if p.is_dir() else p.parent)
    return inspect_bsp(p)


def format_summary(info: dict[str, Any]) -> str:
    """The human-readable form of :func:`inspect_path`'s result."""
    lines: list[str] = []
    if info["kind"] == "bsp":
        lines.append(
            f"{info['file']}: VBSP v{info['bspVersion']} ({info['lumpOrder']} lump order, {info['byteOrder']}-endian), "
            f"map revision {info['mapRevision']}, {info['byteLength']:,} bytes"
        )
        c = info["counts"]
        lines.append(
            f"  {c['planes']:,} planes, {c['nodes']:,} nodes, {c['leafs']:,} leafs "
            f"({info['solidLeafs']:,} solid; leaf lump v{info['leafLumpVersion']}); "
            f"world tree: {c['worldNodes']:,} nodes, {c['worldPlanes']:,} planes"
        )
        for name, f in info["flavours"].items():
            kind = ", placeholder" if f["placeholder"] else ", all zero (computed black)" if f["allZero"] else ""
            lines.append(
                f"  {name.upper()}: {f['layout']} layout, {f['samples']:,} samples{kind}, "
                f"lightmaps {'yes' if f['lightmaps'] else 'no'}"
            )
        if not info["flavours"]:
            lines.append("  no ambient lighting (VRAD did not run)")
        lines.append(f"  auto flavour: {info['autoFlavour'] or 'none (unlit)'}")
        wl = info["worldLights"]
        if wl["flavour"] is None:
            lines.append("  world lights: none")
        else:
            kinds = ", ".join(f"{n:,} {name}" for name, n in wl["byType"].items())
            vis = f"{wl['clusters']:,} clusters" if wl["clusters"] is not None else "no vis data"
            lines.append(f"  world lights ({wl['flavour'].upper()}, record v{wl['lumpVersion']}): {kinds}; {vis}")
            lines.extend(_style_lines(wl["styles"]))
        lines.append(_static_prop_line(info["staticProps"]))
        lines.append(
            f"  lumps read ({info['bytesRead']:,} of {info['byteLength']:,} bytes: the "
            f"{HEADER_SIZE:,}-byte header and these):"
        )
        for name, lump in info["lumpsUsed"].items():
            lines.append(
                f"    {lump['index']:>2} {name:<26} {lump['storedBytes']:>10,} bytes"
                f"{'  LZMA' if lump['compressed'] else ''}"
            )
        if info["lumpsSized"]:
            sized = ", ".join(
                f"{lump['index']} {name} {lump['storedBytes']:,} bytes" for name, lump in info["lumpsSized"].items()
            )
            lines.append(f"  lumps sized, not read (whether VRAD computed each side): {sized}")
    else:
        src, light, c = info["source"], info["lighting"], info["counts"]
        lines.append(f"{info['path']}: leafcube sidecar {info['formatVersion']} ({info['generator']})")
        lines.append(
            f"  from {src['fileName']} (v{src['bspVersion']}, revision {src['mapRevision']}, "
            f"sha256 {src['sha256'][:12]}...)"
        )
        lines.append(
            f"  flavour: {light['flavour'] or 'none (unlit)'}"
            f"{' from ' + light['layout'] + ' layout' if light['layout'] else ''}"
            f"{' (placeholder)' if light['placeholder'] else ''}; "
            f"present: {', '.join(light['flavoursPresent']) or 'none'}"
        )
        solid = f" ({info['solidLeafs']:,} solid)" if "leafContents" in info["arrays"] else " (contents not stored)"
        lines.append(
            f"  {c['planes']:,} planes, {c['nodes']:,} nodes, {c['leafs']:,} leafs{solid}, {c['samples']:,} samples"
        )
        if "lights" in c:
            wl = info["worldLights"]
            origin = f" ({wl['flavour'].upper()})" if wl["flavour"] else ""
            lines.append(
                f"  {c['lights']:,} world lights{origin}, {c['clusters']:,} clusters, "
                f"{c['visibleLights']:,} visible-light entries"
            )
            lines.extend(_style_lines(info["lightStyles"]))
        lines.extend(_sidecar_prop_lines(info["staticProps"]))
        lines.append(
            f"  buffer {info['bufferBytes']:,} bytes, stored {info['storedBytes']:,} ({info['compression']}, "
            f"ratio {info['compressionRatio']}), {100 * info['fractionOfBsp']:.2f}% of the BSP"
        )
    for warning in info.get("warnings", []):
        lines.append(f"  warning: {warning}")
    return "\n".join(lines)


def _static_prop_line(sp: dict[str, Any]) -> str:
    if sp["reason"] is not None:
        where = f" (sprp v{sp['version']})" if sp["version"] is not None else ""
        return f"  static props{where}: none read: {sp['reason']}"
    size = f", {sp['recordSize']}-byte records" if sp["recordSize"] is not None else ""
    lzma = ", LZMA" if sp["compressed"] else ""
    line = (
        f"  static props: {sp['count']:,} (sprp v{sp['version']}{size}{lzma}), "
        f"{sp['models']:,} models, {sp['leaves']:,} leaf entries"
    )
    return line + "".join(f"; warning: {w}" for w in sp["warnings"])


def _sidecar_prop_lines(sp: dict[str, Any]) -> list[str]:
    """The human lines of :func:`_sidecar_prop_summary`."""
    entities = (
        f"; {sp['entityLightingOrigins']:,} entities with a lightingorigin" if sp["entityLightingOrigins"] else ""
    )
    if sp["reason"] is not None:
        return [f"  static props: none: {sp['reason']}{entities}"]
    lump = f"sprp v{sp['lumpVersion']}, {sp['recordSize']}-byte records{', LZMA' if sp['compressed'] else ''}"
    if sp["recordSize"] is None:
        lump = f"sprp v{sp['lumpVersion']}"
    sources = ", ".join(f"{n:,} {name}" for name, n in sp["lightingOriginSources"].items())
    b = sp["baked"]
    if b["props"]:
        extra = "".join(
            f", {b[key]:,} {key}" for key in ("refused", "missing") if b[key]
        )  # files not used, props without one
        baked = f"{b['props']:,} baked ({b['flavour']}: {b['meshes']:,} meshes, {b['vertices']:,} vertices{extra})"
    else:
        baked = f"none baked ({b['reason']})"
    lines = [
        f"  static props: {sp['count']:,} ({lump}), {len(sp['models']):,} model{'' if len(sp['models']) == 1 else 's'}"
        f"{entities}",
        f"    lighting origins: {sources}",
        f"    {baked}",
    ]
    for model in sp["models"][:MODELS_LISTED]:
        where = model["foundIn"] or "MDL " + (model["problem"] or "not read")  # "not found in ...", "refused: ..."
        problem = f": {model['problem']}" if model["problem"] and model["foundIn"] else ""
        lines.append(f"    {model['props']:>5,} x {model['path']} ({where}{problem})")
    if len(sp["models"]) > MODELS_LISTED:
        lines.append(f"    ... and {len(sp['models']) - MODELS_LISTED:,} more models (--json lists them)")
    return lines


def _style_lines(styles: list[dict[str, Any]]) -> list[str]:
    return [
        f"    style {e['style']}: {e['pattern'][:24]}{'...' if len(e['pattern']) > 24 else ''}"
        f"{'' if e['startsOn'] else ' (starts off)'}{' ' + ', '.join(e['targetnames']) if e['targetnames'] else ''}"
        for e in styles
    ]
