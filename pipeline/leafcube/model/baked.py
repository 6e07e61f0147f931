"""Which static props carry VRAD's baked per-vertex lighting, and its rows for the sidecar.

A prop is **baked** for a flavour (``"hdr"``: ``sp_hdr_<n>.vhv``; ``"ldr"``: ``sp_<n>.vhv``, ``n`` the
prop's index in the sprp lump) when, as the engine decides it (SDK 2013 ``vradstaticprops.cpp``
writes these files; the engine side is not public, so the checks below are **[inferred]** from VRAD
and ``source-static-props.md``):

1. the map flags (lump 59) say VRAD baked this flavour (0x1 LDR, 0x2 HDR); otherwise every such file
   is ignored (:attr:`BakedLighting.reason` says so);
2. the prop lacks ``STATIC_PROP_NO_PER_VERTEX_LIGHTING`` (0x40): VRAD writes no file for it, and a file
   that is there anyway is ignored with a warning;
3. its file is in the pakfile (a prop without one is listed in :attr:`BakedLighting.missing`) and
   parses (:func:`~leafcube.model.vhv.parse_vhv`);
4. when the prop's MDL can be read (``read_model_file``), the file's checksum is the MDL's. **A file
   whose checksum differs was baked for another build of the model and is refused**: its vertex order
   need not match the model the engine draws, and the engine drops stale per-vertex data rather than
   paint it onto the wrong vertices [inferred: the reference's reading of the engine]; such a prop is
   lit at run time like an unbaked one. Without the MDL the checksum cannot be checked: the file is
   used, with a warning per model;
5. when the model's ``.dx80.vtx`` (what VRAD lays the file out by; else the ``.dx90.vtx``, with a
   warning saying which was used) can be read and carries the MDL's checksum (or the file's, when the
   MDL is absent), the file's meshes match its strip groups: count, LOD and vertex count of each
   (:func:`~leafcube.model.vtx.compare_with_vhv`). A mismatch is refused (the colours cannot be put
   on the model's vertices). A VTX of another build is not compared, with a warning.

Every refusal is a :class:`Refusal` (prop, file, reason: all the reasons that apply, so a stale file
says both its checksum and its vertex counts). Model files are read once per dictionary entry.
Output is deterministic: props in lump order, meshes in file order.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Literal

import numpy as np

from leafcube.bsp.mapflags import BAKED_FLAG, MapFlags
from leafcube.bsp.pakfile import Pakfile, normalize_name
from leafcube.bsp.structs import STATIC_PROP_NO_PER_VERTEX_LIGHTING
from leafcube.errors import BspFormatError
from leafcube.model.mdl import parse_mdl_header
from leafcube.model.vhv import VertexLighting, parse_vhv
from leafcube.model.vtx import FALLBACK_VTX_SUFFIX, VRAD_VTX_SUFFIX, VtxStripGroups, compare_with_vhv, parse_vtx

Flavour = Literal["hdr", "ldr"]
MAX_VHV_BYTES: Final = 16 * 1024 * 1024  # 8 LODs of a 65,536-vertex model are ~2 MiB
_VHV_NAME: Final = re.compile(r"sp_(hdr_)?(\d+)\.vhv")


def vhv_name(prop: int, flavour: Flavour) -> str:
    """The pakfile entry VRAD writes for ``prop``: ``sp_hdr_<prop>.vhv`` (HDR) or ``sp_<prop>.vhv``."""
    return f"sp_hdr_{prop}.vhv" if flavour == "hdr" else f"sp_{prop}.vhv"


def vhv_pattern(flavour: Flavour) -> str:
    """``sp_hdr_N.vhv`` or ``sp_N.vhv``: the flavour's file names, for messages."""
    return vhv_name(0, flavour).replace("0", "N")


def vtx_paths(model: str) -> tuple[str, str]:
    """The ``.dx80.vtx`` and ``.dx90.vtx`` beside ``model`` (its last extension replaced, as VRAD's
    ``Q_StripExtension``)."""
    slash = max(model.rfind("/"), model.rfind("\\"))
    dot = model.rfind(".")
    stem = model[:dot] if dot > slash else model
    return stem + VRAD_VTX_SUFFIX, stem + FALLBACK_VTX_SUFFIX


@dataclass(frozen=True)
class Refusal:
    """A baked-lighting file that is present but not used, and why (phrases joined by "; ")."""

    prop: int
    file: str
    reason: str


@dataclass(frozen=True)
class BakedLighting:
    """The baked lighting of every prop, as the sidecar stores it.

    ``prop_baked`` int32 [R, 2]: first row in ``meshes`` and row count (0, 0: not baked);
    ``meshes`` int32 [Q, 3]: lod, first row in ``colors``, vertex count, per baked prop its file's
    meshes in file order; ``colors`` uint8 [V, 4]: r, g, b, a as stored (linear = (2c/255)^2.2).
    """

    flavour: Flavour | None  # None: an unlit sidecar, nothing baked
    prop_baked: np.ndarray[Any, np.dtype[np.int32]]
    meshes: np.ndarray[Any, np.dtype[np.int32]]
    colors: np.ndarray[Any, np.dtype[np.uint8]]
    files: int  # entries named sp_[hdr_]<n>.vhv for this flavour in the pakfile
    refused: tuple[Refusal, ...] = field(default=())
    missing: tuple[int, ...] = field(default=())  # props that would be baked but have no file
    reason: str | None = None  # why no prop is baked (None when one is)
    warnings: tuple[str, ...] = field(default=())

    @property
    def baked(self) -> np.ndarray[Any, np.dtype[np.bool_]]:
        """bool [R]: whether each prop is baked."""
        out: np.ndarray[Any, np.dtype[np.bool_]] = self.prop_baked[:, 1] > 0
        return out

    @property
    def props_baked(self) -> int:
        return int(np.count_nonzero(self.prop_baked[:, 1]))


@dataclass
class _Model:
    """What one dictionary entry's files say (read once): the MDL checksum and the VTX layout."""

    checksum: int | None = None
    vtx: VtxStripGroups | None = None
    vtx_name: str | None = None
    notes: list[str] = field(default_factory=list)


def _read(read_model_file: Callable[[str], bytes | None], path: str, notes: list[str]) -> bytes | None:
    try:
        return read_model_file(path)
    except BspFormatError as exc:
        notes.append(f"{path} not read: {exc}")
        return None


def _load_model(path: str, read_model_file: Callable[[str], bytes | None] | None) -> _Model:
    """Read a model's MDL checksum and VTX strip groups; what is absent is left None (the caller
    counts those props in one warning), what is damaged or odd becomes a note."""
    model = _Model()
    if read_model_file is None:
        return model
    data = _read(read_model_file, path, model.notes)
    if data is not None:
        try:
            model.checksum = parse_mdl_header(data, where=path).checksum & 0xFFFFFFFF
        except BspFormatError as exc:
            model.notes.append(f"MDL unreadable, checksums not checked: {exc}")
    dx80, dx90 = vtx_paths(path)
    for name in (dx80, dx90):
        blob = _read(read_model_file, name, model.notes)
        if blob is None:
            continue
        try:
            model.vtx = parse_vtx(blob, where=name)
        except BspFormatError as exc:
            model.notes.append(f"VTX unreadable: {exc}")
            continue
        model.vtx_name = name
        model.notes.extend(model.vtx.warnings)
        if name == dx90:
            model.notes.append(
                f"no readable {dx80} (what VRAD lays the colours out by): vertex counts checked against {dx90}"
            )
        break
    return model


def _check(vhv: VertexLighting, model: _Model, notes: list[str]) -> list[str]:
    """The reasons to refuse ``vhv`` (empty: use it); notes collects what could not be checked."""
    reasons = []
    if model.checksum is not None and vhv.checksum != model.checksum:
        reasons.append(
            f"checksum {vhv.checksum:08x}, the MDL's is {model.checksum:08x} (baked for another build of the model)"
        )
    if model.vtx is not None:
        expected = model.checksum if model.checksum is not None else vhv.checksum
        if model.vtx.checksum != expected:
            notes.append(
                f"{model.vtx_name} has checksum {model.vtx.checksum:08x}, not {expected:08x}: vertex counts not checked"
            )
        else:
            mismatch = compare_with_vhv(vhv, model.vtx)
            if mismatch:
                reasons.append(f"vertex counts differ from {model.vtx_name}: " + "; ".join(mismatch))
    return reasons


def _empty(flavour: Flavour | None, props: int, files: int, reason: str, warnings: list[str]) -> BakedLighting:
    return BakedLighting(
        flavour,
        np.zeros((props, 2), np.int32),
        np.zeros((0, 3), np.int32),
        np.zeros((0, 4), np.uint8),
        files,
        reason=reason,
        warnings=tuple(warnings),
    )


def collect_baked(
    *,
    flags: np.ndarray[Any, Any] | Sequence[int],
    prop_models: np.ndarray[Any, Any] | Sequence[int],
    models: Sequence[str],
    pakfile: Pakfile | None,
    map_flags: MapFlags,
    flavour: Flavour | None,
    read_model_file: Callable[[str], bytes | None] | None = None,
    where: str = "",
    limit: int = MAX_VHV_BYTES,
) -> BakedLighting:
    """Decide for every prop whether it is baked (see the module docstring) and gather its rows.

    ``flags`` are the props' STATIC_PROP_* flags and ``prop_models`` their dictionary indices
    (``propType``), one per prop in lump order (R = their length); ``models`` the dictionary;
    ``read_model_file(path)`` the bytes of a game-relative file or None when it is nowhere
    (``ModelFiles.read``; a BspFormatError it raises is a warning, that file counts as absent);
    ``where`` prefixes warnings (the map's name); ``limit`` bounds one ``.vhv`` read. Damaged or
    lying ``.vhv`` files are refusals, never errors. ``pakfile`` None is an empty pakfile;
    ``flavour`` None (an unlit sidecar) bakes nothing.
    """
    flag_array = np.asarray(flags, dtype=np.int64).reshape(-1)
    model_index = np.asarray(prop_models, dtype=np.int64).reshape(-1)
    count = len(flag_array)
    if len(model_index) != count:
        raise ValueError(f"{count} prop flags but {len(model_index)} prop models")
    prefix = f"{where}: " if where else ""
    warnings: list[str] = []
    if flavour is None:
        return _empty(None, count, 0, "the sidecar has no lighting flavour (an unlit map): nothing is baked", warnings)
    if pakfile is None:
        pakfile = Pakfile(None, 0, f"{prefix}lump 40 (pakfile)")
    present = _present(pakfile, flavour)
    orphans = sorted(n for n in present if n >= count)
    if orphans:
        warnings.append(
            f"{prefix}{len(orphans)} {vhv_pattern(flavour)} files name props past the {count} of the sprp lump "
            f"(first: {vhv_name(orphans[0], flavour)}); ignored"
        )
    if count == 0:
        return _empty(flavour, 0, len(present), "the map has no static props", warnings)
    if not map_flags.baked(flavour):
        bit = BAKED_FLAG[flavour]
        why = (
            f"map flags 0x{map_flags.raw:x} (lump 59) lack 0x{bit:x}: VRAD did not bake {flavour.upper()} "
            "static prop lighting"
        )
        if present:
            why += f"; the {len(present)} {vhv_pattern(flavour)} files in the pakfile are ignored"
        return _empty(flavour, count, len(present), why, warnings)
    no_vertex = (flag_array & STATIC_PROP_NO_PER_VERTEX_LIGHTING) != 0
    stray = [int(i) for i in np.flatnonzero(no_vertex) if int(i) in present]
    if stray:
        warnings.append(
            f"{prefix}{len(stray)} props with flag 0x40 (no per-vertex lighting) have a file anyway "
            f"(first: {vhv_name(stray[0], flavour)}); ignored, as the engine does"
        )
    cache: dict[int, _Model] = {}
    notes: dict[str, list[int]] = {}  # note -> props it applies to (one warning per note)
    no_mdl: dict[str, list[int]] = {}  # model path -> props whose checksum was not checked
    no_vtx: dict[str, list[int]] = {}  # model path -> props whose vertex counts were not checked
    refused: list[Refusal] = []
    missing: list[int] = []
    prop_baked = np.zeros((count, 2), np.int32)
    mesh_rows: list[np.ndarray[Any, Any]] = []
    color_rows: list[np.ndarray[Any, Any]] = []
    n_meshes = n_colors = 0
    for i in range(count):
        if no_vertex[i]:
            continue
        name = pakfile.find(vhv_name(i, flavour))
        if name is None:
            missing.append(i)
            continue
        file_where = f"{pakfile.where}: entry {name!r}"
        try:
            vhv = parse_vhv(pakfile.read(name, limit=limit), where=file_where)
        except BspFormatError as exc:
            refused.append(Refusal(i, name, str(exc)))
            continue
        m = int(model_index[i])
        path = models[m] if 0 <= m < len(models) else None
        prop_notes: list[str] = []
        if path is None:
            prop_notes.append(f"model index {m} outside the {len(models)}-entry dictionary: nothing checked")
            reasons: list[str] = []
        else:
            if m not in cache:
                cache[m] = _load_model(path, read_model_file)
            prop_notes.extend(f"{path}: {note}" for note in cache[m].notes)
            reasons = _check(vhv, cache[m], prop_notes)
            if cache[m].checksum is None:
                no_mdl.setdefault(path, []).append(i)
            if cache[m].vtx is None:
                no_vtx.setdefault(path, []).append(i)
        for note in prop_notes:
            notes.setdefault(note, []).append(i)
        if not len(vhv.meshes):  # VRAD writes one mesh per strip group: none is no lighting at all
            reasons.append("the file holds no meshes")
        if reasons:
            refused.append(Refusal(i, name, "; ".join(reasons)))
            continue
        rows = np.empty((len(vhv.meshes), 3), np.int64)  # lod, first colour row, vertex count
        rows[:, 0] = vhv.lods
        rows[:, 1] = n_colors + vhv.first
        rows[:, 2] = vhv.vertex_counts
        prop_baked[i] = (n_meshes, len(rows))
        mesh_rows.append(rows)
        color_rows.append(vhv.colors)
        n_meshes += len(rows)
        n_colors += len(vhv.colors)
    for note, props in notes.items():
        warnings.append(f"{prefix}{note} (props {_ranges(props)})")
    given = "" if read_model_file is not None else " (no model files given)"
    vtx_files = f"{VRAD_VTX_SUFFIX} or {FALLBACK_VTX_SUFFIX}"
    unchecked_kinds = [(no_mdl, "checksums", "MDL"), (no_vtx, "vertex counts", vtx_files)]
    if no_mdl and no_mdl == no_vtx:  # usually so: no model files at all; say it once
        unchecked_kinds = [(no_mdl, "checksums and vertex counts", f"MDL or {vtx_files}")]
    for unchecked, what, files_named in unchecked_kinds:
        if unchecked:
            props = sorted(p for ps in unchecked.values() for p in ps)
            first = next(iter(unchecked))
            warnings.append(
                f"{prefix}{what} of {len(props)} {vhv_pattern(flavour)} files not checked: no readable "
                f"{files_named} for {len(unchecked)} model{'s' if len(unchecked) > 1 else ''}{given} "
                f"(first: {first}, props {_ranges(props)})"
            )
    meshes = np.concatenate(mesh_rows).astype(np.int32) if mesh_rows else np.zeros((0, 3), np.int32)
    colors = np.concatenate(color_rows) if color_rows else np.zeros((0, 4), np.uint8)
    reason = None
    if not np.any(prop_baked[:, 1]):
        eligible = count - int(np.count_nonzero(no_vertex))
        reason = (
            f"none of the {eligible} props without flag 0x40 has a usable {vhv_pattern(flavour)} "
            f"file ({len(missing)} missing, {len(refused)} refused)"
        )
    return BakedLighting(
        flavour,
        prop_baked,
        meshes,
        colors,
        len(present),
        tuple(refused),
        tuple(missing),
        reason,
        tuple(warnings),
    )


def _present(pakfile: Pakfile, flavour: Flavour) -> set[int]:
    """Prop indices with a file of this flavour in the pakfile (at the top level, as VRAD writes them)."""
    out = set()
    for name in pakfile.names:
        match = _VHV_NAME.fullmatch(normalize_name(name))
        digits = match.group(2) if match else ""
        # VRAD writes %d: a name with leading zeros is not one of its files
        if match and (match.group(1) is not None) == (flavour == "hdr") and digits == str(int(digits[:10])):
            out.add(int(match.group(2)))
    return out


def _ranges(values: list[int]) -> str:
    """``0-3, 7, 9-10``: sorted integers as ranges, for short messages."""
    parts: list[str] = []
    start = prev = values[0]
    for v in [*values[1:], None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        parts.append(str(start) if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ", ".join(parts)


__all__ = [
    "MAX_VHV_BYTES",
    "BakedLighting",
    "Flavour",
    "Refusal",
    "collect_baked",
    "vhv_name",
    "vhv_pattern",
    "vtx_paths",
]
