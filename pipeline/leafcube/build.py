"""One map from BSP to sidecar: read, flatten, encode, and write or compare."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from leafcube.bsp.lumps import BspFile
from leafcube.bsp.world import FlavourChoice, World, read_world_from
from leafcube.errors import FlavourError, LeafcubeError
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import describe, flatten
from leafcube.sidecar.props import SolidTree, flatten_props
from leafcube.sidecar.write import (
    DEFAULT_ZSTD_LEVEL,
    SidecarFiles,
    check_output_folder,
    compare_sidecar,
    encode_sidecar,
    recorded_options,
    write_sidecar,
)


@dataclass(frozen=True)
class BuildResult:
    """What a build made (``files``) from what (``world``), and what it warned about."""

    world: World
    arrays: SidecarArrays
    files: SidecarFiles
    warnings: tuple[str, ...]


def build_in_memory(
    bsp_path: str | os.PathLike[str],
    *,
    flavour: FlavourChoice = "auto",
    compression: str = "none",
    zstd_level: int = DEFAULT_ZSTD_LEVEL,
    game_dir: str | os.PathLike[str] | None = None,
) -> BuildResult:
    """Everything a build writes, as bytes; nothing touches the disk but reading the BSP (and, for the
    static props, the model files in its pakfile and under ``game_dir``, a game folder: ``models/...``)."""
    if game_dir is not None and not os.path.isdir(game_dir):
        raise LeafcubeError(f"game folder {os.fspath(game_dir)!r}: expected a folder (holding models/...), found none")
    with BspFile(bsp_path) as bsp:  # opened once: the world, then the props and their model files (the pakfile)
        world = read_world_from(bsp, flavour)
        arrays, flatten_warnings = flatten(world)
        props = flatten_props(bsp, game_dir=game_dir, flavour=world.flavour, tree=SolidTree.of(arrays))
    arrays = arrays.replace(**props.arrays)  # = flatten(world, props), and flatten stays patchable with one argument
    files = encode_sidecar(arrays, describe(world, props), compression=compression, zstd_level=zstd_level)
    return BuildResult(world, arrays, files, world.warnings + flatten_warnings + props.warnings)


def build(
    bsp_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    flavour: FlavourChoice = "auto",
    compression: str = "none",
    zstd_level: int = DEFAULT_ZSTD_LEVEL,
    game_dir: str | os.PathLike[str] | None = None,
) -> BuildResult:
    """Build the sidecar of ``bsp_path`` into the folder ``out_dir`` (atomically); ``game_dir`` as
    :func:`build_in_memory`.

    ``out_dir`` must be absent, an empty folder or a leafcube sidecar (it is replaced): anything else
    raises :class:`~leafcube.errors.SidecarError` before the BSP is read, and nothing is touched.
    """
    check_output_folder(out_dir)
    result = build_in_memory(
        bsp_path, flavour=flavour, compression=compression, zstd_level=zstd_level, game_dir=game_dir
    )
    write_sidecar(result.files, out_dir)
    return result


@dataclass(frozen=True)
class CheckOptions:
    """The options a ``check`` compared with, and whether each came from the existing sidecar."""

    flavour: FlavourChoice
    compression: str
    zstd_level: int | None  # None: any level (the level is not recorded)
    recorded: tuple[str, ...]  # the option names taken from the existing sidecar's manifest


def check(
    bsp_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    flavour: FlavourChoice | None = None,
    compression: str | None = None,
    zstd_level: int | None = None,
    game_dir: str | os.PathLike[str] | None = None,
) -> tuple[BuildResult, list[str]]:
    """Compare ``out_dir`` with a fresh build without writing: the differences, empty when the same.

    An option left None is the one the existing sidecar records (its manifest's lighting flavour and
    buffer compression; auto and none when it has none). The zstd level is not recorded: unless
    given, a zstd sidecar matches when its buffer decodes to the fresh build's and its manifest is
    the fresh one but for the stored size and sha256 (:func:`compare_sidecar`'s ``any_zstd_level``).
    ``game_dir`` is not recorded: give the one the sidecar was built with (its props depend on it).
    """
    result, problems, _ = check_with_options(
        bsp_path, out_dir, flavour=flavour, compression=compression, zstd_level=zstd_level, game_dir=game_dir
    )
    return result, problems


def check_with_options(
    bsp_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    flavour: FlavourChoice | None = None,
    compression: str | None = None,
    zstd_level: int | None = None,
    game_dir: str | os.PathLike[str] | None = None,
) -> tuple[BuildResult, list[str], CheckOptions]:
    """:func:`check`, also saying which options the fresh build was made with."""
    rec_flavour, rec_compression = recorded_options(out_dir)
    recorded = []
    if flavour is None:
        flavour = "hdr" if rec_flavour == "hdr" else "ldr" if rec_flavour == "ldr" else "auto"
        if rec_flavour is not None:
            recorded.append("flavour")
    if compression is None:
        compression = rec_compression or "none"
        if rec_compression is not None:
            recorded.append("compression")
    options = CheckOptions(flavour, compression, zstd_level, tuple(recorded))
    level = zstd_level if zstd_level is not None else DEFAULT_ZSTD_LEVEL
    problems: list[str] = []
    try:
        result = build_in_memory(
            bsp_path, flavour=flavour, compression=compression, zstd_level=level, game_dir=game_dir
        )
    except FlavourError as exc:
        if "flavour" not in recorded:
            raise
        # The sidecar holds a side this BSP no longer has: stale, whatever a fresh auto build gives.
        problems.append(f"{out_dir}: built from the {flavour.upper()} side, which the BSP no longer has ({exc})")
        result = build_in_memory(bsp_path, compression=compression, zstd_level=level, game_dir=game_dir)
    problems += compare_sidecar(result.files, Path(out_dir), any_zstd_level=zstd_level is None)
    return result, problems, options
