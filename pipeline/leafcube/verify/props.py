"""Replay of recorded static-prop lighting (a trace's ``prop`` field, :mod:`leafcube.verify.trace`).

A client records each prop's lighting as it holds it (``LookupRecorder.recordProps``): a lookup at the prop's
lighting origin tagged with the prop's index. Replay rebuilds the BSP's own props (:mod:`leafcube.reference.props`
over the sidecar arrays built from the BSP, never the client's sidecar) and checks that each tagged lookup names
a prop the map has and was made at exactly that prop's lighting origin (the stored float32 point, widened): a
client that lit a prop at its origin, at a bounding-box centre or at a stale sidecar's point fails here. The
lookup itself (leaf, lit, cube, lights, folded cube) is then checked as every other lookup is
(:func:`leafcube.verify.replay.compare`), so a prop's recorded lighting must equal ``leafcube props`` there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from leafcube.reference.props import static_props
from leafcube.sidecar.arrays import SidecarArrays
from leafcube.verify.trace import Trace

PROP_STAGE: Final = "prop"  # the report's stage of a prop lookup made elsewhere than the prop's lighting origin


@dataclass(frozen=True)
class PropCheck:
    """The prop records of a trace against the BSP's props: ``bad`` bool [N] (a prop record that names no prop
    of the map or was made elsewhere than its lighting origin; False for plain lookups), ``expected`` float64
    [N, 3] (each prop record's lighting origin by the BSP; NaN for plain lookups and unknown props) and
    ``props`` R, the map's prop count."""

    bad: np.ndarray
    expected: np.ndarray
    props: int

    def expected_position(self, i: int) -> list[float] | None:
        """Lookup ``i``'s expected position (its prop's lighting origin), None when it has none."""
        point = self.expected[i]
        return None if not np.all(np.isfinite(point)) else [float(v) for v in point]


def check_props(arrays: SidecarArrays, trace: Trace) -> PropCheck | None:
    """The trace's prop records checked against ``arrays`` (built from the BSP); None without prop records."""
    if trace.prop is None:
        return None
    origins = static_props(arrays).lighting_origin
    count = len(origins)
    prop = trace.prop.astype(np.int64)
    tagged = prop >= 0
    known = tagged & (prop < count)
    expected = np.full((trace.count, 3), np.nan)
    expected[known] = origins[prop[known]]
    at_origin = np.zeros(trace.count, dtype=bool)
    at_origin[known] = np.all(trace.positions[known] == expected[known], axis=1)
    return PropCheck(bad=tagged & ~at_origin, expected=expected, props=count)
