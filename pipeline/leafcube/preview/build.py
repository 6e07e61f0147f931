"""Read a map and build (or write) its preview: the mesh and the GLB bytes.

:func:`preview` builds a :class:`~leafcube.preview.mesh.PreviewMesh` and its GLB bytes; :func:`write_preview`
writes them atomically. The lighting flavour is chosen as ``build`` chooses the sidecar's
(:func:`leafcube.bsp.world.read_world`), so a preview beside a sidecar shows the same VRAD pass.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from leafcube.bsp.ambient import Flavour
from leafcube.bsp.entities import parse_entities
from leafcube.bsp.faces import LIGHTING_LUMP, read_faces
from leafcube.bsp.lumps import BspFile
from leafcube.bsp.structs import LUMP_ENTITIES, lump_name
from leafcube.bsp.world import FlavourChoice, read_world
from leafcube.errors import LeafcubeError
from leafcube.preview.glb import Scale, glb_bytes
from leafcube.preview.mesh import PreviewMesh, brush_entities, build_mesh

__all__ = ["PreviewResult", "lighting_flavour", "preview", "write_preview"]


@dataclass(frozen=True)
class PreviewResult:
    mesh: PreviewMesh
    glb: bytes
    flavour: Flavour | None  # the lightmaps drawn; None: grey (no lightmaps)
    warnings: tuple[str, ...]


def lighting_flavour(bsp: BspFile, cube: Flavour | None, warnings: list[str]) -> Flavour | None:
    """The lightmaps to draw: the cube's flavour; when its lighting lump is empty (or the map is unlit)
    the other non-empty one (a warning when it differs from the cube's); None when both are empty."""
    present = [f for f in ("hdr", "ldr") if bsp.stored_length(LIGHTING_LUMP[f]) > 0]
    if cube in present:
        return cube
    if not present:
        return None
    other: Flavour = "hdr" if present[0] == "hdr" else "ldr"
    if cube is not None:
        warnings.append(
            f"{bsp.name}: {lump_name(LIGHTING_LUMP[cube])} is empty: drawing the {other.upper()} lightmaps "
            f"of {lump_name(LIGHTING_LUMP[other])} beside the {cube.upper()} cubes"
        )
    return other


def preview(
    bsp_path: str | os.PathLike[str],
    *,
    flavour: FlavourChoice = "auto",
    scale: Scale = "metres",
    entities: bool = False,
) -> PreviewResult:
    """The preview of the map at ``bsp_path``: its mesh and GLB bytes (nothing written). With ``entities``,
    the brush entities' faces too (every entity whose ``model`` is ``*k``, at its origin and angles)."""
    world = read_world(bsp_path, flavour)
    warnings = list(world.warnings)
    with BspFile(bsp_path) as bsp:
        side = lighting_flavour(bsp, world.flavour, warnings)
        faces = read_faces(bsp, side)
        placed = brush_entities(parse_entities(bsp.lump_bytes(LUMP_ENTITIES)), len(faces.models)) if entities else []
    warnings.extend(faces.warnings)
    mesh = build_mesh(faces, placed)
    warnings.extend(mesh.warnings)
    extras = {
        "map": world.file_name,
        "sha256": world.sha256,
        "flavour": faces.lighting_flavour,
        "colour": "linear light, c * 2^e / 255 of style 0's flat lightmap (1.0 about full light)",
        "brushFaces": mesh.brush_faces,
        "displacements": mesh.displacements,
        "brushEntities": mesh.entities,
    }
    return PreviewResult(mesh, glb_bytes(mesh, scale=scale, extras=extras), faces.lighting_flavour, tuple(warnings))


def _is_glb(path: Path) -> bool:
    with open(path, "rb") as stream:
        return stream.read(4) == b"glTF"


def write_preview(
    bsp_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    flavour: FlavourChoice = "auto",
    scale: Scale = "metres",
    entities: bool = False,
) -> PreviewResult:
    """Write the preview GLB at exactly ``out``, atomically. Refused (LeafcubeError, nothing written)
    when ``out`` is the map itself, a folder, or an existing file that is not a GLB (only a GLB,
    which a preview may have written, is replaced)."""
    from leafcube.sidecar.write import check_output_file, write_file_atomic

    if os.path.isfile(out) and os.path.exists(bsp_path) and os.path.samefile(out, bsp_path):
        raise LeafcubeError(f"preview: {out} is the map itself; give another -o")
    target = check_output_file(out, command="preview", kind="a GLB", ours=_is_glb)
    result = preview(bsp_path, flavour=flavour, scale=scale, entities=entities)
    write_file_atomic(target, lambda stream: stream.write(result.glb))
    return result
