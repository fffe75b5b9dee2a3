"""A small OpenSim 4 model with what the shared models never have, written by
the tests that need it: non-zero products of inertia on bodies turning about
axes that are not their principal ones, a massless body with inertia between
two massive ones, and a MovingPathPoint on a rotated PhysicalOffsetFrame.
Plus OpenSim 4.6 run in a subprocess on it (inverse dynamics, lengths and
moment arms), so no `<defaults>` or state is shared with the tests.

Units: metres, kilograms, radians, newtons.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

COORDINATES = ("shoulder_angle", "elbow_angle", "wrist_angle")

# Ixx Iyy Izz Ixy Ixz Iyz: every product different, so any two swapped differ.
UPPER_INERTIA = "0.031 0.012 0.027 0.0041 -0.0067 0.0023"
LINK_INERTIA = "0.011 0.019 0.014 0.0012 0.0021 -0.0033"  # on a body of mass 0
LOWER_INERTIA = "0.013 0.0045 0.0098 -0.0011 0.0016 0.00071"


def _offset(name, parent, translation, orientation):
    return (f'<PhysicalOffsetFrame name="{name}"><socket_parent>{parent}</socket_parent>'
            f"<translation>{translation}</translation><orientation>{orientation}</orientation>"
            "</PhysicalOffsetFrame>")


def _pin(name, coordinate, parent, child, parent_offset, child_offset, value_range):
    low, high = value_range
    return (f'<PinJoint name="{name}">'
            f"<socket_parent_frame>{parent}_offset</socket_parent_frame>"
            f"<socket_child_frame>{child}_offset</socket_child_frame>"
            f'<coordinates><Coordinate name="{coordinate}"><default_value>0</default_value>'
            f"<range>{low} {high}</range><clamped>false</clamped><locked>false</locked>"
            "</Coordinate></coordinates><frames>"
            + _offset(f"{parent}_offset", parent_offset[0], *parent_offset[1:])
            + _offset(f"{child}_offset", child_offset[0], *child_offset[1:])
            + "</frames></PinJoint>")


def _spline(x, y):
    return (f"<SimmSpline><x>{' '.join(map(str, x))}</x><y>{' '.join(map(str, y))}</y>"
            "</SimmSpline>")


def _muscle(name, points, force=600.0, fiber=0.1, tendon=0.2, pennation=0.1,
            applies_force=True, extra=""):
    return (f'<Thelen2003Muscle name="{name}">'
            f"<appliesForce>{str(applies_force).lower()}</appliesForce>"
            '<GeometryPath name="path"><PathPointSet><objects>' + "".join(points)
            + "</objects></PathPointSet></GeometryPath>"
            f"<max_isometric_force>{force}</max_isometric_force>"
            f"<optimal_fiber_length>{fiber}</optimal_fiber_length>"
            f"<tendon_slack_length>{tendon}</tendon_slack_length>"
            f"<pennation_angle_at_optimal>{pennation}</pennation_angle_at_optimal>"
            f"{extra}</Thelen2003Muscle>")


def _point(name, frame, location):
    return (f'<PathPoint name="{name}"><socket_parent_frame>{frame}</socket_parent_frame>'
            f"<location>{location}</location></PathPoint>")


MOVING_POINT = (
    '<MovingPathPoint name="flexor-moving">'
    "<socket_parent_frame>/bodyset/lower/rotated</socket_parent_frame>"
    "<socket_x_coordinate>/jointset/elbow/elbow_angle</socket_x_coordinate>"
    "<socket_y_coordinate>/jointset/elbow/elbow_angle</socket_y_coordinate>"
    "<socket_z_coordinate>/jointset/elbow/elbow_angle</socket_z_coordinate>"
    "<x_location>" + _spline([-1.6, -0.5, 0.4, 1.6], [0.03, 0.045, 0.05, 0.041]) + "</x_location>"
    "<y_location>" + _spline([-1.6, 0.0, 1.6], [-0.02, 0.01, 0.035]) + "</y_location>"
    "<z_location>" + _spline([-1.6, 1.6], [0.012, -0.018]) + "</z_location>"
    "</MovingPathPoint>")


def model_text(muscles: str | None = None, forces: str = "") -> str:
    """The model; ``muscles`` replaces its muscles, ``forces`` is appended to
    its ForceSet (actuators)."""
    if muscles is None:
        muscles = "".join([
            _muscle("flexor", [_point("flexor-o", "/bodyset/upper", "0.03 -0.06 0.01"), MOVING_POINT,
                               _point("flexor-i", "/bodyset/lower", "0.02 -0.18 0.01")]),
            _muscle("extensor", [_point("extensor-o", "/bodyset/upper", "-0.03 -0.1 -0.01"),
                                 _point("extensor-i", "/bodyset/lower", "-0.025 0.03 0.0")],
                    force=500.0, fiber=0.12, tendon=0.16),
            _muscle("wrist_flexor", [_point("wf-o", "/bodyset/link", "0.02 -0.01 0.02"),
                                     _point("wf-i", "/bodyset/lower", "0.03 -0.12 0.02")],
                    force=300.0, fiber=0.06, tendon=0.09, pennation=0.0),
            _muscle("wrist_extensor", [_point("we-o", "/bodyset/upper", "-0.02 -0.25 -0.02"),
                                       _point("we-i", "/bodyset/lower", "-0.03 -0.15 -0.02")],
                    force=300.0, fiber=0.07, tendon=0.11),
            _muscle("shoulder_flexor", [_point("sf-o", "/ground", "0.06 0.95 0.03"),
                                        _point("sf-i", "/bodyset/upper", "0.03 -0.1 0.01")],
                    force=900.0, fiber=0.1, tendon=0.05),
            _muscle("shoulder_extensor", [_point("se-o", "/ground", "-0.06 0.95 -0.03"),
                                          _point("se-i", "/bodyset/upper", "-0.03 -0.1 -0.01")],
                    force=900.0, fiber=0.1, tendon=0.05),
        ])
    joints = "".join([
        _pin("shoulder", "shoulder_angle", "ground", "upper", ("/ground", "0 1 0", "0.2 0.1 0"),
             ("/bodyset/upper", "0 0 0", "0 0 0"), (-1.5, 1.5)),
        _pin("elbow", "elbow_angle", "upper", "link", ("/bodyset/upper", "0.01 -0.3 0.02",
                                                       "0.1 0.3 0"),
             ("/bodyset/link", "0 0 0", "0 0 0"), (-1.6, 1.6)),
        _pin("wrist", "wrist_angle", "link", "lower", ("/bodyset/link", "0 -0.05 0.01",
                                                       "0.4 0 0.2"),
             ("/bodyset/lower", "0.005 0.01 0", "0 0.3 0"), (-1.2, 1.2)),
    ])
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="synthetic">
<gravity>0 -9.8066499999999994 0</gravity>
<Ground name="ground"/>
<BodySet name="bodyset"><objects>
<Body name="upper"><mass>2.5</mass><mass_center>0.01 -0.12 0.02</mass_center>
<inertia>{UPPER_INERTIA}</inertia></Body>
<Body name="link"><mass>0</mass><mass_center>0.01 0.02 0</mass_center><inertia>{LINK_INERTIA}</inertia></Body>
<Body name="lower"><mass>1.2</mass><mass_center>0.02 -0.1 0.01</mass_center><inertia>{LOWER_INERTIA}</inertia>
<components>{_offset("rotated", "..", "0.01 -0.05 0.02", "0.3 -0.5 0.8")}</components></Body>
</objects><groups/></BodySet>
<JointSet name="jointset"><objects>{joints}</objects><groups/></JointSet>
<ForceSet name="forceset"><objects>{muscles}{forces}</objects><groups/></ForceSet>
</Model>
</OpenSimDocument>
"""


def write_model(path: Path, muscles: str | None = None, forces: str = "") -> Path:
    path.write_text(model_text(muscles, forces))
    return path


_KINEMATICS = """
import sys
import numpy as np
import opensim
opensim.Logger.removeFileSink()
opensim.Logger.setLevelString("Error")
model_path, poses_path, out_path = sys.argv[1:4]
inputs = np.load(poses_path)
q, u, udot = inputs["q"], inputs["u"], inputs["udot"]
names = list(inputs["names"])
model = opensim.Model(model_path)
state = model.initSystem()
forces = model.getForceSet()
for i in range(forces.getSize()):
    forces.get(i).setAppliesForce(state, False)
coordinate_set = model.getCoordinateSet()
slot = {}
for name in names:
    state.setU(opensim.Vector(state.getNU(), 0.0))
    coordinate_set.get(name).setSpeedValue(state, 1.0)
    slot[name] = int(np.argmax([state.getU().get(k) for k in range(state.getNU())]))
solver = opensim.InverseDynamicsSolver(model)
muscles = model.getMuscles()
muscle_names = [muscles.get(i).getName() for i in range(muscles.getSize())]
tau = np.empty_like(q)
lengths = np.empty((q.shape[0], len(muscle_names)))
arms = np.empty((q.shape[0], len(muscle_names), len(names)))
for frame in range(q.shape[0]):
    vector = opensim.Vector(state.getNU(), 0.0)
    for j, name in enumerate(names):
        coordinate = coordinate_set.get(name)
        coordinate.setValue(state, float(q[frame, j]), False)
        coordinate.setSpeedValue(state, float(u[frame, j]))
        vector.set(slot[name], float(udot[frame, j]))
    model.realizeVelocity(state)
    result = solver.solve(state, vector)
    for j, name in enumerate(names):
        tau[frame, j] = result.get(slot[name])
    model.realizePosition(state)
    for m, muscle_name in enumerate(muscle_names):
        path = muscles.get(muscle_name).getGeometryPath()
        lengths[frame, m] = path.getLength(state)
        for j, name in enumerate(names):
            arms[frame, m, j] = path.computeMomentArm(state, coordinate_set.get(name))
np.savez(out_path, tau=tau, lengths=lengths, arms=arms, muscles=np.array(muscle_names))
"""


def opensim_kinematics(model: Path, q: np.ndarray, u: np.ndarray, udot: np.ndarray,
                       folder: Path) -> dict:
    """OpenSim 4.6's inverse dynamics (the model's forces off, gravity on),
    musculotendon lengths and moment arms at the poses, coordinates in
    COORDINATES order."""
    poses, out = folder / "poses.npz", folder / "opensim.npz"
    np.savez(poses, q=q, u=u, udot=udot, names=np.array(COORDINATES))
    done = subprocess.run([sys.executable, "-c", _KINEMATICS, str(model), str(poses), str(out)],
                          cwd=folder, capture_output=True, text=True, timeout=300)
    if done.returncode != 0:
        raise RuntimeError(f"OpenSim subprocess failed ({done.returncode}): {done.stderr[-2000:]}")
    with np.load(out) as data:
        return {key: data[key] for key in data.files}
