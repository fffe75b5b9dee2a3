"""The model's passive joint moments at given poses.

    M_q = sum_m F_pe(l_m / l_o) F_iso cos(alpha) r_{m,q}

the passive fiber force along the tendon of each muscle times its moment arm
about coordinate q (OpenSim's Muscle.computeMomentArm). The fiber is at the
static equilibrium of zero activation, clamped as each muscle type clamps it
(Millard2012Equilibrium and Thelen2003: their minimum_activation, 0.01 by
default), with the tendon compliant as the model has it; with ``rigid_tendon``
every tendon is at its slack length. Coordinates the poses do not give stay at
their default, dependent ones follow their couplers.

The geometry (musculotendon lengths, moment arms) does not depend on the
passive parameters, so it is computed once (``passive_geometry``) and the
forces many times during a fit (``passive_fiber_forces``).

Units: metres, radians, newtons, newton-metres.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
from muscleopt.mechanics import equilibrate_mechanics, mechanics_of
from muscleopt.mechanics.properties import number
from muscleopt.model.description import Model
from muscleopt.paths.moment_arms import moment_arms, structural_coordinates

# Zero activation, raised by each muscle type's own clamp (activation_bounds).
PASSIVE_ACTIVATION = 0.0


def passive_activation(muscle) -> float:
    """The activation OpenSim's equilibrium uses when set to 0: Thelen2003's
    activation model clamps to the file's minimum_activation (default 0.01;
    MuscleFirstOrderActivationDynamicModel::clampActivation), which
    muscleopt's Thelen mechanics leave unclamped; Millard2012's clamp is in
    its mechanics (activation_bounds)."""
    if muscle.type == "Thelen2003Muscle":
        return min(max(number(muscle.properties, "minimum_activation", 0.01), 0.0), 1.0)
    return PASSIVE_ACTIVATION


@dataclass(frozen=True)
class PassiveGeometry:
    """The paths at the data poses: ``lengths`` (P, M) musculotendon lengths
    and ``moment_arms`` (P, M, C) of ``muscles`` about ``coordinates``."""

    muscles: tuple[str, ...]
    coordinates: tuple[str, ...]
    lengths: np.ndarray
    moment_arms: np.ndarray


def spanning_muscles(model: Model, coordinates) -> tuple[str, ...]:
    """The muscles whose length can change with any of ``coordinates``, in model order."""
    skeleton = build_skeleton(model)
    wanted = set(coordinates)
    return tuple(name for name in model.muscles
                 if structural_coordinates(skeleton, name) & wanted)


def passive_geometry(model: Model, poses: Mapping[str, np.ndarray], coordinates,
                     muscles=None) -> PassiveGeometry:
    """Lengths and moment arms (OpenSim's computeMomentArm, also where a
    muscle does not span a coordinate) about ``coordinates`` at ``poses`` (coordinate
    name -> (P,) values; the others at their default) of ``muscles`` (default:
    every muscle spanning one of ``coordinates``)."""
    skeleton = build_skeleton(model)
    coordinates = tuple(coordinates)
    names = spanning_muscles(model, coordinates) if muscles is None else tuple(muscles)
    count = len(next(iter(poses.values()))) if poses else 0
    values = coordinate_values(skeleton, poses, count)
    # OpenSim's computeMomentArm also about coordinates a muscle does not
    # span (see moment_arms): the passive moments are OpenSim's.
    arms = moment_arms(skeleton, values, names, coordinates, spanned_only=False)
    return PassiveGeometry(names, coordinates, arms.lengths.reshape(count, len(names)),
                           arms.values)


def muscle_mechanics(muscle, override: Mapping | None = None, rigid_tendon: bool = False):
    """The mechanics of ``muscle`` with ``override`` (as mechanics_of takes
    it; a nested curve mapping replaces only the tags it gives), and with the
    tendon made rigid when asked."""
    override = dict(override or {})
    properties = override.pop("properties", None)
    if properties:
        merged = {}
        for tag, value in properties.items():
            own = muscle.properties.get(tag)
            merged[tag] = ({**own, **value} if isinstance(value, Mapping) and isinstance(own, Mapping)
                           else value)
        override["properties"] = merged
    mechanics = mechanics_of(muscle, **override)
    if rigid_tendon and mechanics.tendon_force_length is not None:
        mechanics = dataclasses.replace(mechanics, tendon_force_length=None)
    return mechanics


def passive_force_along_tendon(mechanics, lengths: np.ndarray,
                               activation: float = PASSIVE_ACTIVATION) -> np.ndarray:
    """F_pe(l~m) F_iso cos(alpha) (N) at musculotendon lengths (P,), the fiber
    at its equilibrium of ``activation`` (passive_activation)."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        state = equilibrate_mechanics(mechanics, lengths, activation)
        passive = mechanics.passive_force_length(state.normalized_fiber_length)
    return passive * mechanics.max_isometric_force * np.cos(state.pennation_angle)


def passive_fiber_forces(model: Model, geometry: PassiveGeometry,
                         overrides: Mapping[str, Mapping] | None = None,
                         rigid_tendon: bool = False, muscles=None) -> np.ndarray:
    """(P, M') passive fiber forces along the tendon (N) of ``muscles``
    (default every muscle of ``geometry``), each with its override (muscle
    name -> mechanics_of overrides)."""
    overrides = overrides or {}
    names = geometry.muscles if muscles is None else tuple(muscles)
    index = {name: m for m, name in enumerate(geometry.muscles)}
    columns = [passive_force_along_tendon(
        muscle_mechanics(model.muscles[name], overrides.get(name), rigid_tendon),
        geometry.lengths[:, index[name]], passive_activation(model.muscles[name]))
        for name in names]
    return np.column_stack(columns) if columns else np.zeros((geometry.lengths.shape[0], 0))


def passive_moments(geometry: PassiveGeometry, forces: np.ndarray) -> np.ndarray:
    """(P, C) passive joint moments (N m, or N about a translational coordinate)."""
    return np.einsum("pm,pmc->pc", forces, geometry.moment_arms)


def model_passive_moments(model: Model, poses: Mapping[str, np.ndarray], coordinates,
                          overrides=None, rigid_tendon: bool = False) -> np.ndarray:
    """(P, C) passive moments about ``coordinates`` at ``poses``, in one call."""
    geometry = passive_geometry(model, poses, coordinates)
    return passive_moments(geometry, passive_fiber_forces(model, geometry, overrides,
                                                          rigid_tendon))
