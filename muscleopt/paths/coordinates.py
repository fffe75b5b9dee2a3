"""The coordinates that can move a muscle's path (dependent ones as they are)."""
from __future__ import annotations

from muscleopt.model.description import Model, Muscle
from muscleopt.model.topology import joints_between


def path_coordinates(model: Model, muscle: Muscle) -> list[str]:
    """The coordinates (dependent ones as they are) that can move the
    muscle's path: those of the joints between the bodies it touches (through
    their lowest common ancestor), distal joints first as the published tool
    lists them, then those of its conditional and moving path points."""
    # Insertion first, so that joints come distal first.
    bodies = [point.frame.body for point in reversed(muscle.path)]
    bodies += [model.wrap_objects[w.wrap_object].body for w in muscle.wraps]
    joints = {joint.name: joint for joint in model.joints}
    raw: list[str] = []
    for joint_name in joints_between(model, bodies):
        raw.extend(joints[joint_name].coordinates)
    for point in muscle.path:
        if point.coordinate:
            raw.append(point.coordinate)
        for entry in point.location_functions or ():
            if entry and entry[0]:
                raw.append(entry[0])
    return raw
