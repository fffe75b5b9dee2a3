"""Write the sample models: a small 3D right lower limb in OpenSim 4.x format.

    python sample_models/make_sample_models.py [FOLDER]

writes ``leg_reference.osim`` and ``leg_target.osim`` into FOLDER (default:
the folder of this script). The output is deterministic: running it again
reproduces both files byte for byte (a test checks).

The reference: ground, pelvis, femur_r, tibia_r and foot_r (talus and
calcaneus merged). The pelvis moves on a CustomJoint (three rotations, the
three translations locked), the hip is a CustomJoint with three rotations,
the knee a CustomJoint whose tibial translations are SimmSplines of the knee
angle (a rolling-gliding knee in the manner of Yamaguchi & Zajac 1989), the
ankle a PinJoint about an oblique axis. 13 muscles, Thelen2003Muscle and
Millard2012EquilibriumMuscle, with via points, one ConditionalPathPoint
(vas_lat_r, active in deep knee flexion), one MovingPathPoint (rect_fem_r's
insertion, a function of the knee angle), one WrapCylinder (vas_int_r over
the distal femur) and one WrapEllipsoid (med_gas_r over the femoral
condyles). Geometry and muscle parameters are round values of the order of
the literature's (Delp et al. 1990; Ward et al. 2009), chosen for this
sample, not copied from any model file.

The target: the same model scaled non-uniformly, per segment and per axis,
as OpenSim's Scale tool scales a model (Model::scale with a ScaleSet):
body-fixed vectors (mass centers, joint offset frame translations, path
point locations, wrap object translations) component-wise by their body's
factors, the knee's translation functions and the moving point's location
functions wrapped in MultiplierFunctions, wrap cylinder radius and length
and ellipsoid radii by the factors along their axes, masses and inertias as
for a uniform density. Muscle parameters are left as the reference's: that is
what muscleopt then estimates.

Units: metres, radians, kilograms, newtons.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

REFERENCE = "leg_reference.osim"
TARGET = "leg_target.osim"

# Per-segment, per-axis (x anterior, y superior, z lateral) scale factors of the target.
SCALE_FACTORS = {
    "pelvis": (1.04, 0.96, 1.09),
    "femur_r": (1.08, 1.12, 1.05),
    "tibia_r": (0.95, 1.04, 0.97),
    "foot_r": (1.06, 0.93, 1.02),
}

# -- the skeleton ------------------------------------------------------------------

# name: (mass [kg], mass center [m], principal moments of inertia about it [kg m^2])
BODIES = {
    "pelvis": (10.8, (-0.068, 0.0, 0.0), (0.095, 0.082, 0.054)),
    "femur_r": (8.6, (0.0, -0.17, 0.0), (0.125, 0.033, 0.132)),
    "tibia_r": (3.45, (0.0, -0.186, 0.0), (0.046, 0.0047, 0.0467)),
    "foot_r": (1.3, (0.05, -0.03, 0.0), (0.0017, 0.0048, 0.0045)),
}

DEG = math.pi / 180.0
ANKLE_AXIS_ORIENTATION = (0.175, -0.105, 0.0)  # body-fixed XYZ: joint Z along an oblique axis

# Knee: the tibia's translation in the femur frame as functions of the knee angle.
KNEE_KNOTS = (-2.0944, -1.7453, -1.3963, -1.0472, -0.6981, -0.3491, 0.0, 0.1745)


def _knee_tx(angle: float) -> float:
    return round(-0.0045 - 0.0087 * math.sin(1.5 * angle), 6)


def _knee_ty(angle: float) -> float:
    return round(-0.3955 - 0.0062 * angle * angle, 6)


# Rectus femoris insertion (patellar ligament) in the tibia frame, a function of the knee angle.
RECT_FEM_KNOTS = (-2.0944, -1.5708, -1.0472, -0.5236, 0.0, 0.1745)
RECT_FEM_X = (0.0160, 0.0275, 0.0366, 0.0460, 0.0618, 0.0733)
RECT_FEM_Y = (0.0234, 0.0251, 0.0249, 0.0240, 0.0210, 0.0160)
RECT_FEM_Z = 0.0014

# Coordinates: name -> (default, low, high, locked)
PELVIS_COORDINATES = {
    "pelvis_tilt": (0.0, -90 * DEG, 90 * DEG, False),
    "pelvis_list": (0.0, -90 * DEG, 90 * DEG, False),
    "pelvis_rotation": (0.0, -90 * DEG, 90 * DEG, False),
    "pelvis_tx": (0.0, -5.0, 5.0, True),
    "pelvis_ty": (0.93, -1.0, 2.0, True),
    "pelvis_tz": (0.0, -3.0, 3.0, True),
}
HIP_COORDINATES = {
    "hip_flexion_r": (0.0, -30 * DEG, 120 * DEG, False),
    "hip_adduction_r": (0.0, -50 * DEG, 30 * DEG, False),
    "hip_rotation_r": (0.0, -45 * DEG, 45 * DEG, False),
}
KNEE_RANGE = (-120 * DEG, 10 * DEG)
ANKLE_RANGE = (-40 * DEG, 30 * DEG)

# -- wrap objects ------------------------------------------------------------------

# name: (type, body, xyz_body_rotation, translation, quadrant, dimensions)
WRAP_OBJECTS = {
    "KnExt_at_fem_r": ("WrapCylinder", "femur_r", (0.0, 0.0, 0.0), (-0.002, -0.403, 0.002), "+x",
                       {"radius": 0.029, "length": 0.09}),
    "Gas_at_condyles_r": ("WrapEllipsoid", "femur_r", (0.0, 0.0, 0.1), (-0.006, -0.404, 0.0), "-x",
                          {"dimensions": (0.026, 0.030, 0.055)}),
}

# -- muscles -----------------------------------------------------------------------

THELEN = "Thelen2003Muscle"
MILLARD = "Millard2012EquilibriumMuscle"


def _fixed(body, location):
    return ("PathPoint", body, location)


def _conditional(body, location, coordinate, low, high):
    return ("ConditionalPathPoint", body, location, coordinate, (low, high))


def _moving(body):
    return ("MovingPathPoint", body)


# name: (type, F_max [N], l_opt [m], l_slack [m], pennation [rad], path, wraps, extra properties)
MUSCLES = {
    "glut_med_r": (THELEN, 1365.0, 0.067, 0.047, 0.14, [
        _fixed("pelvis", (-0.045, 0.035, 0.118)),
        _fixed("femur_r", (-0.022, -0.010, 0.055)),
    ], [], {"FmaxTendonStrain": 0.033, "KshapeActive": 0.5, "KshapePassive": 4.0}),
    "glut_max_r": (MILLARD, 1500.0, 0.147, 0.066, 0.087, [
        _fixed("pelvis", (-0.128, 0.005, 0.068)),
        _fixed("pelvis", (-0.132, -0.060, 0.090)),
        _fixed("femur_r", (-0.045, -0.058, 0.025)),
        _fixed("femur_r", (-0.015, -0.103, 0.042)),
    ], [], {}),
    "iliopsoas_r": (MILLARD, 1070.0, 0.100, 0.121, 0.14, [
        _fixed("pelvis", (-0.065, 0.088, 0.086)),
        _fixed("pelvis", (-0.024, -0.057, 0.076)),
        _fixed("femur_r", (0.002, -0.054, 0.006)),
        _fixed("femur_r", (-0.019, -0.062, 0.013)),
    ], [], {}),
    "add_long_r": (THELEN, 630.0, 0.138, 0.072, 0.105, [
        _fixed("pelvis", (-0.032, -0.083, 0.017)),
        _fixed("femur_r", (0.005, -0.211, 0.023)),
    ], [], {}),
    "semimem_r": (THELEN, 1290.0, 0.120, 0.292, 0.262, [
        _fixed("pelvis", (-0.119, -0.102, 0.069)),
        _fixed("tibia_r", (-0.024, -0.054, -0.019)),
    ], [], {"FmaxTendonStrain": 0.033}),
    "bifemlh_r": (MILLARD, 900.0, 0.128, 0.295, 0.0, [
        _fixed("pelvis", (-0.125, -0.104, 0.069)),
        _fixed("tibia_r", (-0.030, -0.035, 0.029)),
        _fixed("tibia_r", (-0.023, -0.056, 0.034)),
    ], [], {}),
    "rect_fem_r": (MILLARD, 1169.0, 0.123, 0.277, 0.087, [
        _fixed("pelvis", (-0.030, -0.031, 0.097)),
        _moving("tibia_r"),
    ], [], {}),
    "vas_lat_r": (THELEN, 1870.0, 0.084, 0.230, 0.087, [
        _fixed("femur_r", (0.005, -0.185, 0.035)),
        _fixed("femur_r", (0.027, -0.259, 0.041)),
        _conditional("femur_r", (0.036, -0.403, 0.021), "knee_angle_r", -150 * DEG, -69 * DEG),
        _fixed("tibia_r", (0.040, -0.080, 0.010)),
    ], [], {"FmaxTendonStrain": 0.033}),
    "vas_int_r": (MILLARD, 1365.0, 0.087, 0.217, 0.052, [
        _fixed("femur_r", (0.029, -0.192, 0.031)),
        _fixed("femur_r", (0.034, -0.208, 0.029)),
        _fixed("tibia_r", (0.040, -0.075, 0.002)),
    ], ["KnExt_at_fem_r"], {}),
    "med_gas_r": (MILLARD, 1558.0, 0.092, 0.333, 0.297, [
        _fixed("femur_r", (-0.024, -0.368, -0.022)),
        _fixed("foot_r", (-0.049, -0.011, 0.003)),
    ], ["Gas_at_condyles_r"], {}),
    "lat_gas_r": (THELEN, 683.0, 0.064, 0.351, 0.14, [
        _fixed("femur_r", (-0.022, -0.395, 0.027)),
        _fixed("tibia_r", (-0.030, -0.048, 0.029)),
        _fixed("foot_r", (-0.049, -0.011, 0.005)),
    ], [], {}),
    "soleus_r": (THELEN, 3549.0, 0.050, 0.233, 0.436, [
        _fixed("tibia_r", (-0.002, -0.153, 0.007)),
        _fixed("foot_r", (-0.048, -0.011, 0.004)),
    ], [], {"FmaxTendonStrain": 0.04, "Af": 0.25}),
    "tib_ant_r": (MILLARD, 905.0, 0.098, 0.201, 0.087, [
        _fixed("tibia_r", (0.018, -0.162, 0.012)),
        _fixed("tibia_r", (0.033, -0.395, -0.018)),
        _fixed("foot_r", (0.068, -0.024, -0.023)),
    ], [], {}),
}


# -- scaling -----------------------------------------------------------------------

class Scaling:
    """OpenSim's Scale tool rules for one set of per-body factors (None: identity)."""

    def __init__(self, factors: dict[str, tuple[float, float, float]] | None):
        self.factors = factors or {}

    def of(self, body: str) -> tuple[float, float, float]:
        return self.factors.get(body, (1.0, 1.0, 1.0))

    def vector(self, body: str, vector) -> tuple[float, ...]:
        return tuple(v * s for v, s in zip(vector, self.of(body)))

    def along(self, body: str, axis) -> float:
        """The factor along a unit axis of the body frame: |S axis|."""
        s = self.of(body)
        return math.sqrt(sum((a * f) ** 2 for a, f in zip(axis, s)))

    def mass(self, body: str, mass: float) -> float:
        sx, sy, sz = self.of(body)
        return mass * sx * sy * sz

    def inertia(self, body: str, moments) -> tuple[float, ...]:
        """Principal moments (aligned with the body axes) of a uniform-density
        body stretched by the factors: second moments scale with mass and length^2."""
        ixx, iyy, izz = moments
        sx, sy, sz = self.of(body)
        ratio = sx * sy * sz
        second = ((iyy + izz - ixx) / 2 * ratio * sx * sx,
                  (ixx + izz - iyy) / 2 * ratio * sy * sy,
                  (ixx + iyy - izz) / 2 * ratio * sz * sz)
        return (second[1] + second[2], second[0] + second[2], second[0] + second[1])

    def active(self, body: str) -> bool:
        return self.of(body) != (1.0, 1.0, 1.0)


def _rotation_columns(angles):
    """Columns of the body-fixed X-Y-Z rotation matrix (the rotated frame's axes)."""
    a, b, c = angles
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    r = [[cb * cc, -cb * sc, sb],
         [sa * sb * cc + ca * sc, -sa * sb * sc + ca * cc, -sa * cb],
         [-ca * sb * cc + sa * sc, ca * sb * sc + sa * cc, ca * cb]]
    return [tuple(r[i][j] for i in range(3)) for j in range(3)]


# -- XML -----------------------------------------------------------------------------

def number(value: float) -> str:
    """Shortest text that reads back as the same double; integers without '.0'."""
    value = float(value)
    if value == 0.0:
        return "0"
    text = repr(value)
    return text[:-2] if text.endswith(".0") else text


def numbers(values) -> str:
    return " ".join(number(v) for v in values)


class Writer:
    def __init__(self):
        self.lines: list[str] = []
        self.depth = 0

    def open(self, tag: str, name: str | None = None, version: str | None = None) -> None:
        attribute = f' name="{name}"' if name is not None else ""
        attribute += f' Version="{version}"' if version is not None else ""
        self.lines.append("\t" * self.depth + f"<{tag}{attribute}>")
        self.depth += 1

    def close(self, tag: str) -> None:
        self.depth -= 1
        self.lines.append("\t" * self.depth + f"</{tag}>")

    def leaf(self, tag: str, text: str = "", name: str | None = None) -> None:
        attribute = f' name="{name}"' if name is not None else ""
        if text == "":
            self.lines.append("\t" * self.depth + f"<{tag}{attribute} />")
        else:
            self.lines.append("\t" * self.depth + f"<{tag}{attribute}>{text}</{tag}>")

    def comment(self, text: str) -> None:
        self.lines.append("\t" * self.depth + f"<!--{text}-->")

    def empty_set(self, tag: str, name: str | None = None) -> None:
        self.open(tag, name)
        self.leaf("objects")
        self.leaf("groups")
        self.close(tag)

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def _function(w: Writer, tag_name: str | None, kind: str, data, scale: float | None) -> None:
    """A function, as OpenSim writes it: named (<SimmSpline name="function">) when
    ``tag_name`` is given, else bare inside its property element. A ``scale``
    wraps it in a MultiplierFunction, as the Scale tool does."""
    if scale is not None:
        w.open("MultiplierFunction", tag_name)
        w.open("function")
        _function(w, None, kind, data, None)
        w.close("function")
        w.leaf("scale", number(scale))
        w.close("MultiplierFunction")
        return
    w.open(kind, tag_name)
    if kind == "LinearFunction":
        w.leaf("coefficients", numbers(data))
    elif kind == "Constant":
        w.leaf("value", number(data))
    elif kind == "SimmSpline":
        x, y = data
        w.leaf("x", numbers(x))
        w.leaf("y", numbers(y))
    else:  # pragma: no cover - generator bug
        raise ValueError(kind)
    w.close(kind)


def _offset_frame(w: Writer, name: str, parent: str, translation, orientation=(0.0, 0.0, 0.0)) -> None:
    w.open("PhysicalOffsetFrame", name)
    w.leaf("socket_parent", parent)
    w.leaf("translation", numbers(translation))
    w.leaf("orientation", numbers(orientation))
    w.close("PhysicalOffsetFrame")


def _coordinate(w: Writer, name: str, default: float, low: float, high: float, locked: bool,
                motion: str | None = None) -> None:
    w.open("Coordinate", name)
    if motion is not None:
        w.leaf("motion_type", motion)
    w.leaf("default_value", number(default))
    w.leaf("default_speed_value", "0")
    w.leaf("range", numbers((low, high)))
    w.leaf("clamped", "false")
    w.leaf("locked", "true" if locked else "false")
    w.close("Coordinate")


def _transform_axis(w: Writer, label: str, coordinate: str | None, axis, function) -> None:
    """``function``: ("LinearFunction", coefficients) / ("Constant", value) /
    ("SimmSpline", (x, y)), optionally with a third item, a Scale-tool factor."""
    w.open("TransformAxis", label)
    w.leaf("coordinates", coordinate or "")
    w.leaf("axis", numbers(axis))
    kind, data, *scale = function
    _function(w, "function", kind, data, scale[0] if scale else None)
    w.close("TransformAxis")


def _body(w: Writer, name: str, s: Scaling) -> None:
    mass, center, moments = BODIES[name]
    w.open("Body", name)
    w.open("WrapObjectSet", "wrapobjectset")
    wraps = [(n, spec) for n, spec in WRAP_OBJECTS.items() if spec[1] == name]
    if wraps:
        w.open("objects")
        for wrap_name, spec in wraps:
            _wrap_object(w, wrap_name, spec, s)
        w.close("objects")
    else:
        w.leaf("objects")
    w.leaf("groups")
    w.close("WrapObjectSet")
    w.leaf("mass", number(s.mass(name, mass)))
    w.leaf("mass_center", numbers(s.vector(name, center)))
    w.leaf("inertia", numbers((*s.inertia(name, moments), 0.0, 0.0, 0.0)))
    w.close("Body")


def _wrap_object(w: Writer, name: str, spec, s: Scaling) -> None:
    kind, body, rotation, translation, quadrant, dimensions = spec
    axes = _rotation_columns(rotation)
    w.open(kind, name)
    w.leaf("active", "true")
    w.leaf("xyz_body_rotation", numbers(rotation))
    w.leaf("translation", numbers(s.vector(body, translation)))
    w.leaf("quadrant", quadrant)
    if kind == "WrapCylinder":
        # WrapCylinder::extendScale: radius by the mean factor across the axis, length along it.
        radius = dimensions["radius"] * (s.along(body, axes[0]) + s.along(body, axes[1])) / 2
        length = dimensions["length"] * s.along(body, axes[2])
        if not s.active(body):
            radius, length = dimensions["radius"], dimensions["length"]
        w.leaf("radius", number(radius))
        w.leaf("length", number(length))
    elif kind == "WrapEllipsoid":
        radii = dimensions["dimensions"]
        if s.active(body):
            radii = tuple(r * s.along(body, axis) for r, axis in zip(radii, axes))
        w.leaf("dimensions", numbers(radii))
    w.close(kind)


def _pelvis_joint(w: Writer, s: Scaling) -> None:
    w.open("CustomJoint", "ground_pelvis")
    w.leaf("socket_parent_frame", "ground_offset")
    w.leaf("socket_child_frame", "pelvis_offset")
    w.open("coordinates")
    for name, (default, low, high, locked) in PELVIS_COORDINATES.items():
        _coordinate(w, name, default, low, high, locked,
                    "translational" if name.endswith(("tx", "ty", "tz")) else None)
    w.close("coordinates")
    w.open("frames")
    _offset_frame(w, "ground_offset", "/ground", (0.0, 0.0, 0.0))
    _offset_frame(w, "pelvis_offset", "/bodyset/pelvis", (0.0, 0.0, 0.0))
    w.close("frames")
    w.open("SpatialTransform")
    identity = ("LinearFunction", (1.0, 0.0))
    _transform_axis(w, "rotation1", "pelvis_tilt", (0, 0, 1), identity)
    _transform_axis(w, "rotation2", "pelvis_list", (1, 0, 0), identity)
    _transform_axis(w, "rotation3", "pelvis_rotation", (0, 1, 0), identity)
    _transform_axis(w, "translation1", "pelvis_tx", (1, 0, 0), identity)
    _transform_axis(w, "translation2", "pelvis_ty", (0, 1, 0), identity)
    _transform_axis(w, "translation3", "pelvis_tz", (0, 0, 1), identity)
    w.close("SpatialTransform")
    w.close("CustomJoint")


def _hip_joint(w: Writer, s: Scaling) -> None:
    w.open("CustomJoint", "hip_r")
    w.leaf("socket_parent_frame", "pelvis_offset")
    w.leaf("socket_child_frame", "femur_r_offset")
    w.open("coordinates")
    for name, (default, low, high, locked) in HIP_COORDINATES.items():
        _coordinate(w, name, default, low, high, locked)
    w.close("coordinates")
    w.open("frames")
    _offset_frame(w, "pelvis_offset", "/bodyset/pelvis", s.vector("pelvis", (-0.0700, -0.0660, 0.0835)))
    _offset_frame(w, "femur_r_offset", "/bodyset/femur_r", (0.0, 0.0, 0.0))
    w.close("frames")
    w.open("SpatialTransform")
    identity = ("LinearFunction", (1.0, 0.0))
    _transform_axis(w, "rotation1", "hip_flexion_r", (0, 0, 1), identity)
    _transform_axis(w, "rotation2", "hip_adduction_r", (1, 0, 0), identity)
    _transform_axis(w, "rotation3", "hip_rotation_r", (0, 1, 0), identity)
    for label, axis in (("translation1", (1, 0, 0)), ("translation2", (0, 1, 0)),
                        ("translation3", (0, 0, 1))):
        _transform_axis(w, label, None, axis, ("Constant", 0.0))
    w.close("SpatialTransform")
    w.close("CustomJoint")


def _knee_joint(w: Writer, s: Scaling) -> None:
    w.open("CustomJoint", "knee_r")
    w.leaf("socket_parent_frame", "femur_r_offset")
    w.leaf("socket_child_frame", "tibia_r_offset")
    w.open("coordinates")
    _coordinate(w, "knee_angle_r", 0.0, *KNEE_RANGE, False)
    w.close("coordinates")
    w.open("frames")
    _offset_frame(w, "femur_r_offset", "/bodyset/femur_r", (0.0, 0.0, 0.0))
    _offset_frame(w, "tibia_r_offset", "/bodyset/tibia_r", (0.0, 0.0, 0.0))
    w.close("frames")
    w.open("SpatialTransform")
    _transform_axis(w, "rotation1", "knee_angle_r", (0, 0, 1), ("LinearFunction", (1.0, 0.0)))
    _transform_axis(w, "rotation2", None, (0, 1, 0), ("Constant", 0.0))
    _transform_axis(w, "rotation3", None, (1, 0, 0), ("Constant", 0.0))
    # CustomJoint::extendScale: translations scale with the parent (femur) along their axes.
    for label, axis, values in (("translation1", (1, 0, 0), [_knee_tx(a) for a in KNEE_KNOTS]),
                                ("translation2", (0, 1, 0), [_knee_ty(a) for a in KNEE_KNOTS])):
        function = ("SimmSpline", (KNEE_KNOTS, values))
        if s.active("femur_r"):
            function += (s.along("femur_r", axis),)
        _transform_axis(w, label, "knee_angle_r", axis, function)
    _transform_axis(w, "translation3", None, (0, 0, 1), ("Constant", 0.0))
    w.close("SpatialTransform")
    w.close("CustomJoint")


def _ankle_joint(w: Writer, s: Scaling) -> None:
    w.open("PinJoint", "ankle_r")
    w.leaf("socket_parent_frame", "tibia_r_offset")
    w.leaf("socket_child_frame", "foot_r_offset")
    w.open("coordinates")
    _coordinate(w, "ankle_angle_r", 0.0, *ANKLE_RANGE, False)
    w.close("coordinates")
    w.open("frames")
    _offset_frame(w, "tibia_r_offset", "/bodyset/tibia_r", s.vector("tibia_r", (0.0, -0.43, 0.0)),
                  ANKLE_AXIS_ORIENTATION)
    _offset_frame(w, "foot_r_offset", "/bodyset/foot_r", (0.0, 0.0, 0.0), ANKLE_AXIS_ORIENTATION)
    w.close("frames")
    w.close("PinJoint")


def _path_point(w: Writer, muscle: str, index: int, point, s: Scaling) -> None:
    kind, body = point[0], point[1]
    name = f"{muscle}-P{index}"
    w.open(kind, name)
    w.leaf("socket_parent_frame", f"/bodyset/{body}")
    if kind == "MovingPathPoint":
        for axis in "xyz":
            w.leaf(f"socket_{axis}_coordinate", "/jointset/knee_r/knee_angle_r")
        factors = s.of(body)
        for i, (axis, values) in enumerate((("x", RECT_FEM_X), ("y", RECT_FEM_Y),
                                            ("z", (RECT_FEM_Z, RECT_FEM_Z)))):
            knots = RECT_FEM_KNOTS if axis != "z" else (RECT_FEM_KNOTS[0], RECT_FEM_KNOTS[-1])
            w.open(f"{axis}_location")
            # MovingPathPoint::extendScale: each location function times its axis' factor.
            _function(w, None, "SimmSpline", (knots, values), factors[i] if s.active(body) else None)
            w.close(f"{axis}_location")
    else:
        w.leaf("location", numbers(s.vector(body, point[2])))
        if kind == "ConditionalPathPoint":
            coordinate, value_range = point[3], point[4]
            w.leaf("socket_coordinate", f"/jointset/knee_r/{coordinate}")
            w.leaf("range", numbers(value_range))
    w.close(kind)


def _thelen_properties(w: Writer, extra) -> None:
    values = {"FmaxTendonStrain": 0.04, "FmaxMuscleStrain": 0.6, "KshapeActive": 0.45,
              "KshapePassive": 5.0, "Af": 0.25, "Flen": 1.4, "fv_linear_extrap_threshold": 0.95,
              "maximum_pennation_angle": math.acos(0.1), "activation_time_constant": 0.015,
              "deactivation_time_constant": 0.05, "minimum_activation": 0.01}
    values.update(extra)
    for tag, value in values.items():
        w.leaf(tag, number(value))


def _millard_properties(w: Writer, name: str, extra) -> None:
    w.leaf("fiber_damping", number(extra.get("fiber_damping", 0.1)))
    w.leaf("default_activation", "0.05")
    w.leaf("activation_time_constant", "0.01")
    w.leaf("deactivation_time_constant", "0.04")
    w.leaf("minimum_activation", "0.01")
    w.leaf("maximum_pennation_angle", number(math.acos(0.1)))
    curves = (
        ("ActiveForceLengthCurve", (("min_norm_active_fiber_length", 0.4441),
                                    ("transition_norm_fiber_length", 0.73),
                                    ("max_norm_active_fiber_length", 1.8123),
                                    ("shallow_ascending_slope", 0.8616), ("minimum_value", 0.0))),
        ("ForceVelocityCurve", (("concentric_slope_at_vmax", 0.0), ("concentric_slope_near_vmax", 0.25),
                                ("isometric_slope", 5.0), ("eccentric_slope_at_vmax", 0.0),
                                ("eccentric_slope_near_vmax", 0.15),
                                ("max_eccentric_velocity_force_multiplier", 1.4),
                                ("concentric_curviness", 0.6), ("eccentric_curviness", 0.9))),
        ("FiberForceLengthCurve", (("strain_at_zero_force", 0.0), ("strain_at_one_norm_force", 0.7))),
        ("TendonForceLengthCurve", (("strain_at_one_norm_force", 0.049),)),
    )
    for tag, properties in curves:
        w.open(tag, f"{name}_{tag}")
        for property_name, value in properties:
            w.leaf(property_name, number(value))
        w.close(tag)


def _muscle(w: Writer, name: str, spec, s: Scaling) -> None:
    kind, force, fiber, slack, pennation, path, wraps, extra = spec
    w.open(kind, name)
    w.leaf("appliesForce", "true")
    w.leaf("min_control", "0.01")
    w.leaf("max_control", "1")
    w.open("GeometryPath", "geometrypath")
    w.open("PathPointSet")
    w.open("objects")
    for index, point in enumerate(path, start=1):
        _path_point(w, name, index, point, s)
    w.close("objects")
    w.leaf("groups")
    w.close("PathPointSet")
    w.open("PathWrapSet")
    if wraps:
        w.open("objects")
        for wrap in wraps:
            w.open("PathWrap", f"{name}-{wrap}")
            w.leaf("wrap_object", wrap)
            w.leaf("method", "hybrid")
            w.leaf("range", "-1 -1")
            w.close("PathWrap")
        w.close("objects")
    else:
        w.leaf("objects")
    w.leaf("groups")
    w.close("PathWrapSet")
    w.close("GeometryPath")
    w.leaf("optimal_force", "1")
    w.leaf("max_isometric_force", number(force))
    w.leaf("optimal_fiber_length", number(fiber))
    w.leaf("tendon_slack_length", number(slack))
    w.leaf("pennation_angle_at_optimal", number(pennation))
    w.leaf("max_contraction_velocity", "10")
    w.leaf("ignore_tendon_compliance", "false")
    w.leaf("ignore_activation_dynamics", "false")
    if kind == THELEN:
        _thelen_properties(w, extra)
    else:
        _millard_properties(w, name, extra)
    w.close(kind)


def model_text(name: str, factors=None) -> str:
    """The .osim text of the sample model, scaled by ``factors`` (body -> (sx, sy, sz))."""
    s = Scaling(factors)
    w = Writer()
    w.lines.append('<?xml version="1.0" encoding="UTF-8" ?>')
    w.open("OpenSimDocument", version="40000")
    w.open("Model", name)
    w.comment(" Written by muscleopt's sample_models/make_sample_models.py: edit the script, "
              "not this file. ")
    if factors:
        w.comment(" Scaled from leg_reference.osim: " + "; ".join(
            f"{body} {numbers(f)}" for body, f in factors.items()) + ". Muscle parameters are "
            "the reference's. ")
    w.open("Ground", "ground")
    w.empty_set("WrapObjectSet", "wrapobjectset")
    w.close("Ground")
    w.leaf("gravity", "0 -9.8066499999999994 0")
    w.leaf("credits", "muscleopt sample model: a 3D right lower limb with 13 muscles, for tests "
           "and examples.")
    w.leaf("publications", "Delp S.L. et al. (1990) IEEE Trans Biomed Eng 37:757-767. "
           "Yamaguchi G.T., Zajac F.E. (1989) J Biomech 22:1-10. Modenese L. et al. (2016) "
           "J Biomech 49:141-148.")
    w.leaf("length_units", "meters")
    w.leaf("force_units", "N")
    w.open("BodySet", "bodyset")
    w.open("objects")
    for body in BODIES:
        _body(w, body, s)
    w.close("objects")
    w.leaf("groups")
    w.close("BodySet")
    w.open("JointSet", "jointset")
    w.open("objects")
    _pelvis_joint(w, s)
    _hip_joint(w, s)
    _knee_joint(w, s)
    _ankle_joint(w, s)
    w.close("objects")
    w.leaf("groups")
    w.close("JointSet")
    w.empty_set("ConstraintSet", "constraintset")
    w.open("ForceSet", "forceset")
    w.open("objects")
    for muscle, spec in MUSCLES.items():
        _muscle(w, muscle, spec, s)
    w.close("objects")
    w.leaf("groups")
    w.close("ForceSet")
    w.close("Model")
    w.close("OpenSimDocument")
    return w.text()


def write_sample_models(folder) -> tuple[Path, Path]:
    """Write leg_reference.osim and leg_target.osim into ``folder``; return their paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    reference = folder / REFERENCE
    target = folder / TARGET
    reference.write_bytes(model_text("leg_reference").encode("utf-8"))
    target.write_bytes(model_text("leg_target", SCALE_FACTORS).encode("utf-8"))
    return reference, target


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parent
    for written in write_sample_models(out):
        print(written)
