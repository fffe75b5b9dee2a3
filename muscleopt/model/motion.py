"""A table over time, as read from a motion or storage file (muscleopt.io.motion).

Units: seconds; values as in the file (``in_degrees`` says whether angles are in degrees).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np


@dataclass(frozen=True)
class Motion:
    """A table over time: ``time`` (N,), ``values`` (N, C), ``labels`` (C,)."""

    name: str
    time: np.ndarray
    labels: tuple[str, ...]
    values: np.ndarray
    in_degrees: bool = False
    header: Mapping[str, str] = field(default_factory=dict)
    file: str = ""

    def column(self, label: str) -> np.ndarray:
        return self.values[:, self.labels.index(label)]
