"""MuJoCo (MJCF) models with muscles, read through MuJoCo itself.

The file is compiled by the ``mujoco`` package (``MjSpec.from_file`` then
``compile``): MuJoCo resolves ``<include>``s, default classes, ``<frame>``s
and ``<compiler>`` settings, and computes a muscle's ``lengthrange`` when the
file leaves it unset (``mj_setLengthRange`` at compile time). Meshes are not
needed for lengths: when a mesh file is missing, the model is compiled again
without its mesh geoms and assets (noted in ``Model.unsupported``).

From the compiled model the reader builds muscleopt's description:

* the body tree, one muscleopt ``Joint`` per MuJoCo joint (a body with several
  joints gets intermediate frames named ``<body>/<joint>``, so each joint acts
  in the frame the previous ones left, as in ``mj_kinematics``); hinge and
  slide joints are coordinates (range, ``ref`` = qpos0 as default), ball and
  free joints are held at qpos0 and not sampled;
* equality constraints of type joint as couplers: joint1 - qpos0_1 =
  Σ polycoef_k (joint2 - qpos0_2)^k (``engine_core_constraint.c``);
* the muscles: actuators with gaintype and biastype muscle on a tendon or a
  joint, with MuJoCo's normalization (``mju_muscleGain``): L0 = (lr1 - lr0) /
  (range1 - range0) as ``optimal_fiber_length`` and LT = lr0 - range0 L0 as
  ``tendon_slack_length`` (muscleopt.mechanics.mujoco_muscle);
* lengths come from MuJoCo (``MujocoLengths``, ``Model.length_engine``): the
  actuator lengths, with every independent and coupled joint set.

Units: metres, radians, newtons (as MuJoCo's, for a model in SI units).
"""
from __future__ import annotations

import contextlib
import math
import os
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from muscleopt.errors import ModelError, UserError
from muscleopt.model.description import (Body, Coordinate, CoordinateCoupler, Frame, Joint,
                                         Model, Muscle, PathPoint, PathWrap, Source, Transform,
                                         TransformAxis, WrapObject, order_couplers)
from muscleopt.model.functions import Function

MJCF_FORMAT = "mjcf"
MUJOCO_MUSCLE = "MuJoCoMuscle"
INSTALL_HINT = "pip install 'muscleopt[mujoco]'"
# An unlimited hinge is sampled over one turn.
UNLIMITED_HINGE_RANGE = (-math.pi, math.pi)


def import_mujoco(path, needs: str = "reading MuJoCo (MJCF) models needs") -> Any:
    """The ``mujoco`` module, or one line saying how to install it."""
    try:
        import mujoco
    except ImportError:
        raise UserError(f"{path}: {needs} the mujoco package ({INSTALL_HINT})") from None
    return mujoco


@dataclass(frozen=True, eq=False)
class JointPolynomial(Function):
    """MuJoCo's joint coupling: y = y0 + c0 + c1 d + c2 d^2 + c3 d^3 + c4 d^4,
    d = x - x0 (x0, y0: the joints' qpos0)."""

    coefficients: tuple[float, ...]  # c0 .. c4
    independent_reference: float  # x0
    dependent_reference: float  # y0

    def __call__(self, x):
        difference = np.asarray(x, dtype=float) - self.independent_reference
        value = np.zeros_like(difference)
        for coefficient in reversed(self.coefficients[1:]):  # Horner, highest power first
            value = (value + coefficient) * difference
        return value + self.coefficients[0] + self.dependent_reference


@dataclass(frozen=True, eq=False)
class MujocoLengths:
    """Actuator lengths computed by MuJoCo over arrays of poses: for each pose
    qpos is qpos0 with the coordinates' values set (independent and coupled
    joints alike), then mj_kinematics, mj_comPos, mj_tendon and
    mj_transmission give ``actuator_length``. One MjData per call, reused
    over the poses (a Python loop over poses: MuJoCo has no batched
    kinematics; ``rollout`` steps the dynamics instead)."""

    path: str
    mj_model: Any  # mujoco.MjModel
    qpos_address: Mapping[str, int]  # coordinate -> its joint's qpos address
    actuator_index: Mapping[str, int]  # muscle -> actuator id

    def __reduce__(self):
        # A compiled model with meshes pickles to tens of MB: rebuild from the file.
        return (_lengths_from_file, (self.path,))

    def qpos(self, coordinate_names, coordinates: np.ndarray) -> np.ndarray:
        """qpos (P, nq) of full coordinate values (P, n_coordinates)."""
        coordinates = np.asarray(coordinates, dtype=float)
        qpos = np.tile(np.asarray(self.mj_model.qpos0, dtype=float), (coordinates.shape[0], 1))
        for column, name in enumerate(coordinate_names):
            qpos[:, self.qpos_address[name]] = coordinates[:, column]
        return qpos

    def lengths(self, coordinate_names, coordinates: np.ndarray, muscles) -> dict[str, np.ndarray]:
        import mujoco

        muscles = list(muscles)
        qpos = self.qpos(coordinate_names, coordinates)
        indices = np.array([self.actuator_index[name] for name in muscles], dtype=int)
        out = np.empty((qpos.shape[0], indices.size))
        model = self.mj_model
        data = mujoco.MjData(model)
        for pose in range(qpos.shape[0]):
            data.qpos[:] = qpos[pose]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            mujoco.mj_tendon(model, data)
            mujoco.mj_transmission(model, data)
            out[pose] = data.actuator_length[indices]
        return {name: out[:, k].copy() for k, name in enumerate(muscles)}


def _lengths_from_file(path: str) -> MujocoLengths:
    return read_mjcf(path).length_engine


def root_element(path) -> str | None:
    """The name of the root element of an XML file, read from its first
    bytes (declaration, comments, processing instructions and a doctype
    skipped); None when the file cannot be read or the name is not found."""
    from muscleopt.io.files import open_regular

    try:
        with open_regular(path) as stream:  # without blocking: a FIFO is no MJCF file
            head = stream.read(1 << 16)
    except (OSError, UserError):
        return None
    if head.startswith(b"\xef\xbb\xbf"):
        head = head[3:]
    position = 0
    while True:
        position = head.find(b"<", position)
        if position < 0:
            return None
        for opening, closing in ((b"<?", b"?>"), (b"<!--", b"-->"), (b"<!", b">")):
            if head.startswith(opening, position):
                end = head.find(closing, position + len(opening))
                if end < 0:
                    return None
                position = end + len(closing)
                break
        else:
            name = bytearray()
            for byte in head[position + 1:position + 200]:
                if chr(byte) in " \t\r\n/>":
                    break
                name.append(byte)
            return name.decode("utf-8", "replace") or None


_INCLUDE = re.compile(rb"""<include\s[^>]*?\bfile\s*=\s*(["'])(.*?)\1""", re.DOTALL)


def included_files(path) -> list[Path]:
    """The files an MJCF file includes, recursively, in document order (as
    MuJoCo resolves them: relative to the including file's folder); [] for a
    file that is not MJCF or cannot be read. For cache keys: a model is its
    file and its includes (meshes are not followed)."""
    if root_element(path) != "mujoco":
        return []
    found: list[Path] = []

    from muscleopt.io.files import read_regular

    def walk(file: Path) -> None:
        try:
            text = read_regular(file)
        except UserError:
            return
        text = _without_comments(text)
        for match in _INCLUDE.finditer(text):
            included = (file.parent / match.group(2).decode("utf-8", "replace")).resolve()
            if included not in found and included.is_file():
                found.append(included)
                walk(included)

    walk(Path(path).resolve())
    return found


def _without_comments(text: bytes) -> bytes:
    # MuJoCo's parser accepts "--" in comments, libxml2 does not: a scan, not a parse.
    # Each comment becomes its newlines, so that line numbers still hold.
    return re.sub(rb"<!--.*?-->", lambda m: b"\n" * m.group(0).count(b"\n"), text,
                  flags=re.DOTALL)


# Included files one model may have (myoarm has ~20), and how deep includes may nest.
MAX_INCLUDES = 1000
_DTD = re.compile(rb"<!\s*(DOCTYPE|ENTITY)\b")


def check_files(path) -> None:
    """Refuse, before MuJoCo opens anything, what it would block on or should
    not read: the file and every file it includes (recursively, at the names
    MuJoCo tries: the top-level file's folder first, then the including
    file's) must be regular files within the input limits (io/limits.py), and
    none may hold a DTD or entity declarations (MuJoCo's parser would read
    them; the README promises they are refused)."""
    from muscleopt.io.files import read_regular
    from muscleopt.io.limits import check_tags

    top = Path(path)
    seen: set[Path] = set()
    pending = [top]
    while pending:
        file = pending.pop()
        data = read_regular(file)  # a FIFO, a device or a huge file: one line
        check_tags(data, str(file))
        text = _without_comments(data)
        declaration = _DTD.search(text)
        if declaration is not None:
            line = text.count(b"\n", 0, declaration.start()) + 1
            raise ModelError("refusing an MJCF file with a DTD or entity declarations "
                             "(<!DOCTYPE>, <!ENTITY>): a model file needs neither", str(file),
                             line)
        _check_muscle_numbers(text, str(file))
        for match in _INCLUDE.finditer(text):
            name = match.group(2).decode("utf-8", "replace")
            if "\0" in name:
                raise ModelError(f"<include file={name!r}> holds a NUL byte", str(file))
            candidates = [top.parent / name, file.parent / name]
            found = next((c for c in candidates if os.path.lexists(c)), None)
            if found is None:
                continue  # MuJoCo says it is missing
            key = Path(os.path.realpath(found))
            if key not in seen:
                seen.add(key)
                if len(seen) > MAX_INCLUDES:
                    raise ModelError(f"more than {MAX_INCLUDES} included files", str(top))
                pending.append(found)


_ACTUATOR_TAG = re.compile(rb"<(muscle|general)\b[^>]*>", re.DOTALL)
# The numeric attributes of <muscle> and <general> (MuJoCo's XML reference).
_MUSCLE_NUMBERS = {b"range", b"force", b"scale", b"lmin", b"lmax", b"vmax", b"fpmax", b"fvmax",
                   b"lengthrange", b"gear", b"ctrlrange", b"forcerange", b"actrange",
                   b"timeconst", b"tausmooth", b"gainprm", b"biasprm", b"dynprm",
                   b"cranklength"}
_ATTRIBUTE = re.compile(rb"""([A-Za-z_][\w.-]*)\s*=\s*(["'])(.*?)\2""", re.DOTALL)
_NOT_FINITE = re.compile(rb"(?<![\w.])[+-]?(nan|inf(inity)?)(?![\w.])", re.IGNORECASE)


def _check_muscle_numbers(text: bytes, name: str) -> None:
    """MuJoCo reads "nan" in an attribute with a warning and keeps the
    default, and the writer would copy it: a numeric attribute of a muscle
    (or of its default) that is not finite is refused, as .osim NaN
    parameters are."""
    for tag in _ACTUATOR_TAG.finditer(text):
        for attribute in _ATTRIBUTE.finditer(tag.group(0)):
            if attribute.group(1) in _MUSCLE_NUMBERS and _NOT_FINITE.search(attribute.group(3)):
                line = text.count(b"\n", 0, tag.start() + attribute.start()) + 1
                raise ModelError(f"<{tag.group(1).decode()}> {attribute.group(1).decode()}="
                                 f"{attribute.group(3).decode('utf-8', 'replace')!r} is not a "
                                 "finite number", name, line)


@contextlib.contextmanager
def mujoco_warnings(mujoco, notes: list[str]):
    """MuJoCo's warnings, which it prints to stderr and appends to
    MUJOCO_LOG.TXT in the working folder, become notes of the model instead
    (one line each, said once). MuJoCo's handler is process-wide: the
    previous one is restored."""
    previous = mujoco.get_mju_user_warning()

    def noted(message: str) -> None:
        line = f"MuJoCo warned: {' '.join(str(message).split())}"
        if line not in notes:
            notes.append(line)

    mujoco.set_mju_user_warning(noted)
    try:
        yield notes
    finally:
        mujoco.set_mju_user_warning(previous)


# ---------------------------------------------------------------------------
# Compiling

def _mesh_problem(message: str) -> bool:
    text = message.lower()
    return "mesh" in text or ".stl" in text or ".obj" in text or ".msh" in text


def _first_line(error: Exception) -> str:
    text = " ".join(str(error).split())
    return text or type(error).__name__


def compile_mjcf(path) -> tuple[list, str, Any, tuple[str, ...]]:
    """(each actuator's lengthrange as parsed, the model's name, the compiled
    MjModel, notes): MuJoCo's parse and compile
    of the file; a missing mesh compiles the model without meshes."""
    mujoco = import_mujoco(path)
    warned: list[str] = []
    with mujoco_warnings(mujoco, warned):
        parsed, model_name, compiled, notes = _compile_mjcf(mujoco, str(path))
    return parsed, model_name, compiled, tuple(notes) + tuple(warned)


def _compile_mjcf(mujoco, name: str) -> tuple[list, str, Any, tuple[str, ...]]:
    try:
        spec = mujoco.MjSpec.from_file(name)
    except Exception as error:  # mujoco raises ValueError with its parser's message
        raise ModelError(f"MuJoCo cannot read the model: {_first_line(error)}", name) from None
    parsed = [tuple(float(v) for v in a.lengthrange) for a in spec.actuators]
    try:
        return parsed, spec.modelname, spec.compile(), ()
    except Exception as error:
        if not _mesh_problem(str(error)):
            raise ModelError(f"MuJoCo cannot compile the model: {_first_line(error)}", name) from None
        first = _first_line(error)
    spec = mujoco.MjSpec.from_file(name)
    for geom in list(spec.geoms):
        if int(geom.type) == int(mujoco.mjtGeom.mjGEOM_MESH):
            spec.delete(geom)
    for mesh in list(spec.meshes):
        spec.delete(mesh)
    try:
        compiled = spec.compile()
    except Exception as error:
        raise ModelError(f"MuJoCo cannot compile the model ({first}), nor without its meshes: "
                         f"{_first_line(error)}", name) from None
    note = (f"compiled without meshes ({first}): lengths are unaffected, but masses, acc0 "
            "(force = -1 muscles) and computed lengthranges are those of the model without "
            "its mesh geoms")
    return parsed, spec.modelname, compiled, (note,)


# ---------------------------------------------------------------------------
# The description

def _rotation(mujoco, quaternion) -> np.ndarray:
    matrix = np.empty(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(quaternion, dtype=float))
    return matrix.reshape(3, 3)


def _name(model, kind, index: int, prefix: str) -> str:
    import mujoco
    return mujoco.mj_id2name(model, kind, index) or f"{prefix}{index}"


@dataclass
class _Reader:
    file: str
    mujoco: Any
    model: Any
    notes: list[str] = field(default_factory=list)
    qpos_address: dict[str, int] = field(default_factory=dict)  # coordinate -> qpos index

    def source(self, element: str) -> Source:
        return Source(self.file, None, element)

    def body_name(self, index: int) -> str:
        return "world" if index == 0 else _name(self.model, self.mujoco.mjtObj.mjOBJ_BODY,
                                                index, "body")

    def joint_name(self, index: int) -> str:
        return _name(self.model, self.mujoco.mjtObj.mjOBJ_JOINT, index, "joint")

    def bodies_and_joints(self):
        mj, m = self.mujoco, self.model
        bodies: dict[str, Body] = {}
        joints: list[Joint] = []
        coordinates: dict[str, Coordinate] = {}
        for b in range(m.nbody):
            name = self.body_name(b)
            rotation = _rotation(mj, m.body_iquat[b])
            inertia = rotation @ np.diag(m.body_inertia[b]) @ rotation.T
            bodies[name] = Body(name, self.source(f"<body name={name!r}>"), float(m.body_mass[b]),
                                np.array(m.body_ipos[b], dtype=float),
                                np.array([inertia[0, 0], inertia[1, 1], inertia[2, 2],
                                          inertia[0, 1], inertia[0, 2], inertia[1, 2]]))
            if b == 0:
                continue
            parent = self.body_name(int(m.body_parentid[b]))
            placement = Transform(_rotation(mj, m.body_quat[b]), np.array(m.body_pos[b], dtype=float))
            scalar = [j for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
                      if m.jnt_type[j] in (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))]
            held = [j for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b])
                    if j not in scalar]
            for j in held:
                kind = "free" if m.jnt_type[j] == int(mj.mjtJoint.mjJNT_FREE) else "ball"
                self.notes.append(f"{kind} joint {self.joint_name(j)!r} is not sampled (held at "
                                  "its qpos0)")
            if held and scalar:
                raise ModelError(f"body {name!r} combines a ball or free joint with hinge or slide "
                                 "joints, which muscleopt does not describe", self.file)
            if not scalar:
                kind = "weld" if not held else (
                    "free" if m.jnt_type[held[0]] == int(mj.mjtJoint.mjJNT_FREE) else "ball")
                joints.append(Joint(self.joint_name(held[0]) if held else f"{name}/weld", kind,
                                    Frame(parent, placement), Frame(name), (), (), (),
                                    self.source(f"<body name={name!r}>")))
                continue
            previous, offset = parent, placement
            for k, j in enumerate(scalar):
                joint_name = self.joint_name(j)
                child = name if k == len(scalar) - 1 else f"{name}/{joint_name}"
                if child != name:
                    bodies[child] = Body(child, self.source(f"<joint name={joint_name!r}>"))
                self.qpos_address[joint_name] = int(m.jnt_qposadr[j])
                qpos0 = float(m.qpos0[m.jnt_qposadr[j]])
                axis = np.array(m.jnt_axis[j], dtype=float)
                function = _Shift(qpos0)
                source = self.source(f"<joint name={joint_name!r}>")
                if m.jnt_type[j] == int(mj.mjtJoint.mjJNT_HINGE):
                    pivot = Transform(np.eye(3), np.array(m.jnt_pos[j], dtype=float))
                    rotation = TransformAxis("rotation", "rotation", axis, (joint_name,), function)
                    joints.append(Joint(joint_name, "hinge", Frame(previous, offset.compose(pivot)),
                                        Frame(child, pivot), (joint_name,), (rotation,), (), source))
                    motion = "rotational"
                else:
                    translation = TransformAxis("translation", "translation", axis, (joint_name,),
                                                function)
                    joints.append(Joint(joint_name, "slide", Frame(previous, offset), Frame(child),
                                        (joint_name,), (), (translation,), source))
                    motion = "translational"
                limited = bool(m.jnt_limited[j])
                if limited:
                    low, high = (float(v) for v in m.jnt_range[j])
                elif motion == "rotational":
                    low, high = UNLIMITED_HINGE_RANGE
                    self.notes.append(f"hinge {joint_name!r} has no range: sampled over "
                                      "[-pi, pi]")
                else:
                    low = high = qpos0
                    self.notes.append(f"slide {joint_name!r} has no range: not sampled (held "
                                      "at its qpos0)")
                coordinates[joint_name] = Coordinate(joint_name, joint_name, motion, qpos0,
                                                     (low, high), not limited and motion != "rotational",
                                                     limited, source)
                previous, offset = child, Transform()
        return bodies, joints, coordinates

    def couplers(self, coordinates: Mapping[str, Coordinate]):
        mj, m = self.mujoco, self.model
        couplers = []
        locked: dict[str, float] = {}
        for e in range(m.neq):
            name = _name(m, mj.mjtObj.mjOBJ_EQUALITY, e, "equality")
            kind = int(m.eq_type[e])
            if not m.eq_active0[e]:
                continue
            if kind != int(mj.mjtEq.mjEQ_JOINT):
                self.notes.append(f"equality {name!r} ({mj.mjtEq(kind).name.split('_', 1)[1].lower()}) is "
                                  "not enforced when posing")
                continue
            dependent = self.joint_name(int(m.eq_obj1id[e]))
            data = tuple(float(v) for v in m.eq_data[e, :5])
            dependent_reference = float(m.qpos0[m.jnt_qposadr[m.eq_obj1id[e]]])
            source = self.source(f"<equality><joint name={name!r}>")
            if dependent not in coordinates:
                raise ModelError(f"joint {dependent!r} is not a hinge or slide", self.file,
                                 None, source.element)
            if m.eq_obj2id[e] < 0:  # joint1 held at qpos0 + polycoef[0]
                locked[dependent] = dependent_reference + data[0]
                continue
            independent = self.joint_name(int(m.eq_obj2id[e]))
            independent_reference = float(m.qpos0[m.jnt_qposadr[m.eq_obj2id[e]]])
            couplers.append(CoordinateCoupler(name, dependent, (independent,),
                                              JointPolynomial(data, independent_reference,
                                                              dependent_reference), source))
        return order_couplers(couplers, "joint equality constraints"), locked

    def path(self, index: int):
        """(path points, wraps, wrap objects) of actuator ``index``'s
        transmission: a tendon's sites (and the bodies of its joints, for a
        fixed tendon) and its wrap geoms; a joint's two bodies."""
        mj, m = self.mujoco, self.model
        points, wraps, objects = [], [], {}
        target = int(m.actuator_trnid[index, 0])

        def joint_bodies(joint: int) -> None:
            body = int(m.jnt_bodyid[joint])
            for b in (int(m.body_parentid[body]), body):
                points.append(PathPoint(f"{self.joint_name(joint)}:{self.body_name(b)}", "fixed",
                                        Frame(self.body_name(b)), np.zeros(3),
                                        self.source(f"<joint name={self.joint_name(joint)!r}>")))

        if m.actuator_trntype[index] == int(mj.mjtTrn.mjTRN_JOINT):
            joint_bodies(target)
            return tuple(points), (), objects
        for w in range(m.tendon_adr[target], m.tendon_adr[target] + m.tendon_num[target]):
            kind, obj = int(m.wrap_type[w]), int(m.wrap_objid[w])
            if kind == int(mj.mjtWrap.mjWRAP_SITE):
                site = _name(m, mj.mjtObj.mjOBJ_SITE, obj, "site")
                body = self.body_name(int(m.site_bodyid[obj]))
                points.append(PathPoint(site, "fixed", Frame(body),
                                        np.array(m.site_pos[obj], dtype=float),
                                        self.source(f"<site name={site!r}>")))
            elif kind in (int(mj.mjtWrap.mjWRAP_SPHERE), int(mj.mjtWrap.mjWRAP_CYLINDER)):
                geom = self.wrap_object(obj)
                objects.setdefault(geom.name, geom)
            elif kind == int(mj.mjtWrap.mjWRAP_JOINT):
                joint_bodies(obj)
        wraps = [PathWrap(name, "mujoco", (-1, -1), geom.source) for name, geom in objects.items()]
        return tuple(points), tuple(wraps), objects

    def wrap_object(self, geom: int) -> WrapObject:
        from muscleopt.paths.wrapping.cylinder import CylinderDimensions
        from muscleopt.paths.wrapping.sphere import SphereDimensions

        mj, m = self.mujoco, self.model
        name = _name(m, mj.mjtObj.mjOBJ_GEOM, geom, "geom")
        size = m.geom_size[geom]
        if m.geom_type[geom] == int(mj.mjtGeom.mjGEOM_SPHERE):
            kind, dimensions = "WrapSphere", SphereDimensions(float(size[0]))
        else:
            kind, dimensions = "WrapCylinder", CylinderDimensions(float(size[0]), 2 * float(size[1]))
        return WrapObject(name, kind, self.body_name(int(m.geom_bodyid[geom])),
                          Transform(_rotation(mj, m.geom_quat[geom]),
                                    np.array(m.geom_pos[geom], dtype=float)),
                          True, "all", dimensions, self.source(f"<geom name={name!r}>"))

    def muscles(self, parsed_lengthranges):
        mj, m = self.mujoco, self.model
        muscles: dict[str, Muscle] = {}
        indices: dict[str, int] = {}
        wrap_objects: dict[str, WrapObject] = {}
        computed = []
        for i in range(m.nu):
            if (m.actuator_gaintype[i] != int(mj.mjtGain.mjGAIN_MUSCLE)
                    or m.actuator_biastype[i] != int(mj.mjtBias.mjBIAS_MUSCLE)):
                continue
            name = _name(m, mj.mjtObj.mjOBJ_ACTUATOR, i, "actuator")
            source = self.source(f"<actuator name={name!r}>")
            if m.actuator_trntype[i] not in (int(mj.mjtTrn.mjTRN_TENDON), int(mj.mjtTrn.mjTRN_JOINT)):
                self.notes.append(f"muscle {name!r}: transmission "
                                  f"{mj.mjtTrn(int(m.actuator_trntype[i])).name.split('_', 1)[1].lower()} is "
                                  "not supported; left out")
                continue
            prm = [float(v) for v in m.actuator_gainprm[i, :9]]
            range0, range1, force, scale, lmin, lmax, vmax, fpmax, fvmax = prm
            low, high = (float(v) for v in m.actuator_lengthrange[i])
            # MuJoCo accepts "nan" (with a warning): refused, as .osim NaN parameters are.
            values = {"range": range0 + range1, "force": force, "scale": scale, "lmin": lmin,
                      "lmax": lmax, "vmax": vmax, "fpmax": fpmax, "fvmax": fvmax,
                      "lengthrange": low + high, "gear": float(m.actuator_gear[i, 0])}
            bad = [attribute for attribute, value in values.items() if not math.isfinite(value)]
            if bad:
                raise ModelError(f"muscle {name!r}: {', '.join(bad)} "
                                 f"{'is' if len(bad) == 1 else 'are'} not a finite "
                                 "number", self.file, None, source.element)
            if not range1 > range0:
                raise ModelError(f"muscle range [{range0:g}, {range1:g}] is empty", self.file,
                                 None, source.element)
            if not high > low:
                self.notes.append(f"muscle {name!r} has no lengthrange (MuJoCo computed none): "
                                  "left out")
                continue
            was_computed = i < len(parsed_lengthranges) and parsed_lengthranges[i] == (0.0, 0.0)
            if was_computed:
                computed.append(name)
            optimal = (high - low) / (range1 - range0)
            acc0 = float(m.actuator_acc0[i])
            maximum_force = force if force >= 0 else scale / max(acc0, mj.mjMINVAL)
            points, wraps, objects = self.path(i)
            wrap_objects.update(objects)
            properties = {
                "range": (range0, range1), "lengthrange": (low, high),
                "lengthrange_computed": was_computed, "force": force, "scale": scale,
                "lmin": lmin, "lmax": lmax, "vmax": vmax, "fpmax": fpmax, "fvmax": fvmax,
                "acc0": acc0, "gear": float(m.actuator_gear[i, 0]),
                # As compiled: a <general> muscle's force is gainprm[2] and biasprm[2].
                "gainprm": tuple(prm), "biasprm": tuple(float(v) for v in m.actuator_biasprm[i, :9]),
                "notes": (("lengthrange not in the file: computed by MuJoCo at compile time "
                           "(mj_setLengthRange)",) if was_computed else ()),
            }
            indices[name] = i
            muscles[name] = Muscle(name, MUJOCO_MUSCLE, maximum_force, optimal,
                                   low - range0 * optimal, 0.0, vmax * optimal, points, wraps,
                                   properties, source)
        if computed:
            self.notes.append(f"lengthrange of {len(computed)} muscles computed by MuJoCo at "
                              f"compile time (not in the file): {', '.join(computed)}")
        return muscles, indices, wrap_objects


@dataclass(frozen=True, eq=False)
class _Shift(Function):
    """A MuJoCo joint moves by qpos - qpos0 (``ref``)."""

    reference: float

    def __call__(self, x):
        return np.asarray(x, dtype=float) - self.reference


def _with_held_joint_notes(muscles, joints, wrap_objects):
    """Each muscle whose path crosses a ball or free joint says so (the
    report's warnings): those joints are not sampled."""
    from muscleopt.model.topology import joints_between

    held = {j.name: j.type for j in joints if j.type in ("ball", "free")}
    if not held:
        return muscles
    probe = Model("", "", MJCF_FORMAT, 0, {}, tuple(joints), {}, (), {}, wrap_objects)
    out = {}
    for name, muscle in muscles.items():
        bodies = [p.frame.body for p in reversed(muscle.path)]
        bodies += [wrap_objects[w.wrap_object].body for w in muscle.wraps]
        crossed = [j for j in joints_between(probe, bodies) if j in held] if bodies else []
        notes = tuple(f"crosses {held[j]} joint {j!r}, which is not sampled" for j in crossed)
        out[name] = replace(muscle, properties={**muscle.properties,
                                                "notes": muscle.properties["notes"] + notes}) \
            if notes else muscle
    return out


def read_mjcf(path, muscles_file=None) -> Model:
    """The description of an MJCF model, its lengths computed by MuJoCo."""
    name = str(path)
    if muscles_file is not None:
        raise UserError(f"{name}: --muscles-file applies to URDF models only")
    check_files(name)  # it and its includes: regular files within the limits, no DTD
    mujoco = import_mujoco(name)
    parsed, model_name, compiled, notes = compile_mjcf(name)
    reader = _Reader(name, mujoco, compiled, list(notes))
    bodies, joints, coordinates = reader.bodies_and_joints()
    couplers, held = reader.couplers(coordinates)
    for dependent, value in held.items():
        c = coordinates[dependent]
        coordinates[dependent] = Coordinate(c.name, c.joint, c.motion_type, value, (value, value),
                                            True, c.clamped, c.source)
    muscles, indices, wrap_objects = reader.muscles(parsed)
    muscles = _with_held_joint_notes(muscles, joints, wrap_objects)
    engine = MujocoLengths(name, compiled, dict(reader.qpos_address), indices)
    return Model(model_name or Path(name).stem, name, MJCF_FORMAT, 0, bodies, tuple(joints),
                 coordinates, couplers, muscles, wrap_objects, tuple(reader.notes),
                 ground="world", gravity=np.array(compiled.opt.gravity, dtype=float),
                 length_engine=engine)
