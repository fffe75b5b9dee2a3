"""Millard2012EquilibriumMuscle's muscle curves, built from their properties
exactly as OpenSim builds them (OpenSim/Actuators/ActiveForceLengthCurve.cpp,
FiberForceLengthCurve.cpp, TendonForceLengthCurve.cpp, ForceVelocityCurve.cpp,
and OpenSim/Common/SmoothSegmentedFunctionFactory.cpp).

Arguments and values are dimensionless: normalized fiber length (l / l_o),
normalized tendon length (l_t / l_s), normalized fiber velocity
(v / (v_max l_o)), and force multipliers (F / F_iso).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Mapping

import numpy as np

from muscleopt.mechanics.bezier import SmoothSegmentedCurve, corner_control_points, scale_curviness

_ROOT_EPS = np.sqrt(np.finfo(float).eps)
# The curves are immutable and most muscles of a model share their properties:
# each distinct curve is built once (a Bezier fit costs ~1 ms).
_built_once = lru_cache(maxsize=1024)


@_built_once
def fiber_active_force_length_curve(min_norm_active_fiber_length=0.47 - 0.0259,
                                    transition_norm_fiber_length=0.73,
                                    max_norm_active_fiber_length=1.8123,
                                    shallow_ascending_slope=0.8616,
                                    minimum_value=0.1) -> SmoothSegmentedCurve:
    """ActiveForceLengthCurve (defaults from its constructProperties):
    SmoothSegmentedFunctionFactory::createFiberActiveForceLengthCurve with
    optimal length 1 and curviness 1, five corners."""
    x0, x1, x2, x3 = (min_norm_active_fiber_length, transition_norm_fiber_length, 1.0,
                      max_norm_active_fiber_length)
    ylow, dydx = minimum_value, shallow_ascending_slope
    if not (x0 >= 0 and x1 > x0 + _ROOT_EPS and x2 > x1 + _ROOT_EPS and x3 > x2 + _ROOT_EPS):
        raise ValueError("need 0 <= min active < transition < 1 < max active fiber length")
    if ylow < 0:
        raise ValueError("minimum_value must be >= 0")
    if not 0 < dydx < (1 - ylow) / (x2 - x1):
        raise ValueError("shallow_ascending_slope out of range")
    c = scale_curviness(1.0)
    x_delta = 0.05 * x2  # half the shoulder width
    xs = x2 - x_delta
    y0, dydx0 = 0.0, 0.0
    y1 = 1 - dydx * (xs - x1)
    dydx01 = 1.25 * (y1 - y0) / (x1 - x0)
    x01 = x0 + 0.5 * (x1 - x0)
    y01 = y0 + 0.5 * (y1 - y0)
    x1s = x1 + 0.5 * (xs - x1)
    y1s = y1 + 0.5 * (1 - y1)
    dydx1s = dydx
    y2, dydx2 = 1.0, 0.0
    dydx3 = 0.0
    x23 = (x2 + x_delta) + 0.5 * (x3 - (x2 + x_delta))
    y23 = y2 + 0.5 * (0.0 - y2)
    dydx23 = (0.0 - y2) / ((x3 - x_delta) - (x2 + x_delta))
    corners = [
        corner_control_points(x0, ylow, dydx0, x01, y01, dydx01, c),
        corner_control_points(x01, y01, dydx01, x1s, y1s, dydx1s, c),
        corner_control_points(x1s, y1s, dydx1s, x2, y2, dydx2, c),
        corner_control_points(x2, y2, dydx2, x23, y23, dydx23, c),
        corner_control_points(x23, y23, dydx23, x3, ylow, dydx3, c),
    ]
    return SmoothSegmentedCurve(np.array([p[0] for p in corners]), np.array([p[1] for p in corners]),
                                x0, x3, ylow, ylow, 0.0, 0.0)


@_built_once
def fiber_force_length_curve(strain_at_zero_force=0.0, strain_at_one_norm_force=0.7,
                             stiffness_at_low_force=None, stiffness_at_one_norm_force=None,
                             curviness=None) -> SmoothSegmentedCurve:
    """FiberForceLengthCurve (passive fiber force vs normalized fiber length).
    The three optional properties are used only when all are given; when all
    are absent OpenSim uses k_iso = 2/(e1 - e0), k_low = 0.2, curviness 0.75
    (FiberForceLengthCurve::ensureCurveUpToDate)."""
    e_zero, e_iso = strain_at_zero_force, strain_at_one_norm_force
    optional = (stiffness_at_low_force, stiffness_at_one_norm_force, curviness)
    if all(v is None for v in optional):
        k_low, k_iso, curviness = 0.2, 2.0 / (e_iso - e_zero), 0.75
    elif any(v is None for v in optional):
        raise ValueError("stiffness_at_low_force, stiffness_at_one_norm_force and curviness "
                         "must all be given or all be absent")
    else:
        k_low, k_iso = stiffness_at_low_force, stiffness_at_one_norm_force
    if not e_iso > e_zero:
        raise ValueError("strain_at_one_norm_force must exceed strain_at_zero_force")
    if not k_iso > 1.0 / (e_iso - e_zero):
        raise ValueError("stiffness_at_one_norm_force must exceed 1/(e1 - e0)")
    if not 0 < k_low < 1.0 / (e_iso - e_zero):
        raise ValueError("stiffness_at_low_force out of range")
    if not 0 <= curviness <= 1:
        raise ValueError("curviness must be in [0, 1]")
    c = scale_curviness(curviness)
    x_zero, y_zero = 1 + e_zero, 0.0
    x_iso, y_iso = 1 + e_iso, 1.0
    delta_x = min(0.1 * (1.0 / k_iso), 0.1 * (x_iso - x_zero))
    x_low = x_zero + delta_x
    x_foot = x_zero + 0.5 * (x_low - x_zero)
    y_low = 0.0 + k_low * (x_low - x_foot)
    corners = [corner_control_points(x_zero, y_zero, 0.0, x_low, y_low, k_low, c),
               corner_control_points(x_low, y_low, k_low, x_iso, y_iso, k_iso, c)]
    return SmoothSegmentedCurve(np.array([p[0] for p in corners]), np.array([p[1] for p in corners]),
                                x_zero, x_iso, y_zero, y_iso, 0.0, k_iso)


@_built_once
def tendon_force_length_curve(strain_at_one_norm_force=0.049, stiffness_at_one_norm_force=None,
                              norm_force_at_toe_end=None, curviness=None) -> SmoothSegmentedCurve:
    """TendonForceLengthCurve (normalized tendon force vs normalized tendon
    length). Optional properties all given or all absent; when absent OpenSim
    uses k_iso = 1.375/e_iso, toe end force 2/3, curviness 0.5
    (TendonForceLengthCurve::ensureCurveUpToDate)."""
    e_iso = strain_at_one_norm_force
    optional = (stiffness_at_one_norm_force, norm_force_at_toe_end, curviness)
    if all(v is None for v in optional):
        k_iso, f_toe, curviness = 1.375 / e_iso, 2.0 / 3.0, 0.5
    elif any(v is None for v in optional):
        raise ValueError("stiffness_at_one_norm_force, norm_force_at_toe_end and curviness "
                         "must all be given or all be absent")
    else:
        k_iso, f_toe = stiffness_at_one_norm_force, norm_force_at_toe_end
    if not e_iso > 0:
        raise ValueError("strain_at_one_norm_force must be positive")
    if not 0 < f_toe < 1:
        raise ValueError("norm_force_at_toe_end must be in (0, 1)")
    if not k_iso > 1 / e_iso:
        raise ValueError("stiffness_at_one_norm_force must exceed 1/strain_at_one_norm_force")
    if not 0 <= curviness <= 1:
        raise ValueError("curviness must be in [0, 1]")
    c = scale_curviness(curviness)
    x0, y0, dydx0 = 1.0, 0.0, 0.0
    x_iso, y_iso = 1.0 + e_iso, 1.0
    y_toe = f_toe
    x_toe = (y_toe - 1) / k_iso + x_iso
    x_foot, y_foot = 1.0 + (x_toe - 1.0) / 10.0, 0.0
    y_toe_mid = 0.5 * y_toe
    x_toe_mid = (y_toe_mid - y_iso) / k_iso + x_iso
    dydx_toe_mid = (y_toe_mid - y_foot) / (x_toe_mid - x_foot)
    x_toe_ctrl = x_foot + 0.5 * (x_toe_mid - x_foot)
    y_toe_ctrl = y_foot + dydx_toe_mid * (x_toe_ctrl - x_foot)
    corners = [corner_control_points(x0, y0, dydx0, x_toe_ctrl, y_toe_ctrl, dydx_toe_mid, c),
               corner_control_points(x_toe_ctrl, y_toe_ctrl, dydx_toe_mid, x_toe, y_toe, k_iso, c)]
    return SmoothSegmentedCurve(np.array([p[0] for p in corners]), np.array([p[1] for p in corners]),
                                x0, x_toe, y0, y_toe, dydx0, k_iso)


@_built_once
def fiber_force_velocity_curve(concentric_slope_at_vmax=0.0, concentric_slope_near_vmax=0.25,
                               isometric_slope=5.0, eccentric_slope_at_vmax=0.0,
                               eccentric_slope_near_vmax=0.15,
                               max_eccentric_velocity_force_multiplier=1.4,
                               concentric_curviness=0.6,
                               eccentric_curviness=0.9) -> SmoothSegmentedCurve:
    """ForceVelocityCurve (force multiplier vs normalized fiber velocity,
    -1 at maximum shortening): createFiberForceVelocityCurve, four corners."""
    fmax_e = max_eccentric_velocity_force_multiplier
    dydx_c, dydx_near_c = concentric_slope_at_vmax, concentric_slope_near_vmax
    dydx_iso = isometric_slope
    dydx_e, dydx_near_e = eccentric_slope_at_vmax, eccentric_slope_near_vmax
    if not fmax_e > 1:
        raise ValueError("max_eccentric_velocity_force_multiplier must exceed 1")
    if not (0 <= dydx_c < 1 and 0 <= dydx_near_c < 1):
        raise ValueError("concentric slopes must be in [0, 1)")
    if not dydx_iso > (fmax_e - 1.0):
        raise ValueError("isometric_slope must exceed max_eccentric_multiplier - 1")
    if not (0 <= dydx_e < fmax_e - 1 and dydx_e <= dydx_near_e < fmax_e - 1):
        raise ValueError("eccentric slopes out of range")
    if not (0 <= concentric_curviness <= 1 and 0 <= eccentric_curviness <= 1):
        raise ValueError("curviness must be in [0, 1]")
    c_c, c_e = scale_curviness(concentric_curviness), scale_curviness(eccentric_curviness)
    x_c, y_c = -1.0, 0.0
    x_near_c = -0.9
    y_near_c = y_c + 0.5 * dydx_near_c * (x_near_c - x_c) + 0.5 * dydx_c * (x_near_c - x_c)
    x_iso, y_iso = 0.0, 1.0
    x_e, y_e = 1.0, fmax_e
    x_near_e = 0.9
    y_near_e = y_e + 0.5 * dydx_near_e * (x_near_e - x_e) + 0.5 * dydx_e * (x_near_e - x_e)
    corners = [
        corner_control_points(x_c, y_c, dydx_c, x_near_c, y_near_c, dydx_near_c, c_c),
        corner_control_points(x_near_c, y_near_c, dydx_near_c, x_iso, y_iso, dydx_iso, c_c),
        corner_control_points(x_iso, y_iso, dydx_iso, x_near_e, y_near_e, dydx_near_e, c_e),
        corner_control_points(x_near_e, y_near_e, dydx_near_e, x_e, y_e, dydx_e, c_e),
    ]
    return SmoothSegmentedCurve(np.array([p[0] for p in corners]), np.array([p[1] for p in corners]),
                                x_c, x_e, y_c, y_e, dydx_c, dydx_e)


# ---------------------------------------------------------------------------
# Curves from a muscle's property mapping (tag -> value, nested for curves).

_ACTIVE_TAGS = ("min_norm_active_fiber_length", "transition_norm_fiber_length",
                "max_norm_active_fiber_length", "shallow_ascending_slope", "minimum_value")
_FIBER_TAGS = ("strain_at_zero_force", "strain_at_one_norm_force", "stiffness_at_low_force",
               "stiffness_at_one_norm_force", "curviness")
_TENDON_TAGS = ("strain_at_one_norm_force", "stiffness_at_one_norm_force",
                "norm_force_at_toe_end", "curviness")
_VELOCITY_TAGS = ("concentric_slope_at_vmax", "concentric_slope_near_vmax", "isometric_slope",
                  "eccentric_slope_at_vmax", "eccentric_slope_near_vmax",
                  "max_eccentric_velocity_force_multiplier", "concentric_curviness",
                  "eccentric_curviness")


def curve_properties(properties: Mapping[str, Any], element: str, tags) -> dict[str, float]:
    """The numeric properties of a nested curve element (e.g.
    'ActiveForceLengthCurve'), leaving out absent ones so defaults apply. An
    empty element may come as '' or None."""
    nested = properties.get(element)
    if not isinstance(nested, Mapping):
        return {}
    values = {}
    for tag in tags:
        value = nested.get(tag)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            values[tag] = float(value)
        elif isinstance(value, np.ndarray) and value.size == 1:
            values[tag] = float(value.ravel()[0])
    return values


@dataclass(frozen=True)
class MillardCurves:
    """A Millard2012EquilibriumMuscle's four curves, as the muscle uses them."""

    active_force_length: SmoothSegmentedCurve
    fiber_force_length: SmoothSegmentedCurve
    tendon_force_length: SmoothSegmentedCurve
    force_velocity: SmoothSegmentedCurve
    min_norm_active_fiber_length: float
    minimum_value: float  # of the active force-length curve, after the model's adjustment


def millard_curves(properties: Mapping[str, Any], damped: bool, rigid_tendon: bool) -> MillardCurves:
    """The four curves of a Millard2012EquilibriumMuscle as the muscle uses
    them. Millard2012EquilibriumMuscle::extendFinalizeFromProperties changes
    the active force-length curve's minimum value: raised to at least 0.1 for
    the undamped elastic-tendon (classic Hill) model, set to 0 otherwise; and
    the force-velocity end slopes (irrelevant at zero velocity; kept as read)."""
    active = curve_properties(properties, "ActiveForceLengthCurve", _ACTIVE_TAGS)
    minimum_value = active.get("minimum_value", 0.1)
    if not rigid_tendon and not damped:
        minimum_value = max(minimum_value, 0.1)
    else:
        minimum_value = 0.0
    active["minimum_value"] = minimum_value
    velocity = curve_properties(properties, "ForceVelocityCurve", _VELOCITY_TAGS)
    if not rigid_tendon and not damped:
        near_c = velocity.get("concentric_slope_near_vmax", 0.25)
        near_e = velocity.get("eccentric_slope_near_vmax", 0.15)
        velocity["concentric_slope_at_vmax"] = max(velocity.get("concentric_slope_at_vmax", 0.0),
                                                   0.5 * near_c)
        velocity["eccentric_slope_at_vmax"] = max(velocity.get("eccentric_slope_at_vmax", 0.0),
                                                  0.5 * near_e)
    else:
        velocity["concentric_slope_at_vmax"] = min(velocity.get("concentric_slope_at_vmax", 0.0), 0.0)
        velocity["eccentric_slope_at_vmax"] = min(velocity.get("eccentric_slope_at_vmax", 0.0), 0.0)
    return MillardCurves(
        active_force_length=fiber_active_force_length_curve(**active),
        fiber_force_length=fiber_force_length_curve(
            **curve_properties(properties, "FiberForceLengthCurve", _FIBER_TAGS)),
        tendon_force_length=tendon_force_length_curve(
            **curve_properties(properties, "TendonForceLengthCurve", _TENDON_TAGS)),
        force_velocity=fiber_force_velocity_curve(**velocity),
        min_norm_active_fiber_length=active.get("min_norm_active_fiber_length", 0.47 - 0.0259),
        minimum_value=minimum_value,
    )
