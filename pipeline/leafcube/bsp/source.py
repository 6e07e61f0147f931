"""What identifies a source BSP: recorded in every sidecar's manifest as ``source``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from leafcube.fields import integer, sha256_hex, string


@dataclass(frozen=True)
class SourceBsp:
    """The BSP a sidecar was built from: name, size and sha256 of the file, version, revision, lump order."""

    file_name: str
    byte_length: int
    sha256: str
    bsp_version: int
    map_revision: int
    lump_order: str
    byte_order: str

    @classmethod
    def from_dict(cls, data: Any, path: str = "manifest.source") -> SourceBsp:
        return cls(
            file_name=string(data, "fileName", path),
            byte_length=integer(data, "byteLength", path),
            sha256=sha256_hex(data, "sha256", path),
            bsp_version=integer(data, "bspVersion", path),
            map_revision=integer(data, "mapRevision", path, minimum=-(2**31)),
            lump_order=string(data, "lumpOrder", path, ("standard", "l4d2")),
            byte_order=string(data, "byteOrder", path, ("little", "big")),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "fileName": self.file_name,
            "byteLength": self.byte_length,
            "sha256": self.sha256,
            "bspVersion": self.bsp_version,
            "mapRevision": self.map_revision,
            "lumpOrder": self.lump_order,
            "byteOrder": self.byte_order,
        }
