"""Where a game-relative file (``models/props/x.mdl``, ``models/props/x.dx80.vtx``) is found: the
map's pakfile first, then a game folder (``--game-dir``), as the engine's search path puts the
map's pack file ahead of the game's folders. VPK archives are not read.

Names compare case-insensitively with ``\\`` taken as ``/`` (the maps store paths as authored,
Windows-style; the files may be on a case-sensitive disk). In the game folder each component is
matched case-insensitively against the folder's listing (several spellings of one name: the first
in sorted order, with a warning). A name with an empty, ``.`` or ``..``
component, a drive or an absolute path is not looked up. A file reached through a symbolic link
that leaves the game folder is refused.

Every read is bounded (:data:`MAX_FILE_BYTES` unless given): a larger file is refused, not read.
Refusals are :class:`~leafcube.errors.BspFormatError` naming the file; the caller turns one into a
warning for the prop that needed it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

from leafcube.bsp.pakfile import Pakfile
from leafcube.errors import BspFormatError

MAX_FILE_BYTES: Final = 64 * 1024 * 1024  # a model's largest file (.vvd, .vtx) is a few MiB
FoundIn = Literal["pakfile", "gameDir"]


def normalize(path: str) -> tuple[str, ...] | None:
    """The lower-case components of a game-relative path, or None when it is not one."""
    parts = path.replace("\\", "/").split("/")
    if not parts or any(p in ("", ".", "..") for p in parts) or ":" in parts[0]:
        return None
    return tuple(p.lower() for p in parts)


@dataclass(frozen=True)
class FoundFile:
    """A file found: where (``"pakfile"`` or ``"gameDir"``), its name there (the pakfile entry or the
    path on disk) and ``where``, the name used in messages (``map.bsp: lump 40 (pakfile): NAME`` or
    ``--game-dir: models/x.mdl``, relative to the game folder so that messages and the manifests that
    quote them do not depend on where the folder is)."""

    found_in: FoundIn
    name: str
    where: str


class ModelFiles:
    """Game-relative files of one map build: its pakfile (None: none) and a game folder (None: none).

    Use it while the BSP the pakfile was opened from is open. :attr:`warnings` collects what was odd
    but not fatal (ambiguous spellings), once each.
    """

    def __init__(
        self,
        pakfile: Pakfile | None = None,
        game_dir: str | os.PathLike[str] | None = None,
        *,
        limit: int = MAX_FILE_BYTES,
    ) -> None:
        self.pakfile = pakfile
        self.game_dir = None if game_dir is None else Path(game_dir)
        self._root = None if self.game_dir is None else self.game_dir.resolve()
        self.limit = limit
        self._listings: dict[Path, dict[str, list[str]]] = {}
        self._warnings: dict[str, None] = {}

    @property
    def warnings(self) -> tuple[str, ...]:
        return tuple(self._warnings)

    def find(self, path: str) -> FoundFile | None:
        """Where ``path`` is found (the pakfile first), or None."""
        parts = normalize(path)
        if parts is None:
            return None
        if self.pakfile is not None:
            name = self.pakfile.find("/".join(parts))
            if name is not None:
                return FoundFile("pakfile", name, f"{self.pakfile.where}: {name}")
        if self.game_dir is not None:
            on_disk = self._find_on_disk(parts)
            if on_disk is not None:
                # Messages name the file relative to the game folder: a manifest does not depend on where it is.
                relative = on_disk.relative_to(self.game_dir).as_posix()
                return FoundFile("gameDir", str(on_disk), f"--game-dir: {relative}")
        return None

    def read(self, path: str) -> bytes | None:
        """The bytes of ``path`` (the pakfile first, then the game folder), or None when it is in neither.

        Raises BspFormatError naming the file when it is over :attr:`limit` bytes, damaged in the
        pakfile, unreadable, or reached through a link out of the game folder.
        """
        found = self.find(path)
        return None if found is None else self.read_found(found)

    def read_found(self, found: FoundFile) -> bytes:
        """The bytes of a file :meth:`find` returned (see :meth:`read`)."""
        if found.found_in == "pakfile":
            assert self.pakfile is not None
            return self.pakfile.read(found.name, limit=self.limit)
        assert self._root is not None
        target = Path(found.name)
        real = target.resolve()
        if not real.is_relative_to(self._root):
            raise BspFormatError(f"{found.where}: a link to a file outside the game folder; not read")
        try:
            with open(real, "rb") as f:
                size = os.fstat(f.fileno()).st_size
                if size > self.limit:
                    raise BspFormatError(f"{found.where}: {size} bytes, over the {self.limit}-byte limit; not read")
                data = f.read(self.limit + 1)
        except OSError as exc:
            raise BspFormatError(f"{found.where}: cannot be read: {exc.strerror or exc}") from None
        if len(data) > self.limit:
            raise BspFormatError(f"{found.where}: grew past the {self.limit}-byte limit while read; not read")
        return data

    def _listing(self, folder: Path) -> dict[str, list[str]]:
        """The folder's entries by lower-case name (each list sorted), cached; empty when unreadable."""
        cached = self._listings.get(folder)
        if cached is None:
            cached = {}
            try:
                names = sorted(os.listdir(folder))
            except OSError:
                names = []
            for name in names:
                cached.setdefault(name.lower(), []).append(name)
            self._listings[folder] = cached
        return cached

    def _find_on_disk(self, parts: tuple[str, ...]) -> Path | None:
        assert self.game_dir is not None
        folder = self.game_dir
        for i, part in enumerate(parts):
            spellings = self._listing(folder).get(part)
            if not spellings:
                return None
            if len(spellings) > 1:
                self._warnings[
                    f"{folder}: {len(spellings)} entries {spellings} match {part!r} case-insensitively; "
                    f"using {spellings[0]!r}"
                ] = None
            folder = folder / spellings[0]
            if i < len(parts) - 1 and not folder.is_dir():
                return None
        return folder if folder.is_file() else None
