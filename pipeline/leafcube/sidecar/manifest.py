"""The sidecar manifest (``manifest.json``) as frozen metadata classes.

Each class has ``from_dict`` and ``to_dict``; ``from_dict`` parses one field at a time so that an
error names the field (``manifest.arrays.nodes.byteOffset: expected ...``). The format name and
version are checked before anything else.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Final

from leafcube.bsp.lightstyles import LightStyle
from leafcube.bsp.source import SourceBsp
from leafcube.errors import SidecarError
from leafcube.fields import boolean, field, integer, sha256_hex, string
from leafcube.sidecar import FORMAT_NAME, FORMAT_VERSION

FORMAT_MAJOR: Final = int(FORMAT_VERSION.split(".")[0])
CUBE_FACE_ORDER: Final = ("+x", "-x", "+y", "-y", "+z", "-z")
DTYPES: Final = ("float32", "int32", "int16", "uint16", "uint8", "int8")
COMPRESSIONS: Final = ("none", "zstd")
BASE_COUNTS: Final = ("planes", "nodes", "leafs", "samples")
LIGHT_COUNTS: Final = ("lights", "clusters", "visibleLights")  # format 1.1


def check_format_version(data: Any, path: str = "manifest") -> str:
    """Check ``format`` and ``formatVersion`` first; a different major version is refused."""
    name = string(data, "format", path)
    if name != FORMAT_NAME:
        raise SidecarError(f"{path}.format: expected {FORMAT_NAME!r}, found {name!r}")
    version = string(data, "formatVersion", path)
    major, dot, minor = version.partition(".")
    if not (dot and major.isdigit() and minor.isdigit()):
        raise SidecarError(f'{path}.formatVersion: expected "major.minor", found {version!r}')
    if int(major) != FORMAT_MAJOR:
        raise SidecarError(f"{path}.formatVersion: this reader reads {FORMAT_MAJOR}.x, found {version!r}")
    return version


@dataclass(frozen=True)
class Lighting:
    """Which ambient flavour was built, from which layout; ``flavour`` None means unlit."""

    flavour: str | None
    has_ambient: bool
    layout: str | None
    placeholder: bool
    flavours_present: tuple[str, ...]

    @classmethod
    def from_dict(cls, data: Any, path: str = "manifest.lighting") -> Lighting:
        flavour = field(data, "flavour", path)
        if flavour not in ("hdr", "ldr", None):
            raise SidecarError(f'{path}.flavour: expected "hdr", "ldr" or null, found {flavour!r}')
        layout = field(data, "layout", path)
        if layout not in ("inline", "per-leaf", "indexed", None):
            raise SidecarError(f'{path}.layout: expected "inline", "per-leaf", "indexed" or null, found {layout!r}')
        present = field(data, "flavoursPresent", path)
        if not isinstance(present, list) or any(p not in ("hdr", "ldr") for p in present):
            raise SidecarError(f'{path}.flavoursPresent: expected a list of "hdr"/"ldr", found {present!r}')
        return cls(
            flavour, boolean(data, "hasAmbient", path), layout, boolean(data, "placeholder", path), tuple(present)
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "flavour": self.flavour,
            "hasAmbient": self.has_ambient,
            "layout": self.layout,
            "placeholder": self.placeholder,
            "flavoursPresent": list(self.flavours_present),
        }


def minor_version(version: str) -> int:
    """The minor number of a checked ``"major.minor"`` version."""
    return int(version.partition(".")[2])


@dataclass(frozen=True)
class WorldLights:
    """Where the lights came from (format 1.1): the world-light lump's flavour (None: no lights) and
    record version, whether the map has vis data, and how many skyambient/quakelight records were
    dropped."""

    flavour: str | None
    lump_version: int | None
    visibility: bool
    dropped: int

    @classmethod
    def from_dict(cls, data: Any, path: str = "manifest.worldLights") -> WorldLights:
        flavour = field(data, "flavour", path)
        if flavour not in ("hdr", "ldr", None):
            raise SidecarError(f'{path}.flavour: expected "hdr", "ldr" or null, found {flavour!r}')
        lump_version = field(data, "lumpVersion", path)
        if lump_version not in (0, 1, None) or isinstance(lump_version, bool):
            raise SidecarError(f"{path}.lumpVersion: expected 0, 1 or null, found {lump_version!r}")
        return cls(flavour, lump_version, boolean(data, "visibility", path), integer(data, "dropped", path))

    def to_dict(self) -> dict[str, Any]:
        return {
            "flavour": self.flavour,
            "lumpVersion": self.lump_version,
            "visibility": self.visibility,
            "dropped": self.dropped,
        }


@dataclass(frozen=True)
class BufferInfo:
    """The one binary file: its name, compression, and lengths and hashes stored and decoded."""

    uri: str
    compression: str
    byte_length: int
    stored_byte_length: int
    sha256: str
    stored_sha256: str

    @classmethod
    def from_dict(cls, data: Any, path: str = "manifest.buffer") -> BufferInfo:
        uri = string(data, "uri", path)
        if "/" in uri or "\\" in uri or uri in ("", ".", ".."):
            raise SidecarError(f"{path}.uri: expected a file name inside the sidecar folder, found {uri!r}")
        return cls(
            uri=uri,
            compression=string(data, "compression", path, COMPRESSIONS),
            byte_length=integer(data, "byteLength", path),
            stored_byte_length=integer(data, "storedByteLength", path),
            sha256=sha256_hex(data, "sha256", path),
            stored_sha256=sha256_hex(data, "storedSha256", path),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "uri": self.uri,
            "compression": self.compression,
            "byteLength": self.byte_length,
            "storedByteLength": self.stored_byte_length,
            "sha256": self.sha256,
            "storedSha256": self.stored_sha256,
        }


@dataclass(frozen=True)
class ArrayInfo:
    """One array's place in the decoded buffer: dtype, shape, element count, offset, length, sha256."""

    dtype: str
    shape: tuple[int, ...]
    count: int
    byte_offset: int
    byte_length: int
    sha256: str

    @classmethod
    def from_dict(cls, data: Any, path: str) -> ArrayInfo:
        shape = field(data, "shape", path)
        if (
            not isinstance(shape, list)
            or not shape
            or any(isinstance(n, bool) or not isinstance(n, int) or n < 0 for n in shape)
        ):
            raise SidecarError(f"{path}.shape: expected a list of integers >= 0, found {shape!r}")
        return cls(
            dtype=string(data, "dtype", path, DTYPES),
            shape=tuple(shape),
            count=integer(data, "count", path),
            byte_offset=integer(data, "byteOffset", path),
            byte_length=integer(data, "byteLength", path),
            sha256=sha256_hex(data, "sha256", path),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "dtype": self.dtype,
            "shape": list(self.shape),
            "count": self.count,
            "byteOffset": self.byte_offset,
            "byteLength": self.byte_length,
            "sha256": self.sha256,
        }


@dataclass(frozen=True)
class Manifest:
    """A whole ``manifest.json`` (format ``leafcube.sidecar``)."""

    format_version: str
    generator: str
    source: SourceBsp
    lighting: Lighting
    counts: dict[str, int]
    buffer: BufferInfo
    arrays: dict[str, ArrayInfo]
    world_lights: WorldLights | None = None  # format 1.1
    light_styles: tuple[LightStyle, ...] = ()  # format 1.1

    @property
    def has_light_arrays(self) -> bool:
        """Whether the sidecar carries the 1.1 lighting arrays (minor version >= 1)."""
        return minor_version(self.format_version) >= 1

    @classmethod
    def from_dict(cls, data: Any, path: str = "manifest") -> Manifest:
        version = check_format_version(data, path)
        byte_order = string(data, "byteOrder", path)
        if byte_order != "little":
            raise SidecarError(f'{path}.byteOrder: expected "little", found {byte_order!r}')
        coordinates = field(data, "coordinates", path)
        faces = field(coordinates, "cubeFaceOrder", f"{path}.coordinates")
        if faces != list(CUBE_FACE_ORDER):
            raise SidecarError(f"{path}.coordinates.cubeFaceOrder: expected {list(CUBE_FACE_ORDER)}, found {faces!r}")
        for key, expected in (("units", "source"), ("upAxis", "+z"), ("colour", "linear")):
            if string(coordinates, key, f"{path}.coordinates") != expected:
                raise SidecarError(f"{path}.coordinates.{key}: expected {expected!r}")
        counts_data = field(data, "counts", path)
        lights = minor_version(version) >= 1
        count_keys = BASE_COUNTS + (LIGHT_COUNTS if lights else ())
        counts = {key: integer(counts_data, key, f"{path}.counts") for key in count_keys}
        arrays_data = field(data, "arrays", path)
        if not isinstance(arrays_data, dict):
            raise SidecarError(f"{path}.arrays: expected an object, found {type(arrays_data).__name__}")
        arrays = {name: ArrayInfo.from_dict(info, f"{path}.arrays.{name}") for name, info in arrays_data.items()}
        return cls(
            format_version=version,
            generator=string(data, "generator", path),
            source=SourceBsp.from_dict(field(data, "source", path)),
            lighting=Lighting.from_dict(field(data, "lighting", path)),
            counts=counts,
            buffer=BufferInfo.from_dict(field(data, "buffer", path)),
            arrays=arrays,
            world_lights=WorldLights.from_dict(field(data, "worldLights", path)) if lights else None,
            light_styles=_light_styles(field(data, "lightStyles", path), f"{path}.lightStyles") if lights else (),
        )

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "format": FORMAT_NAME,
            "formatVersion": self.format_version,
            "byteOrder": "little",
            "generator": self.generator,
            "source": self.source.to_dict(),
            "lighting": self.lighting.to_dict(),
            "coordinates": {
                "units": "source",
                "upAxis": "+z",
                "handedness": "right",
                "cubeFaceOrder": list(CUBE_FACE_ORDER),
                "colour": "linear",
            },
            "counts": dict(self.counts),
            "buffer": self.buffer.to_dict(),
            "arrays": {name: info.to_dict() for name, info in self.arrays.items()},
        }
        if self.world_lights is not None:
            out["worldLights"] = self.world_lights.to_dict()
            out["lightStyles"] = [entry.to_dict() for entry in self.light_styles]
        return out

    def to_json_bytes(self) -> bytes:
        """The canonical bytes of ``manifest.json``: key order as written, two-space indent, final newline."""
        return (json.dumps(self.to_dict(), indent=2, ensure_ascii=False) + "\n").encode("utf-8")


def _light_styles(data: Any, path: str) -> tuple[LightStyle, ...]:
    if not isinstance(data, list):
        raise SidecarError(f"{path}: expected a list, found {type(data).__name__}")
    entries = tuple(LightStyle.from_dict(item, f"{path}[{i}]") for i, item in enumerate(data))
    numbers = [entry.style for entry in entries]
    if numbers != sorted(set(numbers)):
        raise SidecarError(f"{path}: expected ascending, distinct styles, found {numbers}")
    return entries


def parse_manifest_bytes(data: bytes, where: str) -> Manifest:
    """Parse ``manifest.json`` bytes; ``where`` names the file for messages."""
    try:
        obj = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SidecarError(f"{where}: not valid UTF-8 JSON: {exc}") from None
    try:
        return Manifest.from_dict(obj)
    except SidecarError as exc:
        raise SidecarError(f"{where}: {exc}") from None
