"""URDF models with muscles: read them into a ``Model`` description, and
write new muscle parameters back changing nothing else.

The skeleton is loaded with Pinocchio's own URDF parser
(``pinocchio.buildModelFromXML``, urdfdom) and converted: every URDF link is a
body, the root link is ground, every URDF joint a ``Joint`` whose parent
frame is the joint origin on the parent link (recovered from Pinocchio's
frames, since Pinocchio folds fixed joints into their parent's body) and
whose axis is the Pinocchio joint's motion subspace:

* ``revolute``: one rotation about the axis, a ``LinearFunction(1, 0)`` of the
  coordinate named like the joint, ranged by ``<limit lower upper>``;
* ``continuous``: the same, ranged [-pi, pi] unless a ``<Coordinate>``
  element of the muscles document gives a range (URDF has none);
* ``prismatic``: one translation along the axis, ranged by the limits;
* ``fixed``: a weld, no coordinate;
* ``mimic``: the joint's coordinate is coupled,
  ``q = multiplier * q_mimicked + offset`` (a ``CoordinateCoupler`` with a
  ``LinearFunction``). Pinocchio 4.1 builds mimic joints only between joints
  of the same configuration size (``mimic=True`` fails for a continuous
  mimicked joint), so the URDF is parsed with ``mimic=False`` (each mimic
  joint an ordinary joint) and ``<mimic>`` is read here with lxml.

``floating`` and ``planar`` joints are not supported. The default pose is
zero unless a ``<Coordinate>`` element gives a ``default_value``.

The muscles are a ``<muscles>`` document (schema: muscleopt.io.formats.urdf_schema,
docs/urdf-muscles.md) embedded under ``<robot>`` (Pinocchio/urdfdom ignore
it) or in a separate file given as ``muscles``. Muscles, wrap objects and
path points mirror OpenSim's elements, so ``Muscle.properties`` holds what
the .osim reader gives for the same elements.

Writing: the new values replace the text of the muscles' elements in the
file that holds the muscles — the URDF itself when embedded, else the
muscles file — and every other byte is kept.

Units: metres, radians, newtons.
"""
from __future__ import annotations

import math
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from muscleopt.constants import MAX_MAGNITUDE
from muscleopt.errors import ModelError, UnsupportedError, UserError
from muscleopt.io.formats.osim import OsimReader
from muscleopt.io.formats.urdf_schema import MUSCLE_TYPES, schema
from muscleopt.io.xml import parse_xml
from muscleopt.io.xml_edit import write_child_values
from muscleopt.mechanics.muscles import muscle_type_of_element
from muscleopt.model import functions as fn
from muscleopt.model.description import (
    Body, Coordinate, CoordinateCoupler, Frame, Joint, Model, Muscle, PathPoint, PathWrap,
    Source, Transform, TransformAxis, WrapObject, order_couplers)
from muscleopt.paths.wrapping.surfaces import WRAP_TYPES

SCHEMA_VERSION = 1
MUSCLES_TAG = "muscles"
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed")
UNSUPPORTED_JOINT_TYPES = ("floating", "planar")
_INVALID_VALUE = re.compile(r"'(.*)' is not a valid value of the (?:local )?(?:atomic|list) type "
                            r"'(\w+)'")
_TYPE_WORDS = {"number": "a finite number", "positive": "a positive number",
               "nonNegative": "a number of at least 0", "flag": "true or false",
               "vector3": "3 numbers", "pair": "2 numbers", "radii": "3 numbers of at least 0",
               "integerPair": "2 integers", "quadrant": "a quadrant (all, x, +x, -x, y, ..., -z)",
               "wrapMethod": "hybrid, midpoint or axial", "name": "a name"}
_NUMBER_PATTERN = re.compile(r"\[facet 'pattern'\] The value '([^']*)' is not accepted by the "
                             r"pattern '[^']*'\.?")


def _label(element) -> str:
    """``<Tag name='x'>`` for named elements; ``<Tag name='x'>/child`` below them."""
    trail = []
    node = element
    while node is not None and isinstance(node.tag, str):
        name = node.get("name")
        if name is not None:
            head = f"<{node.tag} name={name!r}>"
            return "/".join([head, *reversed(trail)])
        if node.getparent() is None or node.tag in (MUSCLES_TAG, "robot"):
            break
        trail.append(node.tag)
        node = node.getparent()
    return f"<{element.tag}>"


def _source(path: str, element) -> Source:
    return Source(path, element.sourceline, _label(element))


def _error(path: str, element, message: str, kind=ModelError) -> ModelError:
    return kind(message, path, element.sourceline, _label(element))


def _floats(path: str, element, attribute: str, count: int, default) -> np.ndarray:
    text = element.get(attribute)
    if text is None:
        return np.asarray(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise _error(path, element, f"{attribute}={text!r} must hold numbers") from None
    if values.size != count:
        raise _error(path, element, f"{attribute}={text!r} must hold {count} numbers")
    if not np.all(np.isfinite(values)):
        raise _error(path, element, f"{attribute}={text!r} holds a value that is not finite")
    if np.any(np.abs(values) > MAX_MAGNITUDE):
        raise _error(path, element, f"{attribute}={text!r} holds a value larger than "
                     f"{MAX_MAGNITUDE:g} in magnitude")
    return values


def _transform(se3) -> Transform:
    return Transform(np.array(se3.rotation), np.array(se3.translation))


# -- the URDF, checked with lxml before Pinocchio parses it -------------------------------

class _UrdfElements:
    """The links and joints of a URDF as lxml elements, checked for the
    mistakes urdfdom would only print to stderr, so that they fail here with
    a located one-line message."""

    def __init__(self, path: str):
        self.path = path
        self.tree = parse_xml(path)
        self.root = self.tree.getroot()
        if not isinstance(self.root.tag, str) or self.root.tag != "robot":
            raise ModelError(f"not a URDF model (root element is <{self.root.tag}>, expected "
                             "<robot>)", path, self.root.sourceline)
        self.name = self.root.get("name")
        if not self.name:
            raise ModelError("<robot> needs a name attribute", path, self.root.sourceline, "<robot>")
        self.links: dict[str, Any] = {}
        for node in self.root:
            if node.tag == "link":
                name = node.get("name")
                if not name:
                    raise _error(path, node, "link without a name attribute")
                if name in self.links:
                    raise _error(path, node, f"duplicate link name {name!r}")
                self.links[name] = node
        if not self.links:
            raise ModelError("a URDF model needs at least one <link>", path, self.root.sourceline,
                             "<robot>")
        self.joints: dict[str, Any] = {}
        child_of: dict[str, str] = {}
        self.parent_of: dict[str, str] = {}
        for node in self.root:
            if node.tag != "joint":
                continue
            name = node.get("name")
            if not name:
                raise _error(path, node, "joint without a name attribute")
            if name in self.joints:
                raise _error(path, node, f"duplicate joint name {name!r}")
            kind = node.get("type")
            if kind in UNSUPPORTED_JOINT_TYPES:
                raise _error(path, node, f"{kind} joints are not supported", UnsupportedError)
            if kind not in JOINT_TYPES:
                raise _error(path, node, f"joint type {kind!r} is not a URDF joint type "
                             f"({', '.join(JOINT_TYPES + UNSUPPORTED_JOINT_TYPES)})")
            ends = {}
            for end in ("parent", "child"):
                element = node.find(end)
                link = element.get("link") if element is not None else None
                if link is None:
                    raise _error(path, node, f"joint without <{end} link=...>")
                if link not in self.links:
                    raise _error(path, element, f"{end} link {link!r} does not exist")
                ends[end] = link
            if ends["child"] in child_of:
                raise _error(path, node, f"link {ends['child']!r} is the child of two joints "
                             f"({child_of[ends['child']]!r} and {name!r}; closed loops are not "
                             "supported)")
            child_of[ends["child"]] = name
            self.parent_of[ends["child"]] = ends["parent"]
            origin = node.find("origin")
            if origin is not None:
                _floats(path, origin, "xyz", 3, [0, 0, 0])
                _floats(path, origin, "rpy", 3, [0, 0, 0])
            if kind != "fixed":
                axis = node.find("axis")
                if axis is not None and not np.linalg.norm(_floats(path, axis, "xyz", 3, [1, 0, 0])) > 0:
                    raise _error(path, axis, "the joint axis has zero length")
            if kind in ("revolute", "prismatic"):
                limit = node.find("limit")
                if limit is None:
                    raise _error(path, node, f"a {kind} joint needs <limit lower=... upper=...>")
                low = float(_floats(path, limit, "lower", 1, [0])[0])
                high = float(_floats(path, limit, "upper", 1, [0])[0])
                if low > high:
                    raise _error(path, limit, f"lower limit {low} exceeds upper limit {high}")
            self.joints[name] = node
        roots = [link for link in self.links if link not in child_of]
        if len(roots) != 1:
            if not roots:
                raise ModelError("the links form a cycle: no root link", path, self.root.sourceline,
                                 "<robot>")
            raise ModelError(f"the URDF has {len(roots)} root links ({', '.join(roots)}); it needs "
                             "exactly one (connect the others with joints)", path,
                             self.root.sourceline, "<robot>")
        self.root_link = roots[0]
        for link in self.links:  # every link reaches the root (no cycles)
            seen = {link}
            while link in self.parent_of:
                link = self.parent_of[link]
                if link in seen:
                    raise _error(path, self.links[link], f"link {link!r} is part of a cycle")
                seen.add(link)
        for name, node in self.joints.items():
            mimic = node.find("mimic")
            if mimic is None:
                continue
            if node.get("type") == "fixed":
                raise _error(path, mimic, "a fixed joint cannot mimic another joint")
            target = mimic.get("joint")
            if target not in self.joints:
                raise _error(path, mimic, f"mimicked joint {target!r} does not exist")
            if self.joints[target].get("type") == "fixed":
                raise _error(path, mimic, f"mimicked joint {target!r} is fixed")
            if target == name:
                raise _error(path, mimic, "a joint cannot mimic itself")
            for attribute in ("multiplier", "offset"):
                _floats(path, mimic, attribute, 1, [0])


def _pinocchio_model(path: str, text: str):
    """Pinocchio's model of the URDF text; urdfdom's messages on stderr are
    captured (and become the error message when parsing fails)."""
    import pinocchio as pin

    error, model, captured = None, None, ""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):
        saved = None
    with tempfile.TemporaryFile() as capture:
        if saved is not None:
            os.dup2(capture.fileno(), 2)
        try:
            model = pin.buildModelFromXML(text, False)
        except Exception as exception:  # pinocchio raises ValueError / RuntimeError
            error = exception
        finally:
            if saved is not None:
                os.dup2(saved, 2)
                os.close(saved)
        capture.seek(0)
        captured = capture.read().decode("utf-8", "replace")
    if error is not None:
        details = [line.strip() for line in captured.splitlines() if line.strip().startswith("Error:")]
        reason = details[0][len("Error:"):].strip() if details else str(error)
        raise ModelError(f"Pinocchio cannot load the URDF ({reason})", path)
    return model


# -- the muscles document ----------------------------------------------------------------

class _Properties(OsimReader):
    """The .osim reader's property, number and function parsing, for the
    muscles document's elements (the same OpenSim tags, read the same way)."""

    def source(self, element) -> Source:
        return _source(self.path, element)


def _schema_error(path: str, document, log) -> ModelError:
    entry = log[0] if len(log) else None
    if entry is None:
        return ModelError("does not follow the muscles schema", path, document.sourceline,
                          _label(document))
    message = entry.message.strip()
    element = None
    if entry.path and entry.path.startswith(f"/{MUSCLES_TAG}"):
        rest = entry.path[len(MUSCLES_TAG) + 1:]
        try:
            found = document.xpath("." + rest) if rest else [document]
            element = found[0] if found else None
        except Exception:  # an unusual path: keep the line only
            element = None
    match = re.match(r"Element '([^']*)'(, attribute '([^']*)')?: (.*)", message)
    if match:
        attribute, message = match.group(3), match.group(4)
        if attribute:
            message = f"attribute {attribute!r}: {message}"
    pattern = _NUMBER_PATTERN.search(message)
    if pattern:
        message = f"{pattern.group(1)!r} is not a finite number"
    invalid = _INVALID_VALUE.match(message)
    if invalid and invalid.group(2) in _TYPE_WORDS:
        message = f"{invalid.group(1)!r} is not {_TYPE_WORDS[invalid.group(2)]}"
    message = re.sub(r"^\[facet '[^']*'\] ", "", message)
    if message.startswith("This element is not expected") and element is not None \
            and element.getparent() is document:
        message = ("this element is not allowed here (expected Coordinate, "
                   f"{', '.join(WRAP_TYPES)} or a muscle: {', '.join(MUSCLE_TYPES)})")
    message = message.replace("This element is not expected.", "this element is not allowed here.")
    if element is not None:
        return ModelError(message.rstrip("."), path, element.sourceline, _label(element))
    return ModelError(message.rstrip("."), path, entry.line or None)


def _muscles_document(urdf: _UrdfElements, muscles_path):
    """(file, <muscles> element) or (None, None) when the model has no muscles."""
    embedded = [node for node in urdf.root if node.tag == MUSCLES_TAG]
    if len(embedded) > 1:
        raise _error(urdf.path, embedded[1], "a URDF holds at most one <muscles> element")
    if muscles_path is not None:
        if embedded:
            raise ModelError(f"the URDF embeds <muscles> (line {embedded[0].sourceline}) and "
                             f"--muscles-file {muscles_path} was given; give the muscles once",
                             urdf.path, embedded[0].sourceline, "<muscles>")
        path = str(muscles_path)
        root = parse_xml(path).getroot()
        if not isinstance(root.tag, str) or root.tag != MUSCLES_TAG:
            raise ModelError(f"not a muscles document (root element is <{root.tag}>, expected "
                             f"<{MUSCLES_TAG}>)", path, root.sourceline)
        return path, root
    if embedded:
        return urdf.path, embedded[0]
    return None, None


def _validate(path: str, document) -> None:
    validator = schema()
    if not validator.validate(document):
        raise _schema_error(path, document, validator.error_log)


# -- the reader ------------------------------------------------------------------------

class _UrdfReader:
    def __init__(self, path: str, muscles_path=None):
        self.path = path
        self.urdf = _UrdfElements(path)
        self.muscles_file, self.document = _muscles_document(self.urdf, muscles_path)
        if self.document is not None:
            _validate(self.muscles_file, self.document)
        self.unsupported: list[str] = []

    def read(self) -> Model:
        try:
            text = Path(self.path).read_bytes().decode("utf-8")
        except UnicodeDecodeError:  # another declared encoding: give Pinocchio the parsed text
            from lxml import etree
            text = etree.tostring(self.urdf.tree, encoding="unicode")
        pin_model = _pinocchio_model(self.path, text)
        bodies, joints, coordinates, couplers = self.skeleton(pin_model)
        wraps, muscles = {}, {}
        if self.document is not None:
            coordinates = self.coordinate_settings(coordinates)
            wraps = self.wrap_objects(bodies)
            muscles = self.muscles(bodies, coordinates, wraps)
        return Model(name=self.urdf.name, file=self.path, format="urdf", version=SCHEMA_VERSION,
                     bodies=bodies, joints=tuple(joints), coordinates=coordinates,
                     couplers=tuple(couplers), muscles=muscles, wrap_objects=wraps,
                     unsupported=tuple(self.unsupported), ground=self.urdf.root_link)

    # -- skeleton --------------------------------------------------------------------------
    def skeleton(self, pin_model):
        import pinocchio as pin

        urdf = self.urdf
        frames = pin_model.frames
        body_type, joint_types = pin.FrameType.BODY, (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT)
        link_of_frame = {k: f.name for k, f in enumerate(frames) if f.type == body_type}
        children: dict[int, int] = {}
        for k, frame in enumerate(frames):
            if frame.type == body_type:
                children.setdefault(frame.parentFrame, k)
        if urdf.root_link not in link_of_frame.values():
            raise ModelError(f"Pinocchio has no frame for the root link {urdf.root_link!r}", self.path)
        bodies = {urdf.root_link: Body(urdf.root_link, _source(self.path, urdf.links[urdf.root_link]))}
        joints, coordinates, mimics = [], {}, []
        for k, frame in enumerate(frames):
            if k == 0 or frame.type not in joint_types:
                continue
            name = frame.name
            node = urdf.joints.get(name)
            if node is None:
                raise ModelError(f"Pinocchio's joint {name!r} is not in the URDF", self.path)
            parent = frames[frame.parentFrame]
            child_index = children.get(k)
            if parent.type != body_type or child_index is None:
                raise ModelError(f"cannot recover the links of joint {name!r} from Pinocchio's frames",
                                 self.path, node.sourceline, _label(node))
            child = frames[child_index]
            if frame.type == pin.FrameType.FIXED_JOINT:
                origin = parent.placement.inverse() * frame.placement
            else:
                joint_id = frame.parentJoint
                if pin_model.parents[joint_id] != parent.parentJoint:
                    raise ModelError(f"cannot recover the origin of joint {name!r} from Pinocchio",
                                     self.path, node.sourceline, _label(node))
                origin = parent.placement.inverse() * pin_model.jointPlacements[joint_id] * frame.placement
            child_offset = child.placement.inverse() * frame.placement
            kind = node.get("type")
            expected_fixed = kind == "fixed"
            if expected_fixed != (frame.type == pin.FrameType.FIXED_JOINT):
                raise ModelError(f"Pinocchio reads joint {name!r} as {frame.type}, not {kind}",
                                 self.path, node.sourceline, _label(node))
            source = _source(self.path, node)
            zero_rotation = TransformAxis("rotation", "rotation", np.zeros(3), (), fn.Constant(0.0))
            zero_translation = TransformAxis("translation", "translation", np.zeros(3), (),
                                             fn.Constant(0.0))
            rotations = [zero_rotation] * 3
            translations = [zero_translation] * 3
            names: tuple[str, ...] = ()
            if not expected_fixed:
                joint_model = pin_model.joints[frame.parentJoint]
                if joint_model.nv != 1:
                    raise ModelError(f"joint {name!r} has {joint_model.nv} degrees of freedom in "
                                     "Pinocchio; only 1-dof joints are supported", self.path,
                                     node.sourceline, _label(node), )
                data = joint_model.createData()
                neutral = pin.neutral(pin_model)[joint_model.idx_q:joint_model.idx_q + joint_model.nq]
                joint_model.calc(data, neutral)
                subspace = np.array(data.S).reshape(6)
                linear, angular = subspace[:3], subspace[3:]
                revolute = bool(np.linalg.norm(angular) > 0)
                if revolute == (kind == "prismatic"):
                    raise ModelError(f"Pinocchio's {joint_model.shortname()} does not match the "
                                     f"joint type {kind}", self.path, node.sourceline, _label(node))
                axis = angular if revolute else linear
                axis = axis / np.linalg.norm(axis)
                names = (name,)
                moving = TransformAxis("rotation1" if revolute else "translation1",
                                       "rotation" if revolute else "translation", axis, names,
                                       fn.LinearFunction(1.0, 0.0))
                if revolute:
                    rotations[0] = moving
                else:
                    translations[0] = moving
                if kind == "continuous":
                    value_range = (-math.pi, math.pi)
                else:
                    low = float(pin_model.lowerPositionLimit[joint_model.idx_q])
                    high = float(pin_model.upperPositionLimit[joint_model.idx_q])
                    value_range = (low, high)
                coordinates[name] = Coordinate(
                    name=name, joint=name, motion_type="rotational" if revolute else "translational",
                    default_value=0.0, range=value_range, locked=False,
                    clamped=kind != "continuous", source=source)
                mimic = node.find("mimic")
                if mimic is not None:
                    mimics.append((name, mimic))
            joints.append(Joint(name, kind, Frame(parent.name, _transform(origin)),
                                Frame(child.name, _transform(child_offset)), names,
                                tuple(rotations), tuple(translations), source))
            bodies[child.name] = Body(child.name, _source(self.path, urdf.links[child.name]))
        missing = [j for j in urdf.joints if j not in {joint.name for joint in joints}]
        if missing:
            raise ModelError(f"Pinocchio did not load joint(s) {', '.join(missing)}", self.path)
        couplers = self.couplers(mimics, coordinates)
        return bodies, joints, coordinates, couplers

    def couplers(self, mimics, coordinates) -> list[CoordinateCoupler]:
        found = {}
        for name, mimic in mimics:
            independent = mimic.get("joint")
            multiplier = float(_floats(self.path, mimic, "multiplier", 1, [1.0])[0])
            offset = float(_floats(self.path, mimic, "offset", 1, [0.0])[0])
            found[name] = CoordinateCoupler(f"{name}_mimic", name, (independent,),
                                            fn.LinearFunction(multiplier, offset),
                                            _source(self.path, mimic))
        return list(order_couplers(list(found.values()), "mimic joints"))

    # -- muscles document -----------------------------------------------------------------
    def elements(self, tags):
        return [node for node in self.document if isinstance(node.tag, str) and node.tag in tags]

    def coordinate_settings(self, coordinates):
        reader = _Properties(self.muscles_file)
        coordinates = dict(coordinates)
        seen = set()
        for node in self.elements(("Coordinate",)):
            name = node.get("name")
            if name in seen:
                raise _error(self.muscles_file, node, f"coordinate {name!r} is set twice")
            seen.add(name)
            if name not in coordinates:
                detail = ("is a fixed joint" if name in self.urdf.joints
                          else "is not a joint of the URDF")
                raise _error(self.muscles_file, node, f"coordinate {name!r} {detail}")
            old = coordinates[name]
            value_range = reader.floats(node, "range", 2, list(old.range))
            if value_range[0] > value_range[1]:
                raise _error(self.muscles_file, node, f"range minimum {value_range[0]} exceeds "
                             f"maximum {value_range[1]}")
            coordinates[name] = Coordinate(
                name=name, joint=old.joint, motion_type=old.motion_type,
                default_value=reader.number(node, "default_value", old.default_value),
                range=(float(value_range[0]), float(value_range[1])),
                locked=reader.flag(node, "locked", old.locked),
                clamped=reader.flag(node, "clamped", old.clamped), source=old.source)
        return coordinates

    def link(self, node, bodies) -> str:
        link = node.get("link")
        if link not in bodies:
            where = "" if self.muscles_file == self.path else f" {self.path}"
            raise _error(self.muscles_file, node, f"link {link!r} does not exist in the URDF{where}")
        return link

    def wrap_objects(self, bodies) -> dict[str, WrapObject]:
        reader = _Properties(self.muscles_file)
        wraps: dict[str, WrapObject] = {}
        for node in self.elements(WRAP_TYPES):
            name = node.get("name")
            if name in wraps:
                raise _error(self.muscles_file, node, f"duplicate wrap object name {name!r}")
            wraps[name] = reader.wrap_object(node, self.link(node, bodies))
        return wraps

    def muscles(self, bodies, coordinates, wraps) -> dict[str, Muscle]:
        reader = _Properties(self.muscles_file)
        muscles: dict[str, Muscle] = {}
        for node in self.elements(MUSCLE_TYPES):
            name = node.get("name")
            if name in muscles:
                raise _error(self.muscles_file, node, f"duplicate muscle name {name!r}")
            muscles[name] = self.muscle(reader, node, bodies, coordinates, wraps)
        return muscles

    def muscle(self, reader, node, bodies, coordinates, wraps) -> Muscle:
        file = self.muscles_file
        paths = [child for child in node if child.tag == "GeometryPath"]
        if len(paths) != 1:
            raise _error(file, node if not paths else paths[1],
                         "a muscle needs exactly one <GeometryPath>")
        points, path_wraps = [], []
        for child in paths[0]:
            if not isinstance(child.tag, str):
                continue
            if child.tag == "PathWrap":
                wrap_name = reader.text(child, "wrap_object")
                if wrap_name not in wraps:
                    raise _error(file, child, f"wrap object {wrap_name!r} does not exist")
                value_range = reader.floats(child, "range", 2, [-1, -1])
                path_wraps.append(PathWrap(wrap_name, reader.text(child, "method", "hybrid"),
                                           (int(value_range[0]), int(value_range[1])),
                                           _source(file, child)))
                continue
            frame = Frame(self.link(child, bodies))
            location = reader.floats(child, "location", 3)
            point_name = child.get("name")
            if child.tag == "PathPoint":
                points.append(PathPoint(point_name, "fixed", frame, location, _source(file, child)))
                continue
            coordinate = reader.text(child, "coordinate")
            if coordinate not in coordinates:
                raise _error(file, child, f"coordinate {coordinate!r} does not exist (coordinates "
                             "are the URDF's revolute, continuous and prismatic joints)")
            value_range = reader.floats(child, "range", 2)
            if value_range[0] > value_range[1]:
                raise _error(file, child, f"range minimum {value_range[0]} exceeds maximum "
                             f"{value_range[1]}")
            points.append(PathPoint(point_name, "conditional", frame, location, _source(file, child),
                                    coordinate, (float(value_range[0]), float(value_range[1]))))
        properties = {reader.property_name(child): reader.property_value(child)
                      for child in node if isinstance(child.tag, str) and child.tag != "GeometryPath"}
        values = {}
        for tag, default in (("max_isometric_force", None), ("optimal_fiber_length", None),
                             ("tendon_slack_length", None), ("pennation_angle_at_optimal", 0.0),
                             ("max_contraction_velocity", 10.0)):
            if sum(1 for child in node if child.tag == tag) > 1:
                raise _error(file, node, f"<{tag}> is given twice")
            value = reader.number(node, tag, default)
            if value is None:
                raise _error(file, node, f"missing <{tag}>")
            values[tag] = value
        if not values["pennation_angle_at_optimal"] < math.pi / 2:
            raise _error(file, reader.child(node, "pennation_angle_at_optimal"),
                         "pennation angle must be in [0, pi/2)")
        # A <Muscle> names no OpenSim type: it gets the default dimensionless Hill model.
        return Muscle(name=node.get("name"), type=muscle_type_of_element(node.tag).name,
                      path=tuple(points),
                      wraps=tuple(path_wraps), properties=properties, source=_source(file, node),
                      **values)


def read_urdf(path, muscles=None) -> Model:
    """Read a URDF model, with its muscles embedded (a ``<muscles>`` child of
    ``<robot>``) or in the muscles file ``muscles``."""
    return _UrdfReader(str(path), None if muscles is None else str(muscles)).read()


# -- writing -----------------------------------------------------------------------------

def muscles_file(model: Model) -> str:
    """The file that holds ``model``'s muscles: the URDF itself when they are
    embedded, else the muscles file it was read with."""
    files = {m.source.file for m in model.muscles.values()}
    files |= {w.source.file for w in model.wrap_objects.values()}
    if len(files) > 1:
        raise UserError(f"{model.file}: muscles come from several files ({', '.join(sorted(files))})")
    return files.pop() if files else model.file


def _muscle_elements(root, path: str) -> dict[str, Any]:
    if root.tag == MUSCLES_TAG:
        document = root
    else:
        found = [node for node in root if node.tag == MUSCLES_TAG]
        if not found:
            raise ModelError("no <muscles> element to write into", path, root.sourceline)
        document = found[0]
    return {node.get("name"): node for node in document
            if isinstance(node.tag, str) and node.tag in MUSCLE_TYPES}


def write_urdf_parameters(model: Model, values: Mapping[str, Mapping[str, float]]) -> bytes:
    """The bytes of the file holding ``model``'s muscles (the URDF, or the
    muscles file when they were read from one) with, for each muscle named in
    ``values``, its properties {tag: value} replaced in place."""
    path = muscles_file(model)
    return write_child_values(Path(path).read_bytes(), path,
                              lambda root: _muscle_elements(root, path), values)
