"""One map from BSP to sidecar: read, flatten, encode, and write or compare."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from leafcube.bsp.world import FlavourChoice, World, read_world
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.sidecar.flatten import describe, flatten
from leafcube.sidecar.write import (
    DEFAULT_ZSTD_LEVEL,
    SidecarFiles,
    compare_sidecar,
    encode_sidecar,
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
) -> BuildResult:
    """Everything a build writes, as bytes; nothing touches the disk but reading the BSP."""
    world = read_world(bsp_path, flavour)
    arrays, flatten_warnings = flatten(world)
    files = encode_sidecar(arrays, describe(world), compression=compression, zstd_level=zstd_level)
    return BuildResult(world, arrays, files, world.warnings + flatten_warnings)


def build(
    bsp_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    flavour: FlavourChoice = "auto",
    compression: str = "none",
    zstd_level: int = DEFAULT_ZSTD_LEVEL,
) -> BuildResult:
    """Build the sidecar of ``bsp_path`` into the folder ``out_dir`` (atomically)."""
    result = build_in_memory(bsp_path, flavour=flavour, compression=compression, zstd_level=zstd_level)
    write_sidecar(result.files, out_dir)
    return result


def check(
    bsp_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    flavour: FlavourChoice = "auto",
    compression: str = "none",
    zstd_level: int = DEFAULT_ZSTD_LEVEL,
) -> tuple[BuildResult, list[str]]:
    """Compare ``out_dir`` with a fresh build without writing: the differences, empty when identical."""
    result = build_in_memory(bsp_path, flavour=flavour, compression=compression, zstd_level=zstd_level)
    return result, compare_sidecar(result.files, Path(out_dir))
