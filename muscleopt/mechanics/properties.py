"""Typed values of a muscle's properties (Muscle.properties, as the readers
give them), with OpenSim's default for a property the file leaves out: the
helpers every muscle type's builder uses.

Units: metres, radians, newtons.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any, Mapping

import numpy as np


def number(properties: Mapping[str, Any], tag: str, default: float) -> float:
    """The number ``tag``, or ``default`` when absent or empty."""
    value = properties.get(tag, default)
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.ravel()[0]
    if isinstance(value, str) and not value.strip():
        return float(default)  # an empty element: OpenSim's default
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise ValueError(f"<{tag}> must be a number, got {value!r}")
    return float(value)


def flag(properties: Mapping[str, Any], tag: str, default: bool) -> bool:
    """The true/false ``tag``, or ``default`` when absent or empty."""
    value = properties.get(tag, default)
    if isinstance(value, str) and not value.strip():
        return default
    if not isinstance(value, bool):
        raise ValueError(f"<{tag}> must be true or false, got {value!r}")
    return value


def function_property(properties: Mapping[str, Any], tag: str, default_knots):
    """A function-valued property, or OpenSim's default SimmSpline; None when
    absent and there is no default."""
    value = properties.get(tag)
    if callable(value):
        return value
    if default_knots is None:
        return None
    return _default_spline(default_knots)


@lru_cache(maxsize=None)
def _default_spline(knots):
    """OpenSim's default curve through ``knots`` ((x, y) tuples), fitted once:
    every equilibrium builds its muscle's mechanics, and the fit is most of it."""
    from muscleopt.model.functions import SimmSpline
    return SimmSpline.fit(*knots)


def common_parameters(muscle) -> dict:
    """The MuscleMechanics fields every muscle type takes from its description."""
    return dict(type=muscle.type, name=muscle.name,
                max_isometric_force=float(muscle.max_isometric_force),
                optimal_fiber_length=float(muscle.optimal_fiber_length),
                tendon_slack_length=float(muscle.tendon_slack_length),
                pennation_angle_at_optimal=float(muscle.pennation_angle_at_optimal))
