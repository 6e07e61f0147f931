"""Parse functions for JSON metadata, one per kind of field, so an error names the field.

Each takes the parent object, the key and the parent's path (``manifest.source``) and raises
SidecarError with ``path.key`` and what was expected and found.
"""

from __future__ import annotations

from typing import Any

from leafcube.errors import SidecarError


def field(data: Any, key: str, path: str) -> Any:
    if not isinstance(data, dict):
        raise SidecarError(f"{path}: expected an object, found {type(data).__name__}")
    if key not in data:
        raise SidecarError(f"{path}.{key}: missing")
    return data[key]


def string(data: Any, key: str, path: str, choices: tuple[str, ...] | None = None) -> str:
    value = field(data, key, path)
    if not isinstance(value, str):
        raise SidecarError(f"{path}.{key}: expected a string, found {value!r}")
    if choices is not None and value not in choices:
        raise SidecarError(f"{path}.{key}: expected one of {', '.join(choices)}, found {value!r}")
    return value


def integer(data: Any, key: str, path: str, minimum: int = 0) -> int:
    value = field(data, key, path)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SidecarError(f"{path}.{key}: expected an integer >= {minimum}, found {value!r}")
    return value


def boolean(data: Any, key: str, path: str) -> bool:
    value = field(data, key, path)
    if not isinstance(value, bool):
        raise SidecarError(f"{path}.{key}: expected true or false, found {value!r}")
    return value


def sha256_hex(data: Any, key: str, path: str) -> str:
    value = string(data, key, path)
    if len(value) != 64 or any(c not in "0123456789abcdef" for c in value):
        raise SidecarError(f"{path}.{key}: expected 64 lowercase hex digits, found {value!r}")
    return value
