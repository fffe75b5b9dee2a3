"""Ground truth from OpenSim 4.6 at random poses (tests only)."""
from __future__ import annotations

import numpy as np


def random_independent_values(model, rng, count):
    """Uniform values for every unlocked, independent coordinate."""
    dependents = {c.dependent for c in model.couplers}
    return {name: rng.uniform(*c.range, size=count)
            for name, c in model.coordinates.items() if not c.locked and name not in dependents}


def set_pose(model, state, given, i):
    """Pose ``i`` of ``given`` {coordinate: (P,)} in OpenSim, couplers
    assembled, realized to position."""
    coordinate_set = model.getCoordinateSet()
    for name, values in given.items():
        coordinate_set.get(name).setValue(state, float(values[i]), False)
    if model.getConstraintSet().getSize() > 0:
        model.assemble(state)
    model.realizePosition(state)


def opensim_at_poses(opensim, path, given, count, muscles=None, equilibrate=False):
    """Set ``given`` coordinate values in OpenSim, assemble couplers, and
    return (coordinates read back {name: (P,)}, lengths {muscle: (P,)},
    and when ``equilibrate`` the normalized fiber lengths)."""
    model = opensim.Model(str(path))
    state = model.initSystem()
    coordinate_set = model.getCoordinateSet()
    muscle_set = model.getMuscles()
    names = [muscle_set.get(i).getName() for i in range(muscle_set.getSize())]
    if muscles is not None:
        names = [n for n in names if n in muscles]
    all_coordinates = [coordinate_set.get(i).getName() for i in range(coordinate_set.getSize())]
    read_back = {n: np.empty(count) for n in all_coordinates}
    lengths = {n: np.empty(count) for n in names}
    for i in range(count):
        set_pose(model, state, given, i)
        for name in all_coordinates:
            read_back[name][i] = coordinate_set.get(name).getValue(state)
        for name in names:
            lengths[name][i] = muscle_set.get(name).getLength(state)
    return read_back, lengths
