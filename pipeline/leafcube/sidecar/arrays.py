"""A sidecar's arrays in memory, by the declaration (:mod:`leafcube.sidecar.format`): what the writer
lays out, the reader gives back and the reference computations read."""

from __future__ import annotations

import numpy as np

from leafcube.sidecar.format import FORMAT, FormatSpec


class SidecarArrays:
    """Every array of a sidecar by name, in its on-disk dtype and shape, for one declaration
    (:data:`~leafcube.sidecar.format.FORMAT` unless a test gives another).

    Attribute access by array name (``arrays.planes``, ``arrays.lightParams``); every declared array
    is always there: arrays an older sidecar does not carry are given as the declaration's zero fill
    (no lights, no clusters), which means what the older sidecar means, so no consumer checks the
    version. The counts (P, N, L, ...) are read off the arrays' rows.
    """

    __slots__ = ("_arrays", "counts", "spec")

    def __init__(self, spec: FormatSpec = FORMAT, /, **arrays: np.ndarray) -> None:
        unknown = sorted(set(arrays) - {a.name for a in spec.arrays})
        if unknown:
            raise TypeError(f"SidecarArrays: no array {unknown[0]!r} in the declaration")
        counts = _counts_of(spec, arrays)
        full: dict[str, np.ndarray] = {}
        for a in spec.arrays:
            shape = a.dims(counts)
            given = arrays.get(a.name)
            if given is None:
                given = np.zeros(shape, dtype=np.dtype(a.dtype).newbyteorder("<"))
            elif given.dtype.name != a.dtype or given.shape != shape:
                raise TypeError(
                    f"SidecarArrays: {a.name}: expected {a.dtype} {list(shape)}, "
                    f"found {given.dtype.name} {list(given.shape)}"
                )
            full[a.name] = given
        object.__setattr__(self, "spec", spec)
        object.__setattr__(self, "counts", counts)
        object.__setattr__(self, "_arrays", full)

    spec: FormatSpec
    counts: dict[str, int]  # by symbol
    _arrays: dict[str, np.ndarray]

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self._arrays[name]
        except KeyError:
            raise AttributeError(f"SidecarArrays has no array {name!r}") from None

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("SidecarArrays is read-only")

    def __getitem__(self, name: str) -> np.ndarray:
        return self._arrays[name]

    def items(self, version: str | None = None) -> list[tuple[str, np.ndarray]]:
        """(name, array) pairs of a ``version`` sidecar (default: the declaration's), in buffer order."""
        return [(a.name, self._arrays[a.name]) for a in self.spec.arrays_of(version or self.spec.version)]

    def replace(self, **arrays: np.ndarray) -> SidecarArrays:
        """A copy with some arrays replaced (the others kept; counts re-read)."""
        return SidecarArrays(self.spec, **{**self._arrays, **arrays})

    def __repr__(self) -> str:
        return f"SidecarArrays({', '.join(f'{k}={v.shape}' for k, v in self._arrays.items())})"


def _counts_of(spec: FormatSpec, arrays: dict[str, np.ndarray]) -> dict[str, int]:
    """Each count from the rows of the first given array whose first dimension is that count (``C+1``
    gives C + 1 rows); a count no given array shows is 0 (an older version's sidecar)."""
    counts: dict[str, int] = {}
    for a in spec.arrays:
        given = arrays.get(a.name)
        if given is None or given.ndim == 0:
            continue
        term = a.shape[0]
        assert isinstance(term, str)
        symbol, _, extra = term.partition("+")
        counts.setdefault(symbol, len(given) - int(extra or 0))
    return {c.symbol: counts.get(c.symbol, 0) for c in spec.counts}
