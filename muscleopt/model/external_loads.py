"""External loads as described by an OpenSim ExternalLoads file (read by
muscleopt.io.external_loads): each force's bodies and the columns of its data,
and the data interpolated over time as OpenSim's ExternalForce does.

Units: N, m, N m, s.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscleopt.model.motion import Motion
from muscleopt.model.splines import natural_spline


@dataclass(frozen=True)
class ExternalForce:
    name: str
    applied_to_body: str
    force_expressed_in_body: str
    point_expressed_in_body: str
    force_columns: tuple[int, ...]   # 3 column indices of the data, or ()
    point_columns: tuple[int, ...]
    torque_columns: tuple[int, ...]


@dataclass(frozen=True)
class ExternalLoads:
    file: str
    data: Motion
    forces: tuple[ExternalForce, ...]


def interpolate(data: Motion, columns: tuple[int, ...], time: np.ndarray) -> np.ndarray:
    """The columns at ``time`` (N, 3), interpolated as ExternalForce does."""
    values = data.values[:, list(columns)]
    if data.time.size == 1:
        return np.repeat(values, np.size(time), axis=0)
    if data.time.size < 4:
        return np.stack([np.interp(time, data.time, values[:, c]) for c in range(3)], axis=1)
    return natural_spline(data.time, values, 3)(time)
