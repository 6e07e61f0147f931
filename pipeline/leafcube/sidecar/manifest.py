"""The sidecar manifest (``manifest.json``) as frozen metadata classes: every object in it.

Each class has ``from_dict`` and ``to_dict``; ``from_dict`` parses one field at a time so that an
error names the field (``manifest.arrays.nodes.byteOffset: expected ...``). The format name and
version are checked before anything else; which counts and top-level keys a version has comes from
the declaration (:data:`~leafcube.sidecar.format.FORMAT`). A manifest of an older version gets the
newer objects' empty values (no world lights, no styles), so no consumer checks its version.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Any, Final

from leafcube.errors import SidecarError
from leafcube.fields import boolean, field, integer, sha256_hex, string
from leafcube.sidecar.format import BUFFER_URI_PATTERN, DTYPES, FORMAT, LIGHT_STYLE_COUNT, FormatSpec, parse_version

FORMAT_NAME: Final = FORMAT.name
FORMAT_MAJOR: Final = FORMAT.major
CUBE_FACE_ORDER: Final = tuple(FORMAT.constants["cubeFaceOrder"])
COMPRESSIONS: Final = ("none", "zstd")
PLAIN_FILE_NAME: Final = re.compile(BUFFER_URI_PATTERN)  # buffer.uri (the declaration's rule)
STYLE_PATTERN: Final = re.compile(r"[a-z]+")


def check_format_version(data: Any, path: str = "manifest", spec: FormatSpec = FORMAT) -> str:
    """Check ``format`` and ``formatVersion`` first; a different major version is refused."""
    name = string(data, "format", path)
    if name != spec.name:
        raise SidecarError(f"{path}.format: expected {spec.name!r}, found {name!r}")
    version = string(data, "formatVersion", path)
    try:
        major, _ = parse_version(version)
    except ValueError:
        raise SidecarError(f'{path}.formatVersion: expected "major.minor", found {version!r}') from None
    if major != spec.major:
        raise SidecarError(f"{path}.formatVersion: this reader reads {spec.major}.x, found {version!r}")
    return version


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


@dataclass(frozen=True)
class LightStyle:
    """One light style: its number, the pattern it plays when on ('a'..'z', 10 per second), whether it
    starts on, and the targetnames of the light entities that switch it."""

    style: int
    pattern: str
    starts_on: bool
    targetnames: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        return {
            "style": self.style,
            "pattern": self.pattern,
            "startsOn": self.starts_on,
            "targetnames": list(self.targetnames),
        }

    @classmethod
    def from_dict(cls, data: Any, path: str = "lightStyle") -> LightStyle:
        """The inverse of :meth:`to_dict`; raises :class:`SidecarError` naming the bad field."""
        style = integer(data, "style", path, minimum=1)
        if style >= LIGHT_STYLE_COUNT:
            raise SidecarError(f"{path}.style: expected 1..{LIGHT_STYLE_COUNT - 1}, found {style}")
        pattern = string(data, "pattern", path)
        if not STYLE_PATTERN.fullmatch(pattern):
            raise SidecarError(f"{path}.pattern: expected a non-empty string of a..z, found {pattern!r}")
        names = field(data, "targetnames", path)
        if not isinstance(names, list) or any(not isinstance(n, str) for n in names):
            raise SidecarError(f"{path}.targetnames: expected a list of strings, found {names!r}")
        return cls(style, pattern, boolean(data, "startsOn", path), tuple(names))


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


@dataclass(frozen=True)
class WorldLights:
    """Where the lights came from (format 1.1): the world-light lump's flavour (None: no lights) and
    record version, whether the map has vis data, and how many skyambient/quakelight records were
    dropped."""

    flavour: str | None = None
    lump_version: int | None = None
    visibility: bool = False
    dropped: int = 0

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


LIGHTING_ORIGIN_SOURCES: Final = ("stored", "illumposition", "fallback")  # propInfo[:, 3] 0, 1, 2 by name
MODEL_FOUND_IN: Final = ("pakfile", "gameDir")


def _optional_string(data: Any, key: str, path: str) -> str | None:
    value = field(data, key, path)
    if value is not None and not isinstance(value, str):
        raise SidecarError(f"{path}.{key}: expected a string or null, found {value!r}")
    return value


def _optional_vector(data: Any, key: str, path: str) -> tuple[float, float, float] | None:
    value = field(data, key, path)
    if value is None:
        return None
    if (
        not isinstance(value, list)
        or len(value) != 3
        or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value)
    ):
        raise SidecarError(f"{path}.{key}: expected [x, y, z] or null, found {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


def _list(data: Any, key: str, path: str) -> list[Any]:
    value = field(data, key, path)
    if not isinstance(value, list):
        raise SidecarError(f"{path}.{key}: expected a list, found {type(value).__name__}")
    return value


@dataclass(frozen=True)
class ModelFile:
    """What was found for one entry of the static-prop model dictionary (format 1.2): where its MDL
    was read from (``"pakfile"``, ``"gameDir"``; None: not found or refused), its ``illumposition``
    in model space (Source units; None without a usable MDL) and, when there is none, why."""

    found_in: str | None = None
    illum_position: tuple[float, float, float] | None = None
    problem: str | None = None

    @classmethod
    def from_dict(cls, data: Any, path: str) -> ModelFile:
        found = field(data, "foundIn", path)
        if found is not None and found not in MODEL_FOUND_IN:
            raise SidecarError(f'{path}.foundIn: expected "pakfile", "gameDir" or null, found {found!r}')
        return cls(found, _optional_vector(data, "illumPosition", path), _optional_string(data, "problem", path))

    def to_dict(self) -> dict[str, Any]:
        return {
            "foundIn": self.found_in,
            "illumPosition": None if self.illum_position is None else list(self.illum_position),
            "problem": self.problem,
        }


@dataclass(frozen=True)
class BakedRefusal:
    """A prop whose baked lighting file exists but was not used, and why (format 1.2)."""

    prop: int
    file: str
    reason: str

    @classmethod
    def from_dict(cls, data: Any, path: str) -> BakedRefusal:
        return cls(integer(data, "prop", path), string(data, "file", path), string(data, "reason", path))

    def to_dict(self) -> dict[str, Any]:
        return {"prop": self.prop, "file": self.file, "reason": self.reason}


@dataclass(frozen=True)
class BakedInfo:
    """The props' baked per-vertex lighting (format 1.2): the flavour looked for (``"hdr"``:
    ``sp_hdr_N.vhv``, ``"ldr"``: ``sp_N.vhv``; None: not looked for, e.g. an unlit sidecar), how many
    props are baked (``propBaked`` rows with a count), the props whose file was refused and why, the
    props that would be baked but have no file, and the reason none are baked (None when some are)."""

    flavour: str | None = None
    props: int = 0
    refused: tuple[BakedRefusal, ...] = ()
    missing: tuple[int, ...] = ()  # props that would be baked but have no file
    reason: str | None = None

    @classmethod
    def from_dict(cls, data: Any, path: str) -> BakedInfo:
        flavour = field(data, "flavour", path)
        if flavour not in ("hdr", "ldr", None):
            raise SidecarError(f'{path}.flavour: expected "hdr", "ldr" or null, found {flavour!r}')
        refused = _list(data, "refused", path)
        missing = _list(data, "missing", path)
        if any(isinstance(m, bool) or not isinstance(m, int) or m < 0 for m in missing):
            raise SidecarError(f"{path}.missing: expected a list of prop indices, found {missing!r}")
        return cls(
            flavour,
            integer(data, "props", path),
            tuple(BakedRefusal.from_dict(r, f"{path}.refused[{i}]") for i, r in enumerate(refused)),
            tuple(missing),
            _optional_string(data, "reason", path),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "flavour": self.flavour,
            "props": self.props,
            "refused": [r.to_dict() for r in self.refused],
            "missing": list(self.missing),
            "reason": self.reason,
        }


@dataclass(frozen=True)
class StaticPropsInfo:
    """The map's static props (format 1.2; the arrays hold the records): the sprp lump read (version,
    record size, whether LZMA-compressed; None: no lump or no records), why there are no props
    (None when the records were decoded), the model dictionary as stored with what was found for
    each entry, how many props got each lighting-origin source (``propInfo[:, 3]`` 0 stored, 1
    illumposition, 2 fallback), the fallback rule in words, and the baked lighting."""

    lump_version: int | None = None
    record_size: int | None = None
    compressed: bool = False
    reason: str | None = "format before 1.2: no static props"
    models: tuple[str, ...] = ()
    model_files: tuple[ModelFile, ...] = ()
    origin_sources: tuple[int, int, int] = (0, 0, 0)
    fallback: str = ""
    baked: BakedInfo = dataclass_field(default_factory=BakedInfo)

    @classmethod
    def from_dict(cls, data: Any, path: str = "manifest.staticProps") -> StaticPropsInfo:
        models = _list(data, "models", path)
        if any(not isinstance(m, str) for m in models):
            raise SidecarError(f"{path}.models: expected a list of strings, found {models!r}")
        files = _list(data, "modelFiles", path)
        if len(files) != len(models):
            raise SidecarError(f"{path}.modelFiles: expected {len(models)} entries (one per model), found {len(files)}")
        sources = field(data, "lightingOriginSources", path)
        lump_version = field(data, "lumpVersion", path)
        record_size = field(data, "recordSize", path)
        for key, value in (("lumpVersion", lump_version), ("recordSize", record_size)):
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 0):
                raise SidecarError(f"{path}.{key}: expected an integer >= 0 or null, found {value!r}")
        return cls(
            lump_version=lump_version,
            record_size=record_size,
            compressed=boolean(data, "compressed", path),
            reason=_optional_string(data, "reason", path),
            models=tuple(models),
            model_files=tuple(ModelFile.from_dict(f, f"{path}.modelFiles[{i}]") for i, f in enumerate(files)),
            origin_sources=(
                integer(sources, "stored", f"{path}.lightingOriginSources"),
                integer(sources, "illumposition", f"{path}.lightingOriginSources"),
                integer(sources, "fallback", f"{path}.lightingOriginSources"),
            ),
            fallback=string(data, "fallback", path),
            baked=BakedInfo.from_dict(field(data, "baked", path), f"{path}.baked"),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "lumpVersion": self.lump_version,
            "recordSize": self.record_size,
            "compressed": self.compressed,
            "reason": self.reason,
            "models": list(self.models),
            "modelFiles": [f.to_dict() for f in self.model_files],
            "lightingOriginSources": dict(zip(LIGHTING_ORIGIN_SOURCES, self.origin_sources, strict=True)),
            "fallback": self.fallback,
            "baked": self.baked.to_dict(),
        }


@dataclass(frozen=True)
class EntityLightingOrigin:
    """An entity with a ``lightingorigin`` keyvalue (format 1.2): its targetname and classname (None
    when it has none), the info_lighting it names, and that entity's origin (Source units), or None
    and why (no entity of that name, several, or no well-formed origin)."""

    targetname: str | None
    classname: str | None
    info_lighting: str
    origin: tuple[float, float, float] | None
    problem: str | None = None

    @classmethod
    def from_dict(cls, data: Any, path: str) -> EntityLightingOrigin:
        return cls(
            _optional_string(data, "targetname", path),
            _optional_string(data, "classname", path),
            string(data, "infoLighting", path),
            _optional_vector(data, "origin", path),
            _optional_string(data, "problem", path),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "targetname": self.targetname,
            "classname": self.classname,
            "infoLighting": self.info_lighting,
            "origin": None if self.origin is None else list(self.origin),
            "problem": self.problem,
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
        if not PLAIN_FILE_NAME.fullmatch(uri):
            raise SidecarError(f"{path}.uri: expected a plain file name beside the manifest, found {uri!r}")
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
    """A whole ``manifest.json`` (format ``leafcube.sidecar``); ``counts`` is keyed by count key."""

    format_version: str
    generator: str
    source: SourceBsp
    lighting: Lighting
    counts: dict[str, int]
    buffer: BufferInfo
    arrays: dict[str, ArrayInfo]
    world_lights: WorldLights = dataclass_field(default_factory=WorldLights)  # format 1.1
    light_styles: tuple[LightStyle, ...] = ()  # format 1.1
    static_props: StaticPropsInfo = dataclass_field(default_factory=StaticPropsInfo)  # format 1.2
    lighting_origins: tuple[EntityLightingOrigin, ...] = ()  # format 1.2

    @classmethod
    def from_dict(cls, data: Any, path: str = "manifest", spec: FormatSpec = FORMAT) -> Manifest:
        version = check_format_version(data, path, spec)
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
        counts = {}
        for c in spec.counts_of(version):
            value = integer(counts_data, c.key, f"{path}.counts", minimum=c.minimum)
            if c.maximum is not None and value > c.maximum:
                raise SidecarError(f"{path}.counts.{c.key}: expected at most {c.maximum}, found {value}")
            counts[c.key] = value
        arrays_data = field(data, "arrays", path)
        if not isinstance(arrays_data, dict):
            raise SidecarError(f"{path}.arrays: expected an object, found {type(arrays_data).__name__}")
        arrays = {name: ArrayInfo.from_dict(info, f"{path}.arrays.{name}") for name, info in arrays_data.items()}
        keys = {k.name for k in spec.keys_of(version)}
        return cls(
            format_version=version,
            generator=string(data, "generator", path),
            source=SourceBsp.from_dict(field(data, "source", path)),
            lighting=Lighting.from_dict(field(data, "lighting", path)),
            counts=counts,
            buffer=BufferInfo.from_dict(field(data, "buffer", path)),
            arrays=arrays,
            world_lights=WorldLights.from_dict(field(data, "worldLights", path))
            if "worldLights" in keys
            else WorldLights(),
            light_styles=_light_styles(field(data, "lightStyles", path), f"{path}.lightStyles")
            if "lightStyles" in keys
            else (),
            static_props=StaticPropsInfo.from_dict(field(data, "staticProps", path))
            if "staticProps" in keys
            else StaticPropsInfo(),
            lighting_origins=tuple(
                EntityLightingOrigin.from_dict(item, f"{path}.lightingOrigins[{i}]")
                for i, item in enumerate(_list(data, "lightingOrigins", path))
            )
            if "lightingOrigins" in keys
            else (),
        )

    def to_dict(self, spec: FormatSpec = FORMAT) -> dict[str, Any]:
        """The JSON object, with the top-level keys of this manifest's version."""
        out: dict[str, Any] = {
            "format": spec.name,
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
            "worldLights": self.world_lights.to_dict(),
            "lightStyles": [entry.to_dict() for entry in self.light_styles],
            "staticProps": self.static_props.to_dict(),
            "lightingOrigins": [entry.to_dict() for entry in self.lighting_origins],
        }
        keys = {k.name for k in spec.keys_of(self.format_version)}
        return {k: v for k, v in out.items() if k in keys}

    def to_json_bytes(self, spec: FormatSpec = FORMAT) -> bytes:
        """The canonical bytes of ``manifest.json``: key order as written, two-space indent, final newline."""
        return (json.dumps(self.to_dict(spec), indent=2, ensure_ascii=False) + "\n").encode("utf-8")


def _light_styles(data: Any, path: str) -> tuple[LightStyle, ...]:
    if not isinstance(data, list):
        raise SidecarError(f"{path}: expected a list, found {type(data).__name__}")
    entries = tuple(LightStyle.from_dict(item, f"{path}[{i}]") for i, item in enumerate(data))
    numbers = [entry.style for entry in entries]
    if numbers != sorted(set(numbers)):
        raise SidecarError(f"{path}: expected ascending, distinct styles, found {numbers}")
    return entries


def parse_manifest_bytes(data: bytes, where: str, spec: FormatSpec = FORMAT) -> Manifest:
    """Parse ``manifest.json`` bytes; ``where`` names the file for messages."""
    try:
        obj = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SidecarError(f"{where}: not valid UTF-8 JSON: {exc}") from None
    try:
        return Manifest.from_dict(obj, spec=spec)
    except SidecarError as exc:
        raise SidecarError(f"{where}: {exc}") from None
