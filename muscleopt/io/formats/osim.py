"""Read OpenSim model files (.osim, document versions 20303 to 4xxxx) into a
plain ``Model`` description.

Format 4.x (Version >= 40000): joints in a JointSet, connected through
sockets to PhysicalOffsetFrames. Format 3.x: joints nested in their child
body, with ``location_in_parent``/``orientation_in_parent`` (the parent
frame) and ``location``/``orientation`` (the child frame). Orientations are
body-fixed XYZ Euler angles in both. Units as in the file: metres, radians.
"""
from __future__ import annotations

from dataclasses import replace
import math
from graphlib import CycleError, TopologicalSorter
from pathlib import Path
from typing import Any

import numpy as np

from muscleopt.constants import MAX_MAGNITUDE
from muscleopt.errors import ModelError, UnsupportedError
from muscleopt.io.xml import display_tag, parse_xml, value_text
from muscleopt.mechanics.muscles import MUSCLE_TYPE_REGISTRY, muscle_type
from muscleopt.paths.wrapping.surfaces import WRAP_TYPES, wrap_surface
from muscleopt.model import functions as fn
from muscleopt.model.description import (
    GROUND, Body, Coordinate, CoordinateCoupler, Frame, Joint, Model, Muscle, PathPoint, PathWrap,
    Source, Transform, TransformAxis, WrapObject, order_couplers)

# The muscle types and wrap surfaces muscleopt knows (their registries).
MUSCLE_TYPES = tuple(t.name for t in MUSCLE_TYPE_REGISTRY if t.opensim)
JOINT_TYPES = ("CustomJoint", "PinJoint", "SliderJoint", "WeldJoint", "UniversalJoint",
               "BallJoint", "GimbalJoint", "FreeJoint", "PlanarJoint")
PATH_WRAP_METHODS = ("hybrid", "midpoint", "axial")
# WrapObject::extendFinalizeFromProperties: the side of the surface a path may wrap on.
QUADRANTS = ("all", "ALL", "All", "Unassigned",
             *(f"{sign}{axis}" for sign in ("", "+", "-") for axis in "xyzXYZ"))
_X, _Y, _Z = np.eye(3)


def body_fixed_xyz(angles) -> np.ndarray:
    """Rotation matrix of body-fixed X-Y-Z Euler angles (Simbody's BodyRotationSequence XYZ)."""
    a, b, c = angles
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rx @ ry @ rz


def _motion_type(name, rotations, translations) -> str:
    """OpenSim 4's Coordinate motion type, from the transform axes it drives
    (CustomJoint.extendConnectToModel; the file's <motion_type> is not used):
    an axis that is the coordinate itself (LinearFunction, slope +-1) makes it
    rotational or translational, the last such axis winning; only other
    functions make it coupled."""
    motion = None
    for kind, axes in (("rotational", rotations), ("translational", translations)):
        for axis in axes:
            if name not in axis.coordinates:
                continue
            function = axis.function
            if isinstance(function, fn.LinearFunction) and abs(function.slope) == 1.0:
                motion = kind
            elif motion is None:
                motion = "coupled"
    return motion or "rotational"


class OsimReader:
    """Reads OpenSim XML: the element helpers (numbers, flags, functions,
    properties, wrap objects) work on any element in OpenSim's vocabulary,
    so the URDF muscles reader uses them too; ``load`` reads a whole .osim
    document and ``read`` turns it into a ``Model``."""

    def __init__(self, path: str, version: int = 40000):
        self.path = path
        self.version = version
        self.unsupported: list[str] = []
        self.unsupported_wraps: dict[str, str] = {}  # name -> type
        self.placed: set[str] = set()  # bodies connected to ground
        self.defaults: dict[str, object] = {}
        self.ground = GROUND
        self.body_elements: dict[str, Any] = {}  # body name -> element (4.x)
        self.frames: dict[Any, Frame] = {}  # frame element -> Frame (4.x)
        self.resolving: set = set()  # offset frames being resolved (cycles)
        self.subcomponent_index: dict[Any, dict[str, Any]] = {}

    @classmethod
    def load(cls, path: str) -> "OsimReader":
        reader = cls(path)
        reader.tree = parse_xml(path, shared=True)  # read only: the writer may parse it again
        root = reader.tree.getroot()
        if not isinstance(root.tag, str) or root.tag != "OpenSimDocument":
            raise ModelError(f"not an OpenSim model (root element is <{root.tag}>, "
                             "expected <OpenSimDocument>)", path, root.sourceline)
        try:
            reader.version = int(root.get("Version", "0"))
        except ValueError:
            raise ModelError("OpenSimDocument Version is not a number", path, root.sourceline) from None
        models = [child for child in root if child.tag == "Model"]
        if len(models) != 1:
            raise ModelError("expected exactly one <Model> element", path, root.sourceline)
        reader.model = models[0]
        return reader

    # -- small element helpers -------------------------------------------------
    def source(self, element) -> Source:
        name = element.get("name")
        label = f"<{display_tag(element.tag)}{' name=' + repr(name) if name else ''}>"
        return Source(self.path, element.sourceline, label)

    def error(self, element, message: str, kind=ModelError) -> ModelError:
        source = self.source(element)
        return kind(message, self.path, source.line, source.element)

    def child(self, element, tag: str):
        plain = _PLAIN_TAGS.get(tag)
        if plain is None:
            plain = tag.isidentifier()
            if len(_PLAIN_TAGS) < 4096:  # (a file's own tags too: bounded)
                _PLAIN_TAGS[tag] = plain
        if plain:
            # lxml's filter in C: the first child element so named (comments and
            # processing instructions skipped), without a Python loop. (Only plain
            # names: lxml reads '*' and '{...}' as wildcards and namespaces.)
            return next(element.iterchildren(tag), None)
        for node in element:
            if node.tag == tag:
                return node
        return None

    def value(self, node) -> str | None:
        """A value element's text as OpenSim reads it (its one text node, also
        after a comment), stripped; None when it has none."""
        if len(node) == 0:  # no child nodes: value_text's first case, without its call
            text = node.text
            return (text.strip() or None) if text is not None else None
        return value_text(node, self.path)

    def text(self, element, tag: str, default: str | None = None) -> str | None:
        node = self.child(element, tag)
        text = None if node is None else self.value(node)
        return default if text is None else text

    def floats(self, element, tag: str, count: int | None = None, default=None) -> np.ndarray | None:
        node = self.child(element, tag)
        text = None if node is None else self.value(node)
        if text is None:
            if default is None:
                return None
            return np.asarray(default, dtype=float)
        return np.array(self.numbers(node, text, count))

    def parse_floats(self, node, count: int | None = None) -> np.ndarray:
        return np.array(self.numbers(node, self.value(node) or "", count))

    def numbers(self, node, text: str, count: int | None = None) -> list[float]:
        """The numbers of ``node``'s text, checked (``count`` of them, finite,
        at most MAX_MAGNITUDE), as a list: most elements hold one to three, and
        Python's loop costs less than numpy's reductions for those."""
        try:
            numbers = list(map(float, text.split()))
        except ValueError:
            raise self.error(node, f"<{node.tag}> must hold numbers, got {text!r}") from None
        if count is not None and len(numbers) != count:
            raise self.error(node, f"<{node.tag}> must hold {count} numbers, got {len(numbers)}")
        return self.check_list(node, numbers)

    def check_numbers(self, node, values: np.ndarray) -> np.ndarray:
        self.check_list(node, values.ravel().tolist())
        return values

    def check_list(self, node, numbers: list[float]) -> list[float]:
        if len(numbers) == 1 and -MAX_MAGNITUDE <= numbers[0] <= MAX_MAGNITUDE:
            return numbers  # (the usual one number: False for nan and inf too)
        if not all(map(math.isfinite, numbers)):
            raise self.error(node, f"<{node.tag}> holds a value that is not finite")
        if max(map(abs, numbers), default=0.0) > MAX_MAGNITUDE:
            raise self.error(node, f"<{node.tag}> holds a value larger than {MAX_MAGNITUDE:g} "
                             "in magnitude")
        return numbers

    def number(self, element, tag: str, default: float | None = None) -> float | None:
        return self.number_in(self.child(element, tag), default)

    def number_in(self, node, default: float | None = None) -> float | None:
        """``number`` of the child element found already (None: none)."""
        text = None if node is None else self.value(node)
        if text is None:
            return None if default is None else float(default)
        return self.numbers(node, text, 1)[0]

    def flag(self, element, tag: str, default: bool) -> bool:
        value = self.text(element, tag)
        if value is None:
            return default
        lowered = value.lower()
        if lowered in ("true", "1"):
            return True
        if lowered in ("false", "0"):
            return False
        raise self.error(self.child(element, tag), f"<{tag}> must be true or false, got {value!r}")

    def objects(self, element, set_tag: str):
        """Children of <set_tag><objects>...; nothing when absent."""
        holder = self.child(element, set_tag) if element is not None else None
        if holder is None:
            return []
        objects = self.child(holder, "objects")
        if objects is None:
            return []
        return [node for node in objects if isinstance(node.tag, str)]

    # -- functions ---------------------------------------------------------------
    def function_in(self, holder) -> fn.Function | None:
        """The function held by ``holder`` (e.g. <function><LinearFunction>...)."""
        if holder is None:
            return None
        nodes = [node for node in holder if isinstance(node.tag, str)]
        if not nodes:
            return None
        if len(nodes) > 1:
            raise self.error(holder, "expected one function")
        return self.function(nodes[0])

    def function_property(self, element, name: str) -> fn.Function | None:
        """The function property ``name`` of ``element``: either wrapped,
        <name><SimmSpline>..</name> (3.x), or named, <SimmSpline name="name"> (4.x)."""
        holder = self.child(element, name)
        if holder is not None:
            return self.function_in(holder)
        for node in element:
            # Any element named so is the function: an unknown type is an error
            # (function() says so), never silently the default.
            if isinstance(node.tag, str) and node.get("name") == name:
                return self.function(node)
        return None

    def function(self, node) -> fn.Function:
        tag = node.tag
        if tag == "Constant":
            return fn.Constant(self.number(node, "value", 0.0))
        if tag == "LinearFunction":
            coefficients = self.floats(node, "coefficients", default=[1.0, 0.0])
            if coefficients.size != 2:
                raise self.error(node, "LinearFunction needs 2 coefficients (slope, intercept)")
            return fn.LinearFunction(float(coefficients[0]), float(coefficients[1]))
        if tag == "PolynomialFunction":
            coefficients = self.floats(node, "coefficients", default=[1.0])
            return fn.PolynomialFunction(tuple(float(c) for c in coefficients))
        if tag == "MultiplierFunction":
            inner = self.function_property(node, "function")
            if inner is None:
                raise self.error(node, "MultiplierFunction without a function")
            return fn.MultiplierFunction(inner, self.number(node, "scale", 1.0))
        if tag in ("SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction",
                   "PiecewiseConstantFunction"):
            x = self.floats(node, "x")
            y = self.floats(node, "y")
            if x is None or y is None or x.size != y.size or x.size < 1:
                raise self.error(node, f"{tag} needs <x> and <y> of the same, nonzero length")
            if np.any(np.diff(x) <= 0):
                raise self.error(node, f"{tag} <x> values must increase")
            if tag == "PiecewiseConstantFunction":
                return fn.PiecewiseConstantFunction(x, y)
            if tag == "PiecewiseLinearFunction":
                return fn.PiecewiseLinearFunction.fit(x, y)
            if x.size < 2:
                raise self.error(node, f"{tag} needs at least 2 points")
            return (fn.SimmSpline if tag == "SimmSpline" else fn.NaturalCubicSpline).fit(x, y)
        if tag == "GCVSpline":
            return self.gcv_spline(node)
        raise self.error(node, f"function type {tag} is not supported", UnsupportedError)

    def gcv_spline(self, node) -> fn.Function:
        x, y = self.floats(node, "x"), self.floats(node, "y")
        if x is None or y is None or x.size != y.size or x.size < 1:
            raise self.error(node, "GCVSpline needs <x> and <y> of the same, nonzero length")
        if np.any(np.diff(x) <= 0):
            raise self.error(node, "GCVSpline <x> values must increase")
        half_order = int(self.number(node, "half_order", 0.0))
        if self.number(node, "error_variance", 0.0) != 0.0:
            raise self.error(node, "smoothing GCVSplines (error_variance other than 0) are not "
                             "supported", UnsupportedError)
        if half_order < 1 or x.size < half_order:
            raise self.error(node, f"GCVSpline needs half_order >= 1 and at least half_order "
                             f"points (half_order {half_order}, {x.size} points)")
        return fn.GCVSpline.fit(x, y, half_order)

    # -- component paths and frames (format 4.x) -------------------------------------
    def offset_frame(self, node) -> tuple[str, Transform]:
        """A PhysicalOffsetFrame: (socket_parent path, transform)."""
        parent = self.text(node, "socket_parent")
        if parent is None:
            raise self.error(node, "PhysicalOffsetFrame without <socket_parent>")
        translation = self.floats(node, "translation", 3, [0, 0, 0])
        orientation = self.floats(node, "orientation", 3, [0, 0, 0])
        return parent, Transform(body_fixed_xyz(orientation), translation)

    def is_component(self, element) -> bool:
        """Whether ``element`` is a level of OpenSim's component tree (the
        model, or a named object that is not a plain Set)."""
        if element is self.model:
            return True
        return (element.tag not in _PLAIN_SETS and element.tag not in _NOT_COMPONENTS
                and (element.get("name") is not None or element.tag in _FIXED_NAMES))

    def owner(self, element):
        """The component owning ``element`` (``..`` in a path), None above the model."""
        if element is self.model:
            return None
        parent = element.getparent()
        while parent is not None and not self.is_component(parent):
            parent = parent.getparent()
        return parent

    def subcomponents(self, element) -> dict[str, Any]:
        """{name: element} of the components ``element`` owns: named object
        properties, the entries of list properties (<components>, <frames>,
        <coordinates>...) and of Sets; the first of a name wins, as in
        Component::findImmediateSubcomponentByName."""
        index = self.subcomponent_index.get(element)
        if index is not None:
            return index
        index = {}

        def add(node):
            if not isinstance(node.tag, str) or node.tag in _NOT_COMPONENTS:
                return
            name = _FIXED_NAMES.get(node.tag) or node.get("name")
            if name is None or node.tag in _PLAIN_SETS:
                for inner in node:  # a list property, a Set's <objects>, a plain Set
                    add(inner)
            else:
                index.setdefault(name, node)

        for node in element:
            add(node)
        self.subcomponent_index[element] = index
        return index

    def resolve_path(self, owner, path: str, where):
        """The element a socket of ``owner`` names by ``path``, as OpenSim's
        Socket::finalizeConnection finds it: an absolute path from the model,
        a relative one from the socket's owner (``..`` is the owner's owner);
        None when nothing is there."""
        try:
            absolute, names = normalize_component_path(path)
        except ValueError as error:
            raise self.error(where, str(error)) from None
        current = self.model if absolute else owner
        for name in names:
            current = self.owner(current) if name == ".." else self.subcomponents(current).get(name)
            if current is None:
                return None
        return current

    def component_path(self, element) -> str:
        """The absolute path of a component element (as OpenSim prints it)."""
        names = []
        while element is not None and element is not self.model:
            names.append(_FIXED_NAMES.get(element.tag) or element.get("name"))
            element = self.owner(element)
        return "/" + "/".join(reversed(names))

    def socket_frame(self, owner, socket: str) -> Frame:
        """The physical frame the socket ``socket`` of ``owner`` connects to."""
        node = self.child(owner, socket)
        path = None if node is None else self.value(node)
        where = node if node is not None else owner
        if path is None:
            raise self.error(owner, f"missing <{socket}>")
        target = self.resolve_path(owner, path, where)
        if target is None:
            raise self.error(owner, f"frame {path!r} does not exist")
        return self.frame_of(target, path, owner)

    def frame_of(self, element, path: str = "", where=None) -> Frame:
        """A physical frame element as (body, offset in the body): bodies and
        ground are themselves, PhysicalOffsetFrames compose their offsets down
        to the body they are fixed on."""
        frame = self.frames.get(element)
        if frame is not None:
            return frame
        if element.tag == "Body" or element.tag == "Ground":
            name = self.ground if element.tag == "Ground" else element.get("name")
            if self.body_elements.get(name) is not element:
                raise self.error(element, "a body outside the model's BodySet is not supported",
                                 UnsupportedError)
            frame = Frame(name)
        elif element.tag == "PhysicalOffsetFrame":
            if element in self.resolving:
                raise self.error(element, "offset frames form a cycle")
            self.resolving.add(element)
            _, transform = self.offset_frame(element)
            parent = self.socket_frame(element, "socket_parent")
            self.resolving.discard(element)
            frame = Frame(parent.body, parent.offset.compose(transform))
        else:
            raise self.error(where if where is not None else element,
                             f"{path or self.component_path(element)!r} is a "
                             f"{display_tag(element.tag)}, not a physical frame (Body, Ground or "
                             "PhysicalOffsetFrame)")
        self.frames[element] = frame
        return frame

    # -- the model -----------------------------------------------------------------
    def read(self) -> Model:
        model = self.model
        holder = self.child(model, "defaults")
        self.defaults = {n.tag: n for n in (holder if holder is not None else [])
                         if isinstance(n.tag, str)}
        name = model.get("name", Path(self.path).stem)
        if self.version >= 40000:
            bodies, ground, joints, coordinates = self.read_skeleton_4()
        else:
            bodies, ground, joints, coordinates = self.read_skeleton_3()
        joints = self.order_joints(joints, ground, bodies)
        couplers = self.read_couplers(coordinates)
        wraps = self.read_wrap_objects(bodies, ground)
        muscles = self.read_muscles(bodies, coordinates, wraps)
        return Model(name=name, file=self.path, format="osim4" if self.version >= 40000 else "osim3",
                     version=self.version, bodies=bodies, joints=tuple(joints),
                     coordinates=coordinates, couplers=tuple(couplers), muscles=muscles,
                     wrap_objects=wraps, unsupported=tuple(self.unsupported), ground=ground,
                     gravity=self.floats(self.model, "gravity", 3, [0, -9.80665, 0]))

    def read_bodies(self, bodies: dict[str, Body]) -> dict[str, Body]:
        for node in self.objects(self.model, "BodySet"):
            if node.tag != "Body":
                raise self.error(node, f"body type {node.tag} is not supported", UnsupportedError)
            body_name = self.required_name(node)
            if body_name in bodies:
                raise self.error(node, f"duplicate body name {body_name!r}")
            if self.child(node, "inertia") is not None:
                inertia = self.floats(node, "inertia", 6)
            else:  # 3.x: one element per entry
                inertia = np.array([self.number(node, f"inertia_{axes}", 0.0)
                                    for axes in ("xx", "yy", "zz", "xy", "xz", "yz")])
            bodies[body_name] = Body(body_name, self.source(node), self.number(node, "mass", 0.0),
                                     self.floats(node, "mass_center", 3, [0, 0, 0]), inertia)
        return bodies

    def read_skeleton_4(self):
        model = self.model
        # OpenSim names the ground and the model's sets by their class,
        # whatever the file's name attribute says.
        ground_node = self.child(model, "Ground")
        ground = self.ground = GROUND
        bodies = self.read_bodies({ground: Body(ground, self.source(ground_node)
                                                if ground_node is not None else Source(self.path))})
        self.body_elements = {node.get("name"): node for node in self.objects(model, "BodySet")}
        if ground_node is not None:
            self.body_elements[ground] = ground_node
        joints, coordinates = [], {}
        for node in self.objects(model, "JointSet"):
            parent = self.socket_frame(node, "socket_parent_frame")
            child = self.socket_frame(node, "socket_child_frame")
            holder = self.child(node, "coordinates")
            coordinate_nodes = [c for c in (holder if holder is not None else []) if c.tag == "Coordinate"]
            joint = self.joint(node, parent, child, coordinate_nodes, coordinates)
            joints.append(joint)
        return bodies, ground, joints, coordinates

    def read_skeleton_3(self):
        model = self.model
        body_nodes = self.objects(model, "BodySet")
        bodies = self.read_bodies({})
        ground = "ground" if "ground" in bodies else (body_nodes[0].get("name") if body_nodes else "ground")
        bodies.setdefault(ground, Body(ground, Source(self.path)))
        joints, coordinates = [], {}
        for node in body_nodes:
            holder = self.child(node, "Joint")
            joint_nodes = [j for j in (holder if holder is not None else []) if isinstance(j.tag, str)]
            if not joint_nodes:
                continue
            joint_node = joint_nodes[0]
            parent_body = self.text(joint_node, "parent_body")
            if parent_body is None or parent_body not in bodies:
                raise self.error(joint_node, f"parent body {parent_body!r} does not exist")
            frame_values = {tag: self.legacy_frame_value(self.floats(joint_node, tag, 3, [0, 0, 0]))
                            for tag in ("orientation_in_parent", "location_in_parent",
                                        "orientation", "location")}
            parent = Frame(parent_body, Transform(body_fixed_xyz(frame_values["orientation_in_parent"]),
                                                  frame_values["location_in_parent"]))
            child = Frame(node.get("name"), Transform(body_fixed_xyz(frame_values["orientation"]),
                                                      frame_values["location"]))
            coordinate_nodes = self.objects(joint_node, "CoordinateSet")
            joints.append(self.joint(joint_node, parent, child, coordinate_nodes, coordinates))
        return bodies, ground, joints, coordinates

    def legacy_frame_value(self, values: np.ndarray) -> np.ndarray:
        """OpenSim 4 converts a pre-30505 joint's location/orientation into
        PhysicalOffsetFrames by printing them with C++'s default stream
        precision (Joint::updateFromXMLNode, XMLDocument::
        addPhysicalOffsetFrame30505_30517): 6 significant digits. Reproduce
        that rounding so that our kinematics are OpenSim 4's."""
        if self.version >= 30505:
            return values
        return np.array([float(f"{v:.6g}") for v in values])

    def required_name(self, node) -> str:
        name = node.get("name")
        if not name:
            raise self.error(node, "missing name attribute")
        return name

    # -- joints and coordinates ---------------------------------------------------
    def joint(self, node, parent: Frame, child: Frame, coordinate_nodes, coordinates) -> Joint:
        joint_name = self.required_name(node)
        if node.tag not in JOINT_TYPES:
            raise self.error(node, f"joint type {node.tag} is not supported", UnsupportedError)
        if self.flag(node, "reverse", False):
            raise self.error(node, "reversed joints are not supported", UnsupportedError)
        names = []
        for coordinate_node in coordinate_nodes:
            coordinate = self.coordinate(coordinate_node, joint_name)
            if coordinate.name in coordinates:
                raise self.error(coordinate_node, f"duplicate coordinate name {coordinate.name!r}")
            coordinates[coordinate.name] = coordinate
            names.append(coordinate.name)
        names = tuple(names)
        if node.tag == "CustomJoint":
            rotations, translations = self.spatial_transform(node, names)
        else:
            rotations, translations = self.standard_joint(node, names)
        for name in names:
            coordinates[name] = replace(coordinates[name],
                                        motion_type=_motion_type(name, rotations, translations))
        return Joint(joint_name, node.tag, parent, child, names, rotations, translations,
                     self.source(node))

    def coordinate(self, node, joint_name: str) -> Coordinate:
        name = self.required_name(node)
        value_range = self.floats(node, "range", 2, [-10.0, 10.0])
        if value_range[0] > value_range[1]:
            raise self.error(node, f"range minimum {value_range[0]} exceeds maximum {value_range[1]}")
        motion = self.text(node, "motion_type", "rotational")
        return Coordinate(name=name, joint=joint_name, motion_type=motion,
                          default_value=self.number(node, "default_value", 0.0),
                          range=(float(value_range[0]), float(value_range[1])),
                          locked=self.flag(node, "locked", False),
                          clamped=self.flag(node, "clamped", False), source=self.source(node))

    def spatial_transform(self, node, names):
        transform = self.child(node, "SpatialTransform")
        if transform is None:
            raise self.error(node, "CustomJoint without <SpatialTransform>")
        axes = {a.get("name"): a for a in transform if a.tag == "TransformAxis"}
        rotations, translations = [], []
        for kind, labels, out in (("rotation", ("rotation1", "rotation2", "rotation3"), rotations),
                                  ("translation", ("translation1", "translation2", "translation3"),
                                   translations)):
            for label in labels:
                axis_node = axes.get(label)
                if axis_node is None:
                    out.append(TransformAxis(label, kind, np.zeros(3), (), fn.Constant(0.0)))
                    continue
                axis = self.floats(axis_node, "axis", 3, [1, 0, 0])
                norm = np.linalg.norm(axis)
                coordinate_names = tuple((self.text(axis_node, "coordinates") or "").split())
                for coordinate_name in coordinate_names:
                    if coordinate_name not in names:
                        raise self.error(axis_node, f"coordinate {coordinate_name!r} is not a "
                                         f"coordinate of joint {node.get('name')!r}")
                function = self.function_property(axis_node, "function")
                if function is None:
                    # SpatialTransform::connectToJoint: identity for one coordinate, else zero.
                    if len(coordinate_names) == 1:
                        function = fn.LinearFunction(1.0, 0.0)
                    elif coordinate_names:
                        raise self.error(axis_node, "several coordinates but no function")
                    else:
                        function = fn.Constant(0.0)
                if len(coordinate_names) > 1 and not function.is_constant():
                    raise self.error(axis_node, "transform axes of several coordinates are not "
                                     "supported", UnsupportedError)
                if not coordinate_names and not function.is_constant():
                    function = fn.Constant(float(function(np.zeros(1))[0]))
                if norm == 0.0:
                    if function.is_constant() and float(function()) == 0.0:
                        axis = np.zeros(3)
                    else:
                        raise self.error(axis_node, "axis has zero length")
                else:
                    axis = axis / norm
                out.append(TransformAxis(label, kind, axis, coordinate_names, function))
        return tuple(rotations), tuple(translations)

    def standard_joint(self, node, names):
        """Express the standard joints in CustomJoint terms (the Simbody mobilizers
        they build: Pin about Z, Slider along X, Universal X then Y, Gimbal and
        Ball body-fixed X-Y-Z, Free rotations then translations, Planar Z, X, Y)."""
        def axis(kind, vector, coordinate):
            return TransformAxis(f"{kind}{coordinate}", kind, vector, (coordinate,),
                                 fn.LinearFunction(1.0, 0.0))

        def zero(kind):
            return TransformAxis(kind, kind, np.zeros(3), (), fn.Constant(0.0))

        layout = {
            "WeldJoint": ((), ()),
            "PinJoint": ((_Z,), ()),
            "SliderJoint": ((), (_X,)),
            "UniversalJoint": ((_X, _Y), ()),
            "GimbalJoint": ((_X, _Y, _Z), ()),
            "BallJoint": ((_X, _Y, _Z), ()),
            "FreeJoint": ((_X, _Y, _Z), (_X, _Y, _Z)),
            "PlanarJoint": ((_Z,), (_X, _Y)),
        }[node.tag]
        rotation_axes, translation_axes = layout
        expected = len(rotation_axes) + len(translation_axes)
        if len(names) != expected:
            raise self.error(node, f"{node.tag} needs {expected} coordinates, has {len(names)}")
        rotations = [axis("rotation", v, names[i]) for i, v in enumerate(rotation_axes)]
        translations = [axis("translation", v, names[len(rotation_axes) + i])
                        for i, v in enumerate(translation_axes)]
        rotations += [zero("rotation")] * (3 - len(rotations))
        translations += [zero("translation")] * (3 - len(translations))
        return tuple(rotations), tuple(translations)

    def order_joints(self, joints, ground, bodies):
        """Joints from ground outwards; each body has at most one joint."""
        by_child: dict[str, Joint] = {}
        for joint in joints:
            if joint.child.body not in bodies:
                raise ModelError(f"child body {joint.child.body!r} does not exist", self.path,
                                 joint.source.line, joint.source.element)
            if joint.parent.body not in bodies:
                raise ModelError(f"parent body {joint.parent.body!r} does not exist", self.path,
                                 joint.source.line, joint.source.element)
            if joint.child.body in by_child:
                raise ModelError(f"body {joint.child.body!r} is the child of two joints "
                                 "(closed loops are not supported)", self.path,
                                 joint.source.line, joint.source.element)
            if joint.child.body == ground:
                raise ModelError("ground cannot be a joint's child", self.path, joint.source.line,
                                 joint.source.element)
            by_child[joint.child.body] = joint

        def not_connected(joint):
            return ModelError(f"body {joint.child.body!r} is not connected to ground "
                              "(a cycle in the body tree)", self.path, joint.source.line,
                              joint.source.element)

        try:
            order = list(TopologicalSorter({b: [j.parent.body] for b, j in by_child.items()})
                         .static_order())
        except CycleError as cycle:
            raise not_connected(by_child[cycle.args[1][0]]) from None
        ordered, placed = [], {ground}
        for body in order:  # parents first: a parent not placed is not connected to ground
            joint = by_child.get(body)
            if joint is None:
                continue
            if joint.parent.body not in placed:
                raise not_connected(joint)
            ordered.append(joint)
            placed.add(body)
        for body in bodies:
            if body not in placed:
                self.unsupported.append(f"body {body!r} has no joint and is not part of the skeleton")
        self.placed = placed
        return ordered

    def connected(self, body: str) -> bool:
        return body in self.placed

    def read_couplers(self, coordinates):
        couplers = []
        for node in self.objects(self.model, "ConstraintSet"):
            if node.tag != "CoordinateCouplerConstraint":
                self.unsupported.append(f"{self.source(node)}: constraint type {node.tag} is ignored")
                continue
            if self.flag(node, "isDisabled", False) or not self.flag(node, "isEnforced", True):
                continue
            dependent = self.text(node, "dependent_coordinate_name")
            independents = tuple((self.text(node, "independent_coordinate_names") or "").split())
            for coordinate in (dependent, *independents):
                if coordinate not in coordinates:
                    raise self.error(node, f"coordinate {coordinate!r} does not exist")
            if len(independents) != 1:
                raise self.error(node, "couplers with several independent coordinates are not "
                                 "supported", UnsupportedError)
            function = self.function_property(node, "coupled_coordinates_function")
            if function is None:
                raise self.error(node, "coupler without <coupled_coordinates_function>")
            scale = self.number(node, "scale_factor", 1.0)
            if scale != 1.0:
                function = fn.MultiplierFunction(function, scale)
            couplers.append(CoordinateCoupler(node.get("name", dependent), dependent, independents,
                                              function, self.source(node)))
        return order_couplers(couplers)

    # -- wrap objects ----------------------------------------------------------------
    def read_wrap_objects(self, bodies, ground):
        wraps: dict[str, WrapObject] = {}
        holders = [(Frame(n.get("name")), n) for n in self.objects(self.model, "BodySet")]
        ground_node = self.child(self.model, "Ground")
        if ground_node is not None:
            holders.append((Frame(ground), ground_node))
        if self.version >= 40000:
            # Every physical frame holds wrap objects (PhysicalFrame's WrapObjectSet).
            holders += [(self.frame_of(n), n) for n in self.model.iter("PhysicalOffsetFrame")
                        if self.objects(n, "WrapObjectSet")
                        and not any(a.tag == "defaults" for a in n.iterancestors())]
        for frame, node in holders:
            for wrap_node in self.objects(node, "WrapObjectSet"):
                name = self.required_name(wrap_node)
                if wrap_node.tag not in WRAP_TYPES:
                    # Only an error when a path uses it (read_muscles says so).
                    self.unsupported.append(f"{self.source(wrap_node)}: wrap type {wrap_node.tag} "
                                            "is not supported")
                    self.unsupported_wraps[name] = wrap_node.tag
                    continue
                if name in wraps:
                    raise self.error(wrap_node, f"duplicate wrap object name {name!r}")
                wraps[name] = self.wrap_object(wrap_node, frame.body, frame.offset)
        return wraps

    def wrap_object(self, wrap_node, body: str, frame: Transform | None = None) -> WrapObject:
        """A wrap surface on ``body``, its sizes checked (used by the URDF reader
        too); ``frame`` places the frame holding it in the body."""
        name = wrap_node.get("name")
        surface = wrap_surface(wrap_node.tag)
        sizes: dict[str, Any] = {}
        for size in surface.size_tags:  # the elements its dimensions dataclass names
            value = (self.number(wrap_node, size.tag) if size.count == 1
                     else self.floats(wrap_node, size.tag, size.count))
            if value is None:
                raise self.error(wrap_node, f"{wrap_node.tag} without <{size.tag}>")
            if not np.all(np.asarray(value) > 0):
                raise self.error(self.child(wrap_node, size.tag), f"wrap object <{size.tag}> must "
                                 f"be positive, got {value}")
            sizes[size.tag] = value
        quadrant = self.text(wrap_node, "quadrant", "all")
        if quadrant not in QUADRANTS:
            raise self.error(self.child(wrap_node, "quadrant"), f"quadrant {quadrant!r} of "
                             f"wrap object {name!r} is not one of all, x, +x, -x, y, +y, "
                             "-y, z, +z, -z")
        placement = Transform(
            body_fixed_xyz(self.floats(wrap_node, "xyz_body_rotation", 3, [0, 0, 0])),
            self.floats(wrap_node, "translation", 3, [0, 0, 0]))
        if frame is not None:
            placement = frame.compose(placement)
        return WrapObject(name, wrap_node.tag, body, placement, self.flag(wrap_node, "active", True),
                          quadrant, surface.dimensions_from_tags(sizes), self.source(wrap_node))

    # -- muscles -------------------------------------------------------------------
    def read_muscles(self, bodies, coordinates, wraps):
        muscles: dict[str, Muscle] = {}
        for node in self.objects(self.model, "ForceSet"):
            if node.tag not in MUSCLE_TYPES:
                if node.tag.endswith("Muscle") or "Muscle_" in node.tag:
                    raise self.error(node, f"muscle type {node.tag} is not supported (supported: "
                                     f"{', '.join(MUSCLE_TYPES)})", UnsupportedError)
                continue
            name = self.required_name(node)
            if name in muscles:
                raise self.error(node, f"duplicate muscle name {name!r}")
            muscles[name] = self.muscle(node, bodies, coordinates, wraps)
        return muscles

    def muscle(self, node, bodies, coordinates, wraps) -> Muscle:
        path_node = self.child(node, "GeometryPath")
        if path_node is None:
            # OpenSim 4.5's FunctionBasedPath and other path types.
            other = next((c for c in node if isinstance(c.tag, str) and c.tag.endswith("Path")), None)
            if other is not None:
                raise self.error(other, f"muscle path type {display_tag(other.tag)} is not "
                                 "supported (supported: GeometryPath)", UnsupportedError)
            raise self.error(node, "muscle without <GeometryPath>")
        points = tuple(self.path_point(p, bodies, coordinates)
                       for p in self.objects(path_node, "PathPointSet"))
        if len(points) < 2:
            raise self.error(path_node, "a muscle path needs at least 2 points")
        path_wraps = []
        for wrap_node in self.objects(path_node, "PathWrapSet"):
            wrap_name = self.text(wrap_node, "wrap_object")
            if wrap_name in self.unsupported_wraps:
                raise self.error(wrap_node, f"wrap object {wrap_name!r} is a "
                                 f"{self.unsupported_wraps[wrap_name]}, which is not supported "
                                 f"(supported: {', '.join(WRAP_TYPES)})", UnsupportedError)
            if wrap_name not in wraps:
                raise self.error(wrap_node, f"wrap object {wrap_name!r} does not exist")
            if not self.connected(wraps[wrap_name].body):
                raise self.error(wrap_node, f"wrap object {wrap_name!r} is on body "
                                 f"{wraps[wrap_name].body!r}, which is not connected to ground")
            value_range = self.floats(wrap_node, "range", 2, [-1, -1])
            if np.any(value_range != np.round(value_range)):
                raise self.error(self.child(wrap_node, "range"), "<range> of a PathWrap must hold "
                                 "two whole numbers (path point indices, -1 for the ends)")
            method = self.text(wrap_node, "method", "hybrid")
            if method not in PATH_WRAP_METHODS:
                raise self.error(self.child(wrap_node, "method"), f"wrap method {method!r} is not "
                                 f"one of {', '.join(PATH_WRAP_METHODS)}")
            path_wraps.append(PathWrap(wrap_name, method,
                                       (int(value_range[0]), int(value_range[1])),
                                       self.source(wrap_node)))
        # A property the muscle does not state comes from the file's <defaults>
        # object of its type, as OpenSim registers it (Object::
        # updateDefaultObjectsFromXMLNode).
        default_node = self.defaults.get(node.tag)
        own = [c for c in node if isinstance(c.tag, str) and c.tag != "GeometryPath"]
        first: dict[str, Any] = {}  # tag -> child(node, tag), from one pass over the children
        for c in own:
            first.setdefault(c.tag, c)
        inherited = [c for c in (default_node if default_node is not None else [])
                     if isinstance(c.tag, str) and c.tag != "GeometryPath"
                     and c.tag not in first]
        properties = {(child.get("name") or child.tag if child.tag in _FUNCTION_TAGS else
                       child.tag): self.property_value(child)  # (property_name, inline)
                      for child in (*inherited, *own)}
        values = {}
        for tag, default in (("max_isometric_force", None), ("optimal_fiber_length", None),
                             ("tendon_slack_length", None), ("pennation_angle_at_optimal", 0.0),
                             ("max_contraction_velocity", 10.0)):
            value = self.number_in(first.get(tag))
            if value is None and default_node is not None:
                value = self.number(default_node, tag)
            if value is None:
                value = default
            if value is None:
                raise self.error(node, f"missing <{tag}>")
            values[tag] = value
        for tag in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                    "max_contraction_velocity"):
            if not values[tag] > 0:
                raise self.error(first.get(tag), f"<{tag}> must be positive, got {values[tag]}")
        for tag, low in muscle_type(node.tag).lower_bounds.items():
            child = first.get(tag)
            if tag not in properties or child is None:
                continue
            value = properties[tag]
            if isinstance(value, bool) or not isinstance(value, float):
                raise self.error(child, f"<{tag}> must be a number, got {self.value(child) or ''!r}")
            if not value > low:
                raise self.error(child, f"<{tag}> must be greater than {low:g}, got {value:g}")
        if not 0 <= values["pennation_angle_at_optimal"] < math.pi / 2:
            raise self.error(first.get("pennation_angle_at_optimal"),
                             "pennation angle must be in [0, pi/2)")
        return Muscle(name=node.get("name"), type=node.tag, path=points, wraps=tuple(path_wraps),
                      properties=properties, source=self.source(node), **values)

    def property_name(self, node) -> str:
        if node.tag in _FUNCTION_TAGS and node.get("name"):
            return node.get("name")
        return node.tag

    def property_value(self, node):
        if node.tag in _FUNCTION_TAGS:
            return self.function(node)
        if len(node):  # (len counts every child node: most properties have none)
            children = [c for c in node if isinstance(c.tag, str)]
            if children:
                if len(children) == 1 and children[0].tag in _FUNCTION_TAGS:
                    return self.function(children[0])
                return {self.property_name(c): self.property_value(c) for c in children}
            text = self.value(node) or ""
        else:  # self.value's first case
            text = node.text
            text = text.strip() if text is not None else ""
        lowered = text.lower()
        if lowered == "true" or lowered == "false":
            return lowered == "true"
        try:
            numbers = list(map(float, text.split()))
        except ValueError:
            return text
        if numbers:
            self.check_list(node, numbers)
        if len(numbers) == 1:
            return numbers[0]
        return np.array(numbers) if numbers else text

    def path_point(self, node, bodies, coordinates) -> PathPoint:
        name = node.get("name", "")
        if self.version >= 40000:
            frame = self.socket_frame(node, "socket_parent_frame")
        else:
            body = self.text(node, "body")
            if body not in bodies:
                raise self.error(node, f"body {body!r} does not exist")
            frame = Frame(body)
        if not self.connected(frame.body):
            raise self.error(node, f"body {frame.body!r} of this path point has no joint: it is "
                             "not connected to ground")
        location = self.floats(node, "location", 3, [0, 0, 0])
        if node.tag == "PathPoint":
            return PathPoint(name, "fixed", frame, location, self.source(node))
        if node.tag == "ConditionalPathPoint":
            coordinate = self.coordinate_reference(node, "socket_coordinate", "coordinate", coordinates)
            value_range = self.floats(node, "range", 2, [-0.1, 0.1])
            return PathPoint(name, "conditional", frame, location, self.source(node), coordinate,
                             (float(value_range[0]), float(value_range[1])))
        if node.tag == "MovingPathPoint":
            functions = []
            for axis in "xyz":
                function = self.function_property(node, f"{axis}_location")
                coordinate = self.coordinate_reference(node, f"socket_{axis}_coordinate",
                                                       f"{axis}_coordinate", coordinates,
                                                       required=False)
                if function is None:
                    function = fn.Constant(0.0)
                functions.append((coordinate, function))
            return PathPoint(name, "moving", frame, location, self.source(node),
                             location_functions=tuple(functions))
        raise self.error(node, f"path point type {node.tag} is not supported", UnsupportedError)

    def coordinate_reference(self, node, socket_tag, old_tag, coordinates, required=True):
        """The coordinate a path point depends on: a socket (4.x, a component
        path) or a name (3.x)."""
        socket = self.text(node, socket_tag) if self.version >= 40000 else None
        reference = socket or self.text(node, old_tag)
        if reference is None:
            if required:
                raise self.error(node, f"missing <{socket_tag if self.version >= 40000 else old_tag}>")
            return None
        if socket is not None:
            target = self.resolve_path(node, socket, self.child(node, socket_tag))
            if target is None or target.tag != "Coordinate":
                what = "does not exist" if target is None else f"is a {display_tag(target.tag)}"
                raise self.error(node, f"coordinate {reference!r} {what}")
            coordinate = target.get("name")
        else:
            coordinate = reference
        if coordinate not in coordinates:
            raise self.error(node, f"coordinate {reference!r} does not exist")
        return coordinate


def normalize_component_path(path: str) -> tuple[bool, tuple[str, ...]]:
    """``_normalize_component_path``, remembered: a model's sockets name a few
    hundred paths, most of them many times."""
    normalized = _NORMALIZED.get(path)
    if normalized is None:
        normalized = _normalize_component_path(path)
        if len(_NORMALIZED) < 65536:
            _NORMALIZED[path] = normalized
    return normalized


_NORMALIZED: dict[str, tuple[bool, tuple[str, ...]]] = {}


def _normalize_component_path(path: str) -> tuple[bool, tuple[str, ...]]:
    """(absolute, elements) of an OpenSim component path, reduced as
    ComponentPath's constructor does: repeated and trailing separators
    dropped, "." elements removed, "x/.." cancelled; ".." may only lead a
    relative path. ValueError where OpenSim throws."""
    if any(c in path for c in _PATH_INVALID_CHARACTERS):
        raise ValueError(f"component path {path!r} holds a character OpenSim does not allow "
                         "(backslash, *, +, space, tab or newline)")
    absolute = path.startswith("/")
    elements: list[str] = []
    leading = 0  # ".." elements before the first name
    started = False
    for element in path.split("/"):
        if element in ("", "."):
            continue
        if element != "..":
            started = True
            elements.append(element)
        elif not started:
            if absolute:
                raise ValueError(f"component path {path!r} is absolute but starts with '..'")
            leading += 1
        elif elements:
            elements.pop()
        else:
            raise ValueError(f"component path {path!r} steps above its start with '..'")
    return absolute, ("..",) * leading + tuple(elements)


_PATH_INVALID_CHARACTERS = "\\*+ \t\n"
# Whether a tag is a plain name (OsimReader.child), by tag: the few dozen
# property names of a model, asked ~40 000 times a Rajagopal read.
_PLAIN_TAGS: dict[str, bool] = {}
# Components whose name is their class's, not the file's name attribute
# (Model::constructProperties; the ground and a frame's wrap object set).
_FIXED_NAMES = {tag: tag.lower() for tag in (
    "BodySet", "JointSet", "ControllerSet", "ConstraintSet", "ForceSet", "MarkerSet",
    "ContactGeometrySet", "ProbeSet", "ComponentSet", "WrapObjectSet")}
_FIXED_NAMES["Ground"] = GROUND
_FIXED_NAMES["GeometryPath"] = "path"  # the property of a PathActuator, Ligament, PathSpring
# Sets that are plain Sets, not components: their objects are components of
# the Set's owner (a path point of a muscle is /forceset/<muscle>/<path>/<point>).
_PLAIN_SETS = ("PathPointSet", "PathWrapSet")
# Named objects that are not components (and hold none a socket could name).
_NOT_COMPONENTS = ("defaults", "SpatialTransform", "ObjectGroup", "groups")

_FUNCTION_TAGS = frozenset(("Constant", "LinearFunction", "PolynomialFunction", "MultiplierFunction",
                  "SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction",
                  "PiecewiseConstantFunction", "GCVSpline", "StepFunction", "Sine",
                  "ExpressionBasedFunction"))


def read_osim(path) -> Model:
    """Read an OpenSim model file into a ``Model`` description."""
    return OsimReader.load(str(path)).read()
