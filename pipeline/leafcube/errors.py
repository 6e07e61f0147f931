"""The one error family of leafcube.

Every failure that a user can cause (a bad file, a bad option, a stale sidecar) is raised as a
subclass of :class:`LeafcubeError`; the CLI turns each into one line on stderr and exit code 2.
Messages say what was expected and what was found, and name the file and the lump.
"""

from __future__ import annotations


class LeafcubeError(Exception):
    """Base class of every error leafcube raises on purpose."""


class BspFormatError(LeafcubeError):
    """The file is not a BSP, or a lump in it is malformed (truncated, wrong size, bad LZMA)."""


class UnsupportedBspError(BspFormatError):
    """The file is a BSP, but of a version or platform leafcube does not read."""


class FlavourError(LeafcubeError):
    """The requested lighting flavour (HDR or LDR) is not present in the map."""


class SidecarError(LeafcubeError):
    """A sidecar directory is missing, malformed, of another format version, or fails its checksums."""


class TraceError(LeafcubeError):
    """A recorded lookup trace is malformed."""
