"""Write a scaled copy of an MJCF (MuJoCo) model, as OpenSim's Scale tool scales an .osim.

Test data for issue 16: the targets of `muscleopt scale REF.xml TARGET.xml`. Each body
(segment) has scale factors (sx, sy, sz) along the axes of its own frame; what is
expressed in a body's frame is multiplied by that body's factors, as OpenSim's
`Model::scale` does for path points, wrap objects and joint frames:

- a child body's `pos` (it is in its parent's frame: the *parent's* factors), and every
  `pos` of the body's geoms, sites, joints, frames, cameras, lights and its `inertial`;
  a position inside a rotated `<frame>` becomes R^T S R p (R the frame's rotation in the
  body), so that its place in the body's frame is exactly S times the old one;
- wrap (and other primitive) geom sizes by OpenSim's rules, with the geom's axes a_i
  (columns of its rotation in the body) and |S a_i| their stretch: cylinder and capsule
  radius * (|S a_x| + |S a_y|)/2 and half-length * |S a_z| (WrapCylinder::extendScale),
  sphere radius * mean(S) (WrapSphere), ellipsoid and box half-sizes * |S a_i|
  (WrapEllipsoid); `fromto` end points * S and the radius as a cylinder's, with MuJoCo's
  axes for fromto (z along from - to, x and y by mjuu_z2quat);
- a slide joint that is *coupled* (joint1 of an active `<equality><joint>`, as the knee's
  translations in MyoLeg) is the analogue of an OpenSim CustomJoint translation that is a
  function of another coordinate: SpatialTransform::scale multiplies that function by
  f = |axis| . S_parent; here f = |S_parent axis| (equal for axes along x, y or z, and
  a uniform s gives f = s, a similarity, where OpenSim's rule gives s (|a_x|+|a_y|+|a_z|)).
  Its `range`, `ref`, `springref` and the constraint's `polycoef` (c_i -> f1 c_i / f2^i,
  f = 1 for hinges) are multiplied so. Slide joints that are degrees of freedom are not
  scaled (OpenSim skips identity translation functions).
- mesh vertices: the `<mesh>` asset gets `scale` *= S when every geom that uses it sits
  in bodies with the same factors and is not rotated in its body; otherwise the mesh is
  left as it is and a note says so (lengths never need meshes).
- site sizes, masses and inertias are left (they change no length); keyframes are left.
- muscle actuators' `lengthrange`: `"scale-tool"` (default) multiplies it by the ratio of
  the actuator's length after/before scaling at qpos0 (couplers applied), the rule
  OpenSim's Scale tool applies to l_o and l_s; `"keep"` leaves it; `"remove"` sets
  `lengthrange="0 0"` so that MuJoCo's compiler computes it (mj_setLengthRange).

A model made of several files is copied file by file into the destination folder (flat,
names kept, made unique), `<include file>`s rewritten to the copies, and the compiler's
`meshdir`/`texturedir`/`assetdir` made absolute so the copy finds the original meshes.
Lengths are in metres, angles as the model's `<compiler angle>` says.

Also writes small top-level files for MyoSuite's MyoLeg and MyoArm (installed from the
`myo-sim` package) that `<include>` their assets, tendons, muscles and chain by path.

    python tools/scale_mjcf.py MODEL.xml OUT_FOLDER --factor 1.1
    python tools/scale_mjcf.py --myolegs OUT_FOLDER          # writes the top level only
"""
from __future__ import annotations

import argparse
import copy
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lxml import etree

Factors = float | tuple[float, float, float] | Mapping[str, object]

ORIENTATION_ATTRIBUTES = ("quat", "axisangle", "euler", "xyaxes", "zaxis")
ACTUATOR_TAGS = ("general", "motor", "position", "velocity", "intvelocity", "damper",
                 "cylinder", "muscle", "adhesion")
POSITIONED_TAGS = ("site", "camera", "light", "inertial")  # pos only, in the body's frame
WORLD = "world"


class ScaleError(ValueError):
    """The model cannot be scaled as asked (one line, with the file)."""


@dataclass(frozen=True)
class ScaledModel:
    """What `write_scaled_mjcf` wrote."""

    top_level: Path
    files: tuple[Path, ...]
    notes: tuple[str, ...]
    # actuator name -> factor applied to its lengthrange ("scale-tool" only)
    lengthrange_ratios: Mapping[str, float] = field(default_factory=dict)


# ------------------------------------------------------------------ rotations (MuJoCo's rules)

def _numbers(text: str | None) -> np.ndarray:
    return np.array([float(v) for v in (text or "").split()], dtype=float)


def _quaternion_matrix(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _axis_rotation(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis)
    return _quaternion_matrix([math.cos(angle / 2), *(math.sin(angle / 2) * axis)])


def _zaxis_rotation(z) -> np.ndarray:
    """The smallest rotation taking (0, 0, 1) onto z (mjuu_z2quat)."""
    z = np.asarray(z, dtype=float) / np.linalg.norm(z)
    axis = np.cross([0.0, 0.0, 1.0], z)
    s = np.linalg.norm(axis)
    if s < 1e-10:
        axis = np.array([1.0, 0.0, 0.0])
    return _axis_rotation(axis, math.atan2(s, z[2]))


def orientation_matrix(attributes: Mapping[str, str], degree: bool, eulerseq: str) -> np.ndarray:
    """Rotation of an element's frame in its parent's, from MuJoCo's orientation attributes
    (ResolveOrientation in user_objects.cc)."""
    if "quat" in attributes:
        return _quaternion_matrix(_numbers(attributes["quat"]))
    if "axisangle" in attributes:
        values = _numbers(attributes["axisangle"])
        angle = math.radians(values[3]) if degree else values[3]
        return _axis_rotation(values[:3], angle)
    if "xyaxes" in attributes:
        values = _numbers(attributes["xyaxes"])
        x = values[:3] / np.linalg.norm(values[:3])
        y = values[3:] - x * np.dot(x, values[3:])
        y = y / np.linalg.norm(y)
        return np.column_stack([x, y, np.cross(x, y)])
    if "zaxis" in attributes:
        return _zaxis_rotation(_numbers(attributes["zaxis"]))
    if "euler" in attributes:
        angles = _numbers(attributes["euler"])
        if degree:
            angles = np.radians(angles)
        rotation = np.eye(3)
        for angle, axis_name in zip(angles, eulerseq):
            step = _axis_rotation(np.eye(3)["xyz".index(axis_name.lower())], angle)
            # lower case: moving axes (post-multiply); upper case: fixed axes (pre-multiply)
            rotation = rotation @ step if axis_name.islower() else step @ rotation
        return rotation
    return np.eye(3)


def _format(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


# ------------------------------------------------------------------ the include tree

@dataclass
class _Document:
    source: Path
    tree: etree._ElementTree
    output_name: str = ""
    edited: bool = False


class _ModelFiles:
    """Every file of the model, with `<include>`s resolved as MuJoCo resolves them
    (xml.cc IncludeXML: first relative to the top-level file's folder, then to the
    including file's folder)."""

    def __init__(self, top_level: Path):
        self.top_dir = top_level.parent
        self.documents: list[_Document] = []
        self.included: dict = {}  # <include> element (kept alive, so lxml reuses it) -> document
        self.top = self._load(top_level)

    def _load(self, path: Path) -> _Document:
        try:
            tree = etree.parse(str(path), etree.XMLParser(resolve_entities=False))
        except etree.XMLSyntaxError:
            # MuJoCo's tinyxml2 accepts what libxml2 calls errors (myolegs_osl.xml has
            # "--" in a comment): read it leniently, the comment may come out shortened
            tree = etree.parse(str(path), etree.XMLParser(resolve_entities=False, recover=True))
        except OSError as error:
            raise ScaleError(f"{path}: cannot read: {error}") from None
        document = _Document(path, tree)
        if any(d.source == path for d in self.documents):
            raise ScaleError(f"{path}: included twice (MuJoCo refuses it too)")
        self.documents.append(document)
        for include in [e for e in tree.iter("include")]:
            name = include.get("file")
            if not name:
                raise ScaleError(f"{path}:{include.sourceline}: <include> without file")
            candidates = [self.top_dir / name, path.parent / name]
            found = next((c for c in candidates if c.is_file()), None)
            if found is None:
                raise ScaleError(f"{path}:{include.sourceline}: included file {name} not found")
            self.included[include] = self._load(found.resolve())
        return document

    def children(self, element):
        """Element children with `<include>`s replaced by their files' top elements."""
        for child in element:
            if not isinstance(child.tag, str):
                continue
            if child.tag == "include":
                yield from self.children(self.included[child].tree.getroot())
            else:
                yield child

    def walk(self, element=None):
        element = self.top.tree.getroot() if element is None else element
        for child in self.children(element):
            yield child
            yield from self.walk(child)

    def document_of(self, element) -> _Document:
        root = element.getroottree().getroot()
        return next(d for d in self.documents if d.tree.getroot() is root)


class _Defaults:
    """MuJoCo's default classes: a class inherits its parent's values and overrides them."""

    def __init__(self, files: _ModelFiles):
        self.parent: dict[str, str | None] = {}
        self.values: dict[str, dict[str, dict[str, str]]] = {}  # class -> tag -> attributes
        for element in files.walk():
            # a top-level <default> (its lxml parent is a file's root, never a <default>)
            if element.tag == "default" and element.getparent().tag != "default":
                self._add(element, None, files)

    def _add(self, element, parent, files):
        name = element.get("class", "main")
        # several top-level <default>s (one per included file) all define "main"
        self.parent.setdefault(name, parent)
        values = self.values.setdefault(name, {})
        for child in files.children(element):
            if child.tag == "default":
                self._add(child, name, files)
            else:
                values.setdefault(child.tag, {}).update(child.attrib)

    def chain(self, name: str | None):
        name = name or "main"
        if name not in self.values:
            raise ScaleError(f"default class {name!r} is not defined")
        while name is not None:
            yield self.values[name]
            name = self.parent[name]

    def get(self, element, attribute: str, class_name: str | None, tags=None):
        """The effective value of `attribute` of `element`: its own, else its class's."""
        if attribute in element.attrib:
            return element.get(attribute)
        for tag_values in self.chain(element.get("class") or class_name):
            for tag in tags or (element.tag,):
                if attribute in tag_values.get(tag, {}):
                    return tag_values[tag][attribute]
        return None

    def orientation(self, element, class_name):
        if any(a in element.attrib for a in ORIENTATION_ATTRIBUTES):
            return dict(element.attrib)
        for tag_values in self.chain(element.get("class") or class_name):
            default = tag_values.get(element.tag, {})
            if any(a in default for a in ORIENTATION_ATTRIBUTES):
                return default
        return {}


# ------------------------------------------------------------------ scaling

def _factor_table(factors: Factors):
    if isinstance(factors, Mapping):
        table = {}
        for name, value in factors.items():
            vector = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
            table[name] = vector
        return lambda body: table.get(body, np.ones(3)), table
    vector = np.broadcast_to(np.asarray(factors, dtype=float), (3,)).copy()
    return (lambda body: np.ones(3) if body == WORLD else vector), None


@dataclass
class _Context:
    body: str
    scale: np.ndarray         # this body's factors
    rotation: np.ndarray      # rotation of the current <frame> in the body's frame
    class_name: str | None    # childclass in effect


class _Scaler:
    def __init__(self, files: _ModelFiles, factors: Factors):
        self.files = files
        self.defaults = _Defaults(files)
        self.factor_of, table = _factor_table(factors)
        self.notes: list[str] = []
        compiler = {}
        for element in files.walk():
            if element.tag == "compiler":
                compiler.update(element.attrib)
        self.degree = compiler.get("angle", "degree") == "degree"
        self.eulerseq = compiler.get("eulerseq", "xyz")
        self.slides: dict[str, tuple[float, etree._Element]] = {}  # name -> (|axis|.S_parent, joint)
        self.meshes: dict[str, list[tuple[np.ndarray, bool]]] = {}
        self.bodies: set[str] = set()
        self.table = table

    def set(self, element, attribute, values):
        element.set(attribute, _format(values))
        self.files.document_of(element).edited = True

    def rotation(self, element, context) -> np.ndarray:
        return orientation_matrix(self.defaults.orientation(element, context.class_name),
                                  self.degree, self.eulerseq)

    def scale_position(self, element, scale, rotation, context, attribute="pos"):
        value = self.defaults.get(element, attribute, context.class_name)
        if value is None:
            return
        stretch = rotation.T @ np.diag(scale) @ rotation
        points = _numbers(value).reshape(-1, 3)
        self.set(element, attribute, (points @ stretch.T).ravel())

    def run(self):
        worldbody = [e for e in self.files.walk() if e.tag == "worldbody"]
        for element in worldbody:
            self.body(element, _Context(WORLD, self.factor_of(WORLD), np.eye(3), None))
        if self.table is not None:
            unknown = sorted(set(self.table) - self.bodies - {WORLD})
            if unknown:
                raise ScaleError(f"scale factors for bodies that are not in the model: {', '.join(unknown)}")
        self.couplers()
        self.scale_meshes()

    def body(self, element, context: _Context):
        for child in self.files.children(element):
            tag = child.tag
            if tag in ("replicate", "attach"):
                raise ScaleError(f"{self.files.document_of(child).source}:{child.sourceline}: "
                                 f"<{tag}> is not supported by this script")
            if tag == "body":
                name = child.get("name", "")
                self.bodies.add(name)
                self.scale_position(child, context.scale, context.rotation, context)
                body_rotation = context.rotation @ self.rotation(child, context)
                inner = _Context(name, self.factor_of(name), np.eye(3),
                                 child.get("childclass") or context.class_name)
                self.joints(child, inner, context.scale, body_rotation)
                self.body(child, inner)
            elif tag == "frame":
                self.scale_position(child, context.scale, context.rotation, context)
                inner = _Context(context.body, context.scale,
                                 context.rotation @ self.rotation(child, context),
                                 child.get("childclass") or context.class_name)
                self.body(child, inner)
            elif tag == "geom":
                self.geom(child, context)
            elif tag == "site":
                self.scale_position(child, context.scale, context.rotation, context)
                self.scale_position(child, context.scale, context.rotation, context, "fromto")
            elif tag in POSITIONED_TAGS:
                self.scale_position(child, context.scale, context.rotation, context)

    def joints(self, body, context: _Context, parent_scale, body_rotation):
        """Joint anchors scale with the body's factors; slide joints are remembered with
        OpenSim's factor |axis in the parent| . S_parent for the couplers."""
        joint_rotation = body_rotation
        for joint in self.files.children(body):
            if joint.tag != "joint":
                continue
            self.scale_position(joint, context.scale, np.eye(3), context)
            kind = self.defaults.get(joint, "type", context.class_name) or "hinge"
            axis = _numbers(self.defaults.get(joint, "axis", context.class_name) or "0 0 1")
            if kind == "slide" and joint.get("name"):
                in_parent = joint_rotation @ (axis / np.linalg.norm(axis))
                # |S a|: OpenSim takes |a| . S, the same for an axis along x, y or z, but
                # more than s for an oblique axis under a uniform s (not a similarity)
                self.slides[joint.get("name")] = (float(np.linalg.norm(parent_scale * in_parent)),
                                                  joint, context.class_name)

    def geom(self, element, context: _Context):
        kind = self.defaults.get(element, "type", context.class_name) or "sphere"
        rotation = context.rotation @ self.rotation(element, context)
        scale = context.scale
        self.scale_position(element, scale, context.rotation, context)
        fromto = self.defaults.get(element, "fromto", context.class_name)
        if fromto is not None:
            points = _numbers(fromto).reshape(2, 3)
            axis = points[0] - points[1]  # MuJoCo's z axis: from minus to (user_objects.cc)
            rotation = context.rotation @ _zaxis_rotation(axis if np.linalg.norm(axis) else [0, 0, 1])
            self.scale_position(element, scale, context.rotation, context, "fromto")
        if kind == "mesh":
            mesh = self.defaults.get(element, "mesh", context.class_name)
            if mesh:
                self.meshes.setdefault(mesh, []).append(
                    (scale.copy(), np.allclose(rotation, np.eye(3), atol=1e-12)))
            return
        size = self.defaults.get(element, "size", context.class_name)
        if size is None:
            return
        values = _numbers(size)
        stretch = np.linalg.norm(np.diag(scale) @ rotation, axis=0)  # |S a_i| per geom axis
        if kind in ("cylinder", "capsule"):
            factors = [(stretch[0] + stretch[1]) / 2, stretch[2], 1.0]
        elif kind == "sphere":
            factors = [scale.mean(), 1.0, 1.0]
        elif kind in ("ellipsoid", "box"):
            factors = list(stretch)
        else:  # plane, hfield, sdf: not part of a muscle path
            return
        if fromto is not None:
            # the end points give the length, size[0] the radius (for a box or an ellipsoid
            # too: MuJoCo sets its size[1] = size[0]); the rest is ignored
            factors = [(stretch[0] + stretch[1]) / 2, 1.0, 1.0]
        self.set(element, "size", values * np.array(factors[:len(values)]))

    def couplers(self):
        scaled: dict[str, float] = {}
        equalities = [e for e in self.files.walk()
                      if e.tag == "joint" and e.getparent() is not None
                      and e.getparent().tag == "equality"]
        for equality in equalities:
            active = self.defaults.get(equality, "active", None, tags=("equality",)) or "true"
            dependent = equality.get("joint1")
            if active == "true" and dependent in self.slides:
                scaled[dependent] = self.slides[dependent][0]
        for equality in equalities:
            dependent, independent = equality.get("joint1"), equality.get("joint2")
            if dependent not in scaled:
                continue
            f1, f2 = scaled[dependent], scaled.get(independent, 1.0)
            coefficients = _numbers(self.defaults.get(equality, "polycoef", None,
                                                      tags=("equality",)) or "0 1 0 0 0")
            if independent is None:
                coefficients = coefficients[:1]
            powers = np.arange(len(coefficients))
            self.set(equality, "polycoef", f1 * coefficients / f2 ** powers)
        for name, factor in scaled.items():
            _, joint, class_name = self.slides[name]
            for attribute in ("range", "ref", "springref"):
                value = self.defaults.get(joint, attribute, class_name)
                if value is not None:
                    self.set(joint, attribute, factor * _numbers(value))
        for element in self.files.walk():
            if element.getparent() is not None and element.getparent().tag == "equality" \
                    and element.tag in ("connect", "weld", "tendon", "flex"):
                self.notes.append(f"equality <{element.tag}> {element.get('name', '')!r} left unscaled")

    def scale_meshes(self):
        assets = {}
        for element in self.files.walk():
            if element.tag == "mesh" and element.getparent().tag == "asset":
                name = element.get("name") or Path(element.get("file", "")).stem
                assets[name] = element
        unscaled = []
        for name, uses in sorted(self.meshes.items()):
            scales = np.array([u[0] for u in uses])
            if np.all(scales == 1):
                continue  # only in unscaled bodies
            if name not in assets or not all(u[1] for u in uses) \
                    or not np.allclose(scales, scales[0], rtol=0, atol=0):
                unscaled.append(name)
                continue
            element = assets[name]
            old = _numbers(self.defaults.get(element, "scale", element.get("class")) or "1 1 1")
            self.set(element, "scale", old * scales[0])
        if unscaled:
            self.notes.append(f"{len(unscaled)} meshes left unscaled (rotated in their body, "
                              f"or used by bodies with different factors): {', '.join(unscaled)}")


def _output_names(files: _ModelFiles):
    used = set()
    for document in files.documents:
        stem, suffix = document.source.stem, document.source.suffix
        name, count = document.source.name, 1
        while name in used:
            count += 1
            name = f"{stem}_{count}{suffix}"
        used.add(name)
        document.output_name = name


def _absolute_directories(files: _ModelFiles):
    """The copy lives elsewhere: asset folders become absolute (relative to the source's
    top-level folder, as MuJoCo reads them), and a missing meshdir/texturedir is added."""
    present = set()
    for element in files.walk():
        if element.tag != "compiler":
            continue
        for attribute in ("meshdir", "texturedir", "assetdir"):
            if attribute in element.attrib:
                present.add(attribute)
                element.set(attribute, str((files.top_dir / element.get(attribute)).resolve()))
    missing = [a for a in ("meshdir", "texturedir") if a not in present and "assetdir" not in present]
    if missing:
        compiler = etree.Element("compiler")
        for attribute in missing:
            compiler.set(attribute, str(files.top_dir.resolve()))
        root = files.top.tree.getroot()
        compiler.tail = root.text
        root.insert(len(root), compiler)  # last: it wins over the includes' compilers


def _write(files: _ModelFiles, destination: Path, overwrite: bool, documents=None) -> list[Path]:
    documents = files.documents if documents is None else documents
    for document in documents:
        for include in document.tree.iter("include"):
            include.set("file", files.included[include].output_name)
    paths = []
    for document in documents:
        path = destination / document.output_name
        if path.exists() and not overwrite:
            raise ScaleError(f"{path} exists (pass overwrite=True)")
        declaration = document.tree.docinfo.xml_version and \
            document.source.read_bytes().lstrip().startswith(b"<?xml")
        path.write_bytes(etree.tostring(document.tree, xml_declaration=bool(declaration),
                                        encoding=document.tree.docinfo.encoding or "utf-8"))
        paths.append(path)
    return paths


def _inline_includes(files: _ModelFiles, document: _Document):
    """Replace each `<include>` of the document by its file's top elements (and
    comments), depth first: the document then stands alone."""
    for include in list(document.tree.getroot().iter("include")):
        included = files.included[include]
        _inline_includes(files, included)
        parent, position = include.getparent(), include.getparent().index(include)
        pieces = [copy.deepcopy(child) for child in included.tree.getroot()]
        if pieces:
            pieces[-1].tail = include.tail
        parent.remove(include)
        for offset, piece in enumerate(pieces):
            parent.insert(position + offset, piece)
    document.edited = True


# ------------------------------------------------------------------ lengths at qpos0

def coupled_qpos(model, qpos):
    """qpos with every active joint coupler applied (joint1 - ref1 = poly(joint2 - ref2),
    engine_core_constraint.c), in the order of the constraints. qpos: (..., nq)."""
    import mujoco

    qpos = np.array(qpos, dtype=float)
    for i in range(model.neq):
        if int(model.eq_type[i]) != mujoco.mjtEq.mjEQ_JOINT or not model.eq_active0[i]:
            continue
        j1, j2 = model.eq_obj1id[i], model.eq_obj2id[i]
        a1 = model.jnt_qposadr[j1]
        data = model.eq_data[i, :5]
        value = np.full(qpos.shape[:-1], data[0])
        if j2 >= 0:
            a2 = model.jnt_qposadr[j2]
            difference = qpos[..., a2] - model.qpos0[a2]
            value = value + sum(data[k] * difference ** k for k in range(1, 5))
        qpos[..., a1] = model.qpos0[a1] + value
    return qpos


def actuator_lengths(model, qpos) -> np.ndarray:
    """data.actuator_length at each configuration (P, nq) -> (P, nu)."""
    import mujoco

    data = mujoco.MjData(model)
    qpos = np.atleast_2d(qpos)
    lengths = np.empty((len(qpos), model.nu))
    for row, configuration in enumerate(qpos):
        data.qpos[:] = configuration
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        mujoco.mj_transmission(model, data)
        lengths[row] = data.actuator_length
    return lengths


def muscle_actuators(model) -> np.ndarray:
    import mujoco

    return np.flatnonzero(model.actuator_gaintype == mujoco.mjtGain.mjGAIN_MUSCLE)


def _actuator_elements(files: _ModelFiles):
    return [e for e in files.walk() if e.tag in ACTUATOR_TAGS
            and e.getparent() is not None and e.getparent().tag == "actuator"]


def _lengthranges(files: _ModelFiles, source_model, scaled_model, mode: str, notes):
    """Set the muscles' lengthrange in the copy (see the module's docstring)."""
    elements = _actuator_elements(files)
    if len(elements) != scaled_model.nu:
        raise ScaleError(f"found {len(elements)} actuator elements, MuJoCo compiled {scaled_model.nu}")
    defaults = _Defaults(files)
    import mujoco

    for index, element in enumerate(elements):
        compiled = mujoco.mj_id2name(scaled_model, mujoco.mjtObj.mjOBJ_ACTUATOR, index)
        if (element.get("name") or None) != compiled:
            raise ScaleError(f"actuator {index} is {compiled!r} in MuJoCo but "
                             f"{element.get('name')!r} in the files")
    muscles = muscle_actuators(scaled_model)
    before = actuator_lengths(source_model, coupled_qpos(source_model, source_model.qpos0))[0]
    after = actuator_lengths(scaled_model, coupled_qpos(scaled_model, scaled_model.qpos0))[0]
    ratios = {}
    for index in muscles:
        element = elements[index]
        name = element.get("name", f"actuator {index}")
        if mode == "remove":
            element.set("lengthrange", "0 0")
            continue
        if isinstance(mode, Mapping):  # given values, e.g. MuJoCo's recomputation
            if name in mode:
                element.set("lengthrange", _format(mode[name]))
            continue
        value = defaults.get(element, "lengthrange", element.get("class"), tags=ACTUATOR_TAGS)
        if value is None or not np.any(_numbers(value)):
            notes.append(f"{name}: no lengthrange in the file (MuJoCo computes it)")
            continue
        ratio = after[index] / before[index]
        ratios[name] = float(ratio)
        element.set("lengthrange", _format(_numbers(value) * ratio))
    return ratios


# ------------------------------------------------------------------ entry point

def write_scaled_mjcf(source, destination_folder, factors: Factors, *,
                      lengthrange="scale-tool", flatten: bool = False,
                      overwrite: bool = False) -> ScaledModel:
    """Write a scaled copy of the MJCF model `source` into `destination_folder`.

    factors: one number (every body but the world), (sx, sy, sz) (the same for every
    body), or {body name: number or (sx, sy, sz)} (bodies not named keep 1; "world"
    scales what is attached to the world body). lengthrange: "scale-tool", "keep",
    "remove" (module docstring) or {muscle name: (low, high)} to set (others kept).
    flatten: one file, every `<include>` replaced by its file's elements (as MuJoCo
    reads it; muscleopt's MJCF writer edits one file). Returns the files written and
    notes of what was left unscaled. The copy is compiled by MuJoCo before it is returned.
    """
    import mujoco

    if not isinstance(lengthrange, Mapping) and lengthrange not in ("scale-tool", "keep", "remove"):
        raise ScaleError(f"lengthrange must be scale-tool, keep or remove, not {lengthrange!r}")
    source = Path(source).resolve()
    destination = Path(destination_folder)
    destination.mkdir(parents=True, exist_ok=True)
    files = _ModelFiles(source)
    scaler = _Scaler(files, factors)
    scaler.run()
    _output_names(files)
    _absolute_directories(files)
    paths = _write(files, destination, overwrite)
    top_level = destination / files.top.output_name
    notes = list(scaler.notes)
    ratios: dict[str, float] = {}
    try:
        scaled_model = mujoco.MjModel.from_xml_path(str(top_level))
        if lengthrange != "keep":
            source_model = mujoco.MjModel.from_xml_path(str(source))
            ratios = _lengthranges(files, source_model, scaled_model, lengthrange, notes)
            _write(files, destination, overwrite=True)
            mujoco.MjModel.from_xml_path(str(top_level))
        if flatten:
            _inline_includes(files, files.top)
            for path in paths[1:]:
                path.unlink()
            paths = _write(files, destination, True, [files.top])
            mujoco.MjModel.from_xml_path(str(top_level))
    except ValueError as error:
        for path in paths:
            path.unlink(missing_ok=True)
        raise ScaleError(f"{top_level}: MuJoCo does not compile the scaled copy: {error}") from None
    return ScaledModel(top_level, tuple(paths), tuple(notes), ratios)


# ------------------------------------------------------------------ MyoSuite's models

def myosim_models_dir() -> Path:
    """The model folder of the installed `myo-sim` package (ImportError without it)."""
    import importlib.util

    spec = importlib.util.find_spec("myo_sim")
    if spec is None or spec.origin is None:
        raise ImportError("myo_sim is not installed (pip install myo-sim)")
    return Path(spec.origin).resolve().parent / "models"


# assets, tendons, muscles, chain of MyoLeg, relative to myo-sim's models folder
MYOLEGS_PARTS = ("leg/assets/myolegs_assets.xml", "leg/assets/myolegs_tendon.xml",
                 "leg/assets/myolegs_muscle.xml", "leg/assets/myolegs_chain.xml")
MYOSUITE_MODELS = ("myolegs", "myoarm")


def write_myosuite_top_level(name: str, folder, models_dir: Path | None = None) -> Path:
    """Write `<folder>/<name>.xml` for MyoSuite's "myolegs" or "myoarm".

    myolegs: our own few lines that include MyoLeg's assets, tendons, muscles and chain
    (by absolute path) under a root body welded to the world, as myo_sim's compose does
    (80 muscles). myoarm: the arm's chest muscles end on the torso, so its chain cannot
    stand alone; this is myo_sim's own composition ("myoarm_r": passive torso, right arm,
    63 muscles) written by MjSpec.to_xml, one file (its nested unnamed default class,
    which MuJoCo 3.17 writes but cannot read, is named myoarm_r_main).
    """
    if name == "myoarm":
        return _write_myoarm(Path(folder))
    if name != "myolegs":
        raise ScaleError(f"no top level for {name!r}: one of {', '.join(MYOSUITE_MODELS)}")
    models = (models_dir or myosim_models_dir()).resolve()
    assets, tendons, muscles, chain = (models / part for part in MYOLEGS_PARTS)
    text = f"""<mujoco model="{name}_muscleopt">
    <!-- muscleopt test data: MyoSuite's {name} from the installed myo-sim package -->
    <include file="{assets}"/>
    <include file="{tendons}"/>
    <include file="{muscles}"/>
    <compiler angle="radian" meshdir="{models}" texturedir="{models}"/>
    <worldbody>
        <body name="{name}_root">
            <include file="{chain}"/>
        </body>
    </worldbody>
</mujoco>
"""
    path = Path(folder) / f"{name}.xml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _write_myoarm(folder: Path) -> Path:
    import warnings

    import mujoco
    import myo_sim

    # MuJoCo warns "Attaching a spec with an empty prefix ..." into MUJOCO_LOG.TXT in the
    # working folder, and Python warns too: neither is ours to show
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: None)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            text = myo_sim.load_spec("myoarm_r").to_xml()
    finally:
        mujoco.set_mju_user_warning(previous)
    lines = text.split("\n")
    unnamed = [i for i, line in enumerate(lines) if line.strip() == "<default>"]
    for i in unnamed[1:]:
        lines[i] = lines[i].replace("<default>", '<default class="myoarm_r_main">')
    path = folder / "myoarm.xml"
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines))
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model", nargs="?", help="MJCF file to scale")
    parser.add_argument("out", help="destination folder")
    parser.add_argument("--factor", type=float, nargs="+", default=[1.0],
                        help="one factor, or sx sy sz, for every body")
    parser.add_argument("--lengthrange", default="scale-tool", choices=("scale-tool", "keep", "remove"))
    parser.add_argument("--myolegs", action="store_true", help="write MyoLeg's top level into OUT")
    parser.add_argument("--myoarm", action="store_true", help="write MyoArm's top level into OUT")
    parser.add_argument("--flatten", action="store_true", help="write one file, includes inlined")
    parser.add_argument("--force", action="store_true")
    arguments = parser.parse_args(argv)
    if arguments.myolegs or arguments.myoarm:
        for name in ("myolegs",) * arguments.myolegs + ("myoarm",) * arguments.myoarm:
            print(write_myosuite_top_level(name, arguments.out))
        return 0
    if arguments.model is None:
        parser.error("MODEL is required")
    factor = arguments.factor[0] if len(arguments.factor) == 1 else tuple(arguments.factor)
    try:
        result = write_scaled_mjcf(arguments.model, arguments.out, factor,
                                   lengthrange=arguments.lengthrange, flatten=arguments.flatten,
                                   overwrite=arguments.force)
    except ScaleError as error:
        print(f"error: {error}", file=__import__("sys").stderr)
        return 2
    print(result.top_level)
    for note in result.notes:
        print(f"note: {note}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
