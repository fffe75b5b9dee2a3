"""The skeleton as a tree of 1-dof joints (a Pinocchio model's layout), and
forward kinematics over arrays of poses.

Each moving axis of a joint's spatial transform becomes one 1-dof joint
(prismatic along, or revolute about, its axis), as Pinocchio's
JointModelPrismaticUnaligned / RevoluteUnaligned; constant axes fold into
the placements. The configuration is therefore the vector of axis values
``f_i(coordinates)``, and ``configurations`` maps OpenSim coordinate values
(couplers applied) onto it.

``placements`` evaluates forward kinematics for many poses at once with
numpy, walking the joints; ``Skeleton.pin_model`` is the same tree as a
Pinocchio model (built when first asked for: the inverse dynamics' RNEA;
importing Pinocchio costs a `scale` ~0.05 s it does not need), and
``pinocchio.forwardKinematics`` on it gives the same result one pose at a
time (a test checks).

Units: metres, radians. Rotations (P, 3, 3) map body coordinates to world.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from muscleopt.errors import UserError
from muscleopt.model.description import Model, Transform, TransformAxis
from muscleopt.model.functions import Function


@dataclass(frozen=True)
class AxisDriver:
    """Configuration entry ``q[index] = function(coordinate)``."""

    index: int
    coordinate: str
    function: Function


@dataclass(frozen=True)
class Skeleton:
    model: Model
    drivers: tuple[AxisDriver, ...]
    body_joint: Mapping[str, int]  # body -> Pinocchio joint it moves with
    body_offset: Mapping[str, Transform]  # body frame in that joint's frame
    coordinate_names: tuple[str, ...]  # column order of coordinate arrays
    # Joint table for the vectorized walk (index = joint id, Pinocchio's: 0 the universe).
    joint_names: tuple[str, ...]  # "<joint>/<axis>"
    parents: np.ndarray
    joint_rotation: np.ndarray  # (njoints, 3, 3) placement in parent joint frame
    joint_translation: np.ndarray  # (njoints, 3)
    joint_axis: np.ndarray  # (njoints, 3)
    joint_revolute: np.ndarray  # (njoints,) bool: revolute, else prismatic
    # The walk's steps (index = joint id; 0 unused) and each body's
    # (joint, offset rotation, offset translation); identity/zero constants
    # are None, so the walk skips them.
    steps: tuple = ()
    body_steps: Mapping[str, tuple] = None  # type: ignore[assignment]
    memo: dict = field(default_factory=dict, compare=False, repr=False)  # per muscle list

    @property
    def nq(self) -> int:
        return self.parents.size - 1  # one entry a 1-dof joint

    @property
    def idx_qs(self) -> tuple[int, ...]:
        """Each joint's configuration entry (Pinocchio's idx_qs: 0 for the universe)."""
        return (0, *range(self.parents.size - 1))

    @property
    def pin_model(self):
        """The tree as a ``pinocchio.Model`` (joints and body frames; no inertias)."""
        if "pin_model" not in self.memo:
            self.memo["pin_model"] = _pinocchio_model(self)
        return self.memo["pin_model"]


def _pinocchio_model(skeleton: Skeleton):
    import pinocchio as pin

    pin_model = pin.Model()
    pin_model.name = skeleton.model.name
    for j in range(1, skeleton.parents.size):
        axis = skeleton.joint_axis[j]
        joint_model = (pin.JointModelRevoluteUnaligned(axis) if skeleton.joint_revolute[j]
                       else pin.JointModelPrismaticUnaligned(axis))
        pin_model.addJoint(int(skeleton.parents[j]), joint_model,
                           pin.SE3(skeleton.joint_rotation[j], skeleton.joint_translation[j]),
                           skeleton.joint_names[j])
    for body, joint in skeleton.body_joint.items():
        if body == skeleton.model.ground:
            continue
        offset = skeleton.body_offset[body]
        pin_model.addFrame(pin.Frame(body, joint, joint, pin.SE3(offset.rotation,
                                                                 offset.translation),
                                     pin.FrameType.BODY))
    return pin_model


def _axis_transform(axis: TransformAxis, value: float) -> Transform:
    if axis.kind == "translation":
        return Transform(np.eye(3), axis.axis * value)
    return Transform(_rotation(axis.axis[None, :], np.array([value]))[0], np.zeros(3))


def build_skeleton(model: Model) -> Skeleton:
    body_joint = {model.ground: 0}
    body_offset = {model.ground: Transform()}
    drivers: list[AxisDriver] = []
    # Joint 0 is the universe (the ground), as in Pinocchio.
    names, parents = ["universe"], [0]
    rotations, translations = [np.eye(3)], [np.zeros(3)]
    axes, revolute = [np.zeros(3)], [False]
    for joint in model.joints:
        parent_id = body_joint[joint.parent.body]
        placement = body_offset[joint.parent.body].compose(joint.parent.offset)
        # Translations act along axes of the parent frame F and commute: fold the
        # constant ones first, then the moving ones; rotations follow, body-fixed.
        constant = np.zeros(3)
        for axis in joint.translations:
            if axis.function.is_constant():
                constant += axis.axis * float(axis.function())
        placement = placement.compose(Transform(np.eye(3), constant))
        for axis in (*[a for a in joint.translations if not a.function.is_constant()],
                     *joint.rotations):
            if axis.function.is_constant():
                placement = placement.compose(_axis_transform(axis, float(axis.function())))
                continue
            if len(axis.coordinates) != 1:
                raise UserError(f"{joint.source}: axis {axis.name} must depend on one coordinate")
            names.append(f"{joint.name}/{axis.name}")
            parents.append(parent_id)
            rotations.append(np.array(placement.rotation, dtype=float))
            translations.append(np.array(placement.translation, dtype=float))
            axes.append(np.array(axis.axis, dtype=float))
            revolute.append(axis.kind != "translation")
            parent_id = len(names) - 1
            drivers.append(AxisDriver(parent_id - 1, axis.coordinates[0], axis.function))
            placement = Transform()
        body_joint[joint.child.body] = parent_id
        body_offset[joint.child.body] = placement.compose(joint.child.offset.inverse())
    njoints = len(names)
    rotation, translation = np.array(rotations), np.array(translations)
    axes, revolute, parents = np.array(axes), np.array(revolute), np.array(parents)
    steps = [None] + [_Step(int(parents[j]), j - 1, _unless(rotation[j], np.eye(3)),
                            _unless(translation[j], np.zeros(3)), bool(revolute[j]),
                            *_aligned(axes[j]), axes[j].copy())
                      for j in range(1, njoints)]
    body_steps = {body: (body_joint[body], _unless(offset.rotation, np.eye(3)),
                         _unless(offset.translation, np.zeros(3)))
                  for body, offset in body_offset.items()}
    return Skeleton(model, tuple(drivers), body_joint, body_offset,
                    tuple(model.coordinates), tuple(names), parents, rotation, translation,
                    axes, revolute, tuple(steps), body_steps)



@dataclass(frozen=True)
class _Step:
    """One joint of the forward-kinematics walk."""

    parent: int
    q: int  # its configuration entry
    rotation: np.ndarray | None  # placement in the parent joint's frame; None: identity
    translation: np.ndarray | None  # None: zero
    revolute: bool
    along: int  # the axis is sign * e_along (-1: a general axis)
    sign: float
    axis: np.ndarray


def _unless(value: np.ndarray, neutral: np.ndarray):
    value = np.array(value, dtype=float)
    return None if np.array_equal(value, neutral) else value


def _aligned(axis: np.ndarray) -> tuple[int, float]:
    """(k, sign) when ``axis`` is exactly sign * e_k, else (-1, 1.0)."""
    nonzero = np.flatnonzero(axis)
    if nonzero.size == 1 and abs(axis[nonzero[0]]) == 1.0:
        return int(nonzero[0]), float(axis[nonzero[0]])
    return -1, 1.0


def coordinate_values(skeleton: Skeleton, given: Mapping[str, np.ndarray] | None = None,
                      count: int | None = None) -> np.ndarray:
    """Full (P, n_coordinates) coordinate values: ``given`` ones as passed,
    others at their default, dependent coordinates from their couplers. Locked
    coordinates keep their default value (OpenSim ignores values set on them)."""
    model = skeleton.model
    given = dict(given or {})
    if count is None:
        count = max((np.size(v) for v in given.values()), default=1)
    values = np.empty((count, len(skeleton.coordinate_names)))
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    for name, coordinate in model.coordinates.items():
        column = given.get(name)
        if column is None or coordinate.locked:
            values[:, index[name]] = coordinate.default_value
        else:
            values[:, index[name]] = np.broadcast_to(np.asarray(column, dtype=float), (count,))
    for coupler in model.couplers:
        independent = values[:, index[coupler.independents[0]]]
        values[:, index[coupler.dependent]] = coupler.function(independent)
    return values


def configurations(skeleton: Skeleton, coordinates: np.ndarray, joints=None) -> np.ndarray:
    """Pinocchio configurations (P, nq) for full coordinate values (P, n_coordinates).
    With ``joints``, only the entries of those and their ancestors (others 0).
    Each distinct (function, coordinate) is evaluated once, and on one value
    when the coordinate has the same value in every pose (a design's fixed
    coordinates)."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    q = np.zeros((coordinates.shape[0], skeleton.nq))
    wanted = None
    if joints is not None:
        wanted = {skeleton.idx_qs[j] for j in ancestor_joints(skeleton, joints)}
    same = _same_in_every_pose(coordinates)
    done: dict = {}
    for driver in skeleton.drivers:
        if wanted is not None and driver.index not in wanted:
            continue
        key = (id(driver.function), driver.coordinate)
        if key in done:
            q[:, driver.index] = q[:, done[key]]
            continue
        column = index[driver.coordinate]
        q[:, driver.index] = driver.function(coordinates[:1 if same[column] else None, column])
        done[key] = driver.index
    return q


def axis_slopes(skeleton: Skeleton, coordinates: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """df_i/dc (P, nq) of every axis function at the coordinate values
    (P, n_coordinates): central differences, ``step`` (errors ~1e-10
    relative for the splines of the shared models, exact for linear
    functions up to round-off)."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    slope = np.zeros((coordinates.shape[0], skeleton.nq))
    for driver in skeleton.drivers:
        value = coordinates[:, index[driver.coordinate]]
        slope[:, driver.index] = (driver.function(value + step)
                                  - driver.function(value - step)) / (2 * step)
    return slope


def _rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (P, 3, 3) by ``angle`` (P,) about unit ``axis`` (3,) or (P, 3)."""
    axis = np.broadcast_to(axis, angle.shape + (3,))
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    return np.stack([
        np.stack([t * x * x + c, t * x * y - s * z, t * x * z + s * y], -1),
        np.stack([t * x * y + s * z, t * y * y + c, t * y * z - s * x], -1),
        np.stack([t * x * z - s * y, t * y * z + s * x, t * z * z + c], -1),
    ], -2)


# The walk works on poses-last arrays: rotations (3, 3, n), translations (3, n),
# n = P or 1 (a placement that is the same in every pose, computed once and
# broadcast). Its arithmetic is elementwise numpy along the pose axis: no BLAS
# (whose blocking would make a pose's last bits depend on how many poses share
# the call), no stacked 3x3 matmul (one BLAS call a pose), and numpy's inner
# loops run over the poses. Sums run over the inner index in order; terms with
# a zero constant factor are skipped.

def rotate(rotation: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """``rotation @ vector``: (3, n) for poses-last rotations (3, 3, n) and a constant (3,)."""
    result = None
    for m in np.flatnonzero(vector):
        term = rotation[:, m] * vector[m]
        result = term if result is None else np.add(result, term, out=result)
    return np.zeros(rotation.shape[::2]) if result is None else result


def compose(rotation: np.ndarray, constant: np.ndarray) -> np.ndarray:
    """``rotation @ constant``: (3, 3, n) for poses-last rotations (3, 3, n) and a constant (3, 3)."""
    result = np.empty(rotation.shape)
    for k in range(3):
        column = result[:, k]
        terms = np.flatnonzero(constant[:, k])
        if terms.size == 0:
            column[...] = 0.0
            continue
        np.multiply(rotation[:, terms[0]], constant[terms[0], k], out=column)
        for m in terms[1:]:
            column += rotation[:, m] * constant[m, k]
    return result


def _spin(base: np.ndarray, step: "_Step", angle: np.ndarray) -> np.ndarray:
    """base @ R(axis, angle), poses last; about a frame axis only two columns mix."""
    count = max(base.shape[-1], angle.size)
    out = np.empty((3, 3, count))
    if step.along < 0:
        turn = _rotation(step.axis, angle)
        for k in range(3):
            column = out[:, k]
            np.multiply(base[:, 0], turn[:, 0, k], out=column)
            column += base[:, 1] * turn[:, 1, k]
            column += base[:, 2] * turn[:, 2, k]
        return out
    c = np.cos(angle)
    s = np.sin(angle)
    a = step.along
    u, v = (a + 1) % 3, (a + 2) % 3  # R_a(angle) e_u = c e_u + s e_v
    out[:, a] = base[:, a]
    term = base[:, v] * s
    if step.sign < 0:  # R_-a(angle) = R_a(-angle): s enters with the other sign
        np.multiply(base[:, u], c, out=out[:, u])
        out[:, u] -= term
        np.multiply(base[:, v], c, out=out[:, v])
        np.multiply(base[:, u], s, out=term)
        out[:, v] += term
        return out
    np.multiply(base[:, u], c, out=out[:, u])
    out[:, u] += term
    np.multiply(base[:, v], c, out=out[:, v])
    np.multiply(base[:, u], s, out=term)
    out[:, v] -= term
    return out


def ancestor_joints(skeleton: Skeleton, joints) -> list[int]:
    """``joints`` and all their ancestors (not the universe), parents first."""
    needed = set()
    for j in joints:
        while j > 0 and j not in needed:
            needed.add(j)
            j = int(skeleton.parents[j])
    return sorted(needed)  # Pinocchio numbers parents before children


def _same_in_every_pose(values: np.ndarray) -> np.ndarray:
    """Which columns of ``values`` (P, n) have one value in every pose (n,)."""
    return (values == values[:1]).all(axis=0)


def walk(skeleton: Skeleton, q: np.ndarray, joints=None) -> tuple[list, list]:
    """Poses-last world placements of the joints: lists by joint id of
    rotations (3, 3, n) and translations (3, n), n = P, or 1 where the
    placement is the same in every pose (its ancestors' configuration entries
    are). With ``joints``, only those and their ancestors (others None)."""
    njoints = skeleton.parents.size
    rotation: list = [None] * njoints
    translation: list = [None] * njoints
    rotation[0] = np.eye(3)[:, :, None]
    translation[0] = np.zeros((3, 1))
    order = range(1, njoints) if joints is None else ancestor_joints(skeleton, joints)
    same = _same_in_every_pose(q)
    for j in order:
        step = skeleton.steps[j]
        parent_rotation = rotation[step.parent]
        offset = translation[step.parent]
        if step.translation is not None:
            offset = offset + rotate(parent_rotation, step.translation)
        base = parent_rotation if step.rotation is None else compose(parent_rotation, step.rotation)
        value = q[:1 if same[step.q] else None, step.q]
        if step.revolute:
            rotation[j] = _spin(base, step, value)
            translation[j] = offset
            continue
        rotation[j] = base
        along = (base[:, step.along] * (value * step.sign) if step.along >= 0
                 else rotate(base, step.axis) * value)
        translation[j] = offset + along
    return rotation, translation


def _in_poses(array: np.ndarray, count: int) -> np.ndarray:
    """A poses-last array (..., n) as (count, ...), contiguous."""
    result = np.empty((count,) + array.shape[:-1])
    result[...] = np.moveaxis(array, -1, 0)
    return result


def joint_placements(skeleton: Skeleton, q: np.ndarray, joints=None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """World placement of the Pinocchio joint frames: rotations (njoints, P, 3, 3)
    and translations (njoints, P, 3). With ``joints``, only those and their
    ancestors are computed (the others are left undefined)."""
    count = q.shape[0]
    njoints = skeleton.parents.size
    rotations, translations = walk(skeleton, q, joints)
    rotation = np.empty((njoints, count, 3, 3))
    translation = np.empty((njoints, count, 3))
    for j in range(njoints):
        if rotations[j] is not None:
            rotation[j] = np.moveaxis(rotations[j], -1, 0)
            translation[j] = translations[j].T
    return rotation, translation


def body_frames(skeleton: Skeleton, rotations, translations, bodies
                ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Poses-last world placement (rotation (3, 3, n), translation (3, n)) of
    ``bodies`` from their joints' (``walk``'s lists, or poses-last views)."""
    result = {}
    for body in bodies:
        j, offset_rotation, offset_translation = skeleton.body_steps[body]
        rotation, translation = rotations[j], translations[j]
        if offset_translation is not None:
            translation = translation + rotate(rotation, offset_translation)
        if offset_rotation is not None:
            rotation = compose(rotation, offset_rotation)
        result[body] = (rotation, translation)
    return result


def poses_last(placements, bodies) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Views (3, 3, P), (3, P) of the ``bodies``' placements (P, 3, 3), (P, 3)."""
    return {b: (np.moveaxis(placements[b][0], 0, -1), placements[b][1].T) for b in bodies}


def body_placements(skeleton: Skeleton, q: np.ndarray, bodies=None
                    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World placement (rotation (P,3,3), translation (P,3)) of each body."""
    bodies = list(bodies if bodies is not None else skeleton.body_joint)
    rotations, translations = walk(skeleton, q, [skeleton.body_joint[b] for b in bodies])
    frames = body_frames(skeleton, rotations, translations, bodies)
    count = q.shape[0]
    return {b: (_in_poses(r, count), _in_poses(t, count)) for b, (r, t) in frames.items()}


def bodies_on_joints(skeleton: Skeleton, placements, bodies
                     ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """World placement of ``bodies`` from their joints' ``placements``
    (joint_placements' rotations and translations)."""
    rotation, translation = placements
    count = rotation.shape[1]
    joints = {skeleton.body_joint[b] for b in bodies}
    rotations = {j: np.moveaxis(rotation[j], 0, -1) for j in joints}
    translations = {j: translation[j].T for j in joints}
    frames = body_frames(skeleton, rotations, translations, bodies)
    return {b: (_in_poses(r, count), _in_poses(t, count)) for b, (r, t) in frames.items()}
