"""Write the sample URDF arm pair: arm_reference.urdf and arm_target.urdf.

A right arm (y up, x forward, z to the right): ground, thorax (welded to
ground), scapula (its upward rotation mimics shoulder elevation, the
scapulohumeral rhythm), a 3-dof shoulder (elv_angle, shoulder_elv and the
continuous shoulder_rot about the humerus's long axis, through two massless
links), the elbow (elbow_flexion), the forearm (pro_sup) and the hand (welded
to the radius: a fixed joint Pinocchio folds). Nine muscles, Thelen2003 and
Millard2012, with via points, a conditional via point and a wrap cylinder at
the elbow, embedded in each URDF as a <muscles> element (docs/urdf-muscles.md).

The target is the reference scaled segment by segment (thorax and scapula
1.05, humerus 1.12, forearm 0.92, hand 0.95): joint origins, path points and
the wrap cylinder scale with their link; the muscle parameters are the
reference's, as in a scaled model before optimization.

The same description also gives, for tests, the arm as an OpenSim 4 model
(``osim_text``) and its muscles as a separate file (``muscles_text``)::

    python sample_models/make_sample_urdf.py            # write the two URDFs here
    python sample_models/make_sample_urdf.py --check    # exit 1 if they are out of date
    python sample_models/make_sample_urdf.py --osim DIR # also write the .osim twins to DIR

Output is plain string formatting of Python floats: the same bytes on every
machine.
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
NAME = "arm"
ROOT = "ground"

# Segment scale factors of the target, per link.
TARGET_SCALES = {"ground": 1.0, "thorax": 1.05, "scapula": 1.05, "humerus_plane": 1.0,
                 "humerus_elv": 1.0, "humerus": 1.12, "ulna": 0.92, "radius": 0.92, "hand": 0.95}


@dataclass(frozen=True)
class LinkSpec:
    name: str
    mass: float | None  # None: a massless link of the shoulder's dof chain


@dataclass(frozen=True)
class JointSpec:
    name: str
    type: str  # revolute | continuous | prismatic | fixed
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    limits: tuple[float, float] | None = None
    mimic: tuple[str, float, float] | None = None  # joint, multiplier, offset


@dataclass(frozen=True)
class CoordinateSpec:
    """A <Coordinate> element: settings URDF cannot express."""

    name: str
    default_value: float | None = None
    range: tuple[float, float] | None = None


@dataclass(frozen=True)
class PointSpec:
    name: str
    link: str
    location: tuple[float, float, float]
    coordinate: str | None = None  # a ConditionalPathPoint when given
    range: tuple[float, float] | None = None


@dataclass(frozen=True)
class WrapSpec:
    name: str
    link: str
    xyz_body_rotation: tuple[float, float, float]
    translation: tuple[float, float, float]
    radius: float
    length: float
    quadrant: str


@dataclass(frozen=True)
class MuscleSpec:
    name: str
    type: str
    max_isometric_force: float
    optimal_fiber_length: float
    tendon_slack_length: float
    pennation_angle_at_optimal: float
    points: tuple[PointSpec, ...]
    wraps: tuple[str, ...] = ()
    extra: tuple[tuple[str, str], ...] = ()  # further OpenSim properties (tag, XML content)


@dataclass(frozen=True)
class Arm:
    links: tuple[LinkSpec, ...]
    joints: tuple[JointSpec, ...]
    coordinates: tuple[CoordinateSpec, ...]
    wraps: tuple[WrapSpec, ...]
    muscles: tuple[MuscleSpec, ...]
    scales: dict = field(default_factory=dict)


THELEN = (("max_contraction_velocity", "10"), ("KshapeActive", "0.45"), ("KshapePassive", "5"),
          ("Af", "0.25"), ("Flen", "1.4"), ("FmaxTendonStrain", "0.033"),
          ("FmaxMuscleStrain", "0.6"))
MILLARD = (("max_contraction_velocity", "10"), ("fiber_damping", "0.1"),
           ("ignore_tendon_compliance", "false"),
           ("ActiveForceLengthCurve", "<min_norm_active_fiber_length>0.47</min_norm_active_fiber_length>"
                                      "<transition_norm_fiber_length>0.73</transition_norm_fiber_length>"
                                      "<max_norm_active_fiber_length>1.8123</max_norm_active_fiber_length>"
                                      "<shallow_ascending_slope>0.8616</shallow_ascending_slope>"
                                      "<minimum_value>0</minimum_value>"),
           ("TendonForceLengthCurve", "<strain_at_one_norm_force>0.049</strain_at_one_norm_force>"))


def _p(name, link, x, y, z, coordinate=None, value_range=None):
    return PointSpec(name, link, (x, y, z), coordinate, value_range)


def reference_arm() -> Arm:
    links = (LinkSpec("ground", None), LinkSpec("thorax", 20.0), LinkSpec("scapula", 0.7),
             LinkSpec("humerus_plane", None), LinkSpec("humerus_elv", None),
             LinkSpec("humerus", 1.9), LinkSpec("ulna", 0.6), LinkSpec("radius", 0.6),
             LinkSpec("hand", 0.45))
    joints = (
        JointSpec("ground_thorax", "fixed", "ground", "thorax", (0.0, 0.95, 0.0), (0.02, -0.03, 0.05)),
        JointSpec("scapula_rotation", "revolute", "thorax", "scapula", (-0.02, 0.42, 0.17),
                  (0.0, -0.5, 0.0), (0.2, 0.05, 0.97), (-0.1, 1.2), ("shoulder_elv", 0.4, 0.05)),
        JointSpec("elv_angle", "revolute", "scapula", "humerus_plane", (-0.01, -0.035, 0.01),
                  (0.0, 0.5, 0.0), (0.0, 1.0, 0.0), (-1.5708, 2.0944)),
        JointSpec("shoulder_elv", "revolute", "humerus_plane", "humerus_elv", (0.0, 0.0, 0.0),
                  (0.0, 0.0, 0.0), (-0.05, 0.0, 1.0), (0.0, 2.5)),
        JointSpec("shoulder_rot", "continuous", "humerus_elv", "humerus", (0.0, 0.0, 0.0),
                  (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        JointSpec("elbow_flexion", "revolute", "humerus", "ulna", (0.0061, -0.2904, -0.0123),
                  (0.0, 0.0, 0.0), (0.0494, 0.0366, 0.9981), (0.0, 2.4)),
        JointSpec("pro_sup", "revolute", "ulna", "radius", (0.0004, -0.0115, 0.02),
                  (0.0, 0.0, 0.0), (-0.0171, 0.9924, -0.1219), (-1.4, 1.4)),
        JointSpec("radiocarpal", "fixed", "radius", "hand", (0.018, -0.235, 0.025), (0.0, -0.2, 0.1)),
    )
    coordinates = (CoordinateSpec("shoulder_rot", 0.1, (-1.0, 1.3)),
                   CoordinateSpec("elbow_flexion", 0.3))
    wraps = (WrapSpec("TRI_cyl", "humerus", (-0.14015, -0.00628, 0.155), (0.0028, -0.2919, -0.0119),
                      0.016, 0.05, "-x"),)
    muscles = (
        MuscleSpec("DELT1", "Thelen2003Muscle", 1142.6, 0.0976, 0.075, 0.384, (
            _p("DELT1-P1", "scapula", 0.03, 0.0, 0.02),
            _p("DELT1-P2", "humerus", 0.025, -0.02, 0.01),
            _p("DELT1-P3", "humerus", 0.01, -0.12, 0.005)), extra=THELEN),
        MuscleSpec("DELT3", "Millard2012EquilibriumMuscle", 944.7, 0.1367, 0.038, 0.314, (
            _p("DELT3-P1", "scapula", -0.06, 0.0, -0.01),
            _p("DELT3-P2", "humerus", -0.025, -0.02, 0.005),
            _p("DELT3-P3", "humerus", 0.0, -0.11, 0.01)), extra=MILLARD),
        MuscleSpec("PECM1", "Thelen2003Muscle", 983.4, 0.1025, 0.06, 0.297, (
            _p("PECM1-P1", "thorax", 0.08, 0.38, 0.03),
            _p("PECM1-P2", "humerus", 0.015, -0.06, 0.005)), extra=THELEN),
        MuscleSpec("LAT", "Thelen2003Muscle", 1129.7, 0.2317, 0.077, 0.349, (
            _p("LAT-P1", "thorax", -0.09, 0.22, 0.02),
            _p("LAT-P2", "humerus", -0.02, -0.04, -0.01, "shoulder_elv", (0.8, 2.5)),
            _p("LAT-P3", "humerus", 0.005, -0.06, 0.0)), extra=THELEN),
        MuscleSpec("BIClong", "Millard2012EquilibriumMuscle", 624.3, 0.1157, 0.235, 0.0, (
            _p("BIClong-P1", "scapula", -0.02, -0.02, 0.02),
            _p("BIClong-P2", "humerus", 0.02, -0.05, 0.005),
            _p("BIClong-P3", "humerus", 0.025, -0.25, 0.0),
            _p("BIClong-P4", "radius", 0.0075, -0.048, 0.002)), extra=MILLARD),
        MuscleSpec("TRIlong", "Thelen2003Muscle", 798.5, 0.134, 0.17, 0.209, (
            _p("TRIlong-P1", "scapula", -0.045, -0.04, 0.015),
            _p("TRIlong-P2", "humerus", -0.02, -0.15, -0.005),
            _p("TRIlong-P3", "ulna", -0.022, 0.011, -0.001)), wraps=("TRI_cyl",), extra=THELEN),
        MuscleSpec("BRA", "Thelen2003Muscle", 987.3, 0.0858, 0.0535, 0.0, (
            _p("BRA-P1", "humerus", 0.007, -0.17, -0.002),
            _p("BRA-P2", "ulna", -0.003, -0.03, -0.001)), extra=THELEN),
        MuscleSpec("PT", "Millard2012EquilibriumMuscle", 566.2, 0.0492, 0.098, 0.1745, (
            _p("PT-P1", "humerus", 0.004, -0.28, 0.03),
            _p("PT-P2", "radius", 0.01, -0.1, 0.015),
            _p("PT-P3", "radius", 0.012, -0.12, 0.02)), extra=MILLARD),
        MuscleSpec("FCR", "Thelen2003Muscle", 407.9, 0.0628, 0.18, 0.0524, (
            _p("FCR-P1", "humerus", 0.002, -0.285, 0.028),
            _p("FCR-P2", "hand", 0.01, 0.01, 0.01)), extra=THELEN),
    )
    return Arm(links, joints, coordinates, wraps, muscles, {link.name: 1.0 for link in links})


def _scaled(values, factor):
    return tuple(round(v * factor, 9) for v in values)


def scaled_arm(arm: Arm, scales) -> Arm:
    """``arm`` with each link's geometry scaled by ``scales[link]``."""
    joints = tuple(replace(j, xyz=_scaled(j.xyz, scales[j.parent])) for j in arm.joints)
    wraps = tuple(replace(w, translation=_scaled(w.translation, scales[w.link]),
                          radius=round(w.radius * scales[w.link], 9),
                          length=round(w.length * scales[w.link], 9)) for w in arm.wraps)
    muscles = tuple(replace(m, points=tuple(replace(p, location=_scaled(p.location, scales[p.link]))
                                            for p in m.points)) for m in arm.muscles)
    return replace(arm, joints=joints, wraps=wraps, muscles=muscles, scales=dict(scales))


def target_arm() -> Arm:
    return scaled_arm(reference_arm(), TARGET_SCALES)


# -- text ---------------------------------------------------------------------------------

def _n(value: float) -> str:
    """A number as text: the shortest repr, integers without '.0'."""
    value = float(value)
    if value == int(value) and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def _v(values) -> str:
    return " ".join(_n(v) for v in values)


def _muscle_properties(muscle: MuscleSpec, indent: str) -> list[str]:
    lines = [f"{indent}<max_isometric_force>{_n(muscle.max_isometric_force)}</max_isometric_force>",
             f"{indent}<optimal_fiber_length>{_n(muscle.optimal_fiber_length)}</optimal_fiber_length>",
             f"{indent}<tendon_slack_length>{_n(muscle.tendon_slack_length)}</tendon_slack_length>",
             f"{indent}<pennation_angle_at_optimal>{_n(muscle.pennation_angle_at_optimal)}"
             "</pennation_angle_at_optimal>"]
    for tag, content in muscle.extra:
        lines.append(f"{indent}<{tag}>{content}</{tag}>")
    return lines


def muscles_lines(arm: Arm, indent: str = "") -> list[str]:
    """The <muscles> element, one line per entry of the list."""
    i1, i2, i3, i4 = (indent + "  " * k for k in (1, 2, 3, 4))
    lines = [f'{indent}<muscles version="1">']
    for c in arm.coordinates:
        lines.append(f'{i1}<Coordinate name="{c.name}">')
        if c.default_value is not None:
            lines.append(f"{i2}<default_value>{_n(c.default_value)}</default_value>")
        if c.range is not None:
            lines.append(f"{i2}<range>{_v(c.range)}</range>")
        lines.append(f"{i1}</Coordinate>")
    for w in arm.wraps:
        lines += [f'{i1}<WrapCylinder name="{w.name}" link="{w.link}">',
                  f"{i2}<xyz_body_rotation>{_v(w.xyz_body_rotation)}</xyz_body_rotation>",
                  f"{i2}<translation>{_v(w.translation)}</translation>",
                  f"{i2}<radius>{_n(w.radius)}</radius>",
                  f"{i2}<length>{_n(w.length)}</length>",
                  f"{i2}<quadrant>{w.quadrant}</quadrant>",
                  f"{i1}</WrapCylinder>"]
    for m in arm.muscles:
        lines.append(f'{i1}<{m.type} name="{m.name}">')
        lines += _muscle_properties(m, i2)
        lines.append(f"{i2}<GeometryPath>")
        for p in m.points:
            if p.coordinate is None:
                lines.append(f'{i3}<PathPoint name="{p.name}" link="{p.link}">'
                             f"<location>{_v(p.location)}</location></PathPoint>")
            else:
                lines += [f'{i3}<ConditionalPathPoint name="{p.name}" link="{p.link}">',
                          f"{i4}<location>{_v(p.location)}</location>",
                          f"{i4}<coordinate>{p.coordinate}</coordinate>",
                          f"{i4}<range>{_v(p.range)}</range>",
                          f"{i3}</ConditionalPathPoint>"]
        for wrap in m.wraps:
            lines.append(f"{i3}<PathWrap><wrap_object>{wrap}</wrap_object><method>hybrid</method>"
                         "<range>-1 -1</range></PathWrap>")
        lines += [f"{i2}</GeometryPath>", f"{i1}</{m.type}>"]
    lines.append(f"{indent}</muscles>")
    return lines


def muscles_text(arm: Arm) -> str:
    """The muscles as a separate file (for --muscles-file)."""
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + "\n".join(muscles_lines(arm)) + "\n"


def urdf_text(arm: Arm, embed_muscles: bool = True, comment: str = "") -> str:
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    if comment:
        lines.append(f"<!-- {comment} -->")
    lines.append(f'<robot name="{NAME}">')
    for link in arm.links:
        if link.mass is None:
            lines.append(f'  <link name="{link.name}"/>')
            continue
        inertia = round(0.01 * link.mass, 9)
        lines += [f'  <link name="{link.name}">',
                  "    <inertial>",
                  f'      <mass value="{_n(link.mass)}"/>',
                  f'      <inertia ixx="{_n(inertia)}" ixy="0" ixz="0" iyy="{_n(inertia)}" iyz="0" '
                  f'izz="{_n(inertia)}"/>',
                  "    </inertial>",
                  "  </link>"]
    for j in arm.joints:
        lines += [f'  <joint name="{j.name}" type="{j.type}">',
                  f'    <parent link="{j.parent}"/>',
                  f'    <child link="{j.child}"/>',
                  f'    <origin xyz="{_v(j.xyz)}" rpy="{_v(j.rpy)}"/>']
        if j.type != "fixed":
            lines.append(f'    <axis xyz="{_v(j.axis)}"/>')
        if j.limits is not None:
            lines.append(f'    <limit lower="{_n(j.limits[0])}" upper="{_n(j.limits[1])}" '
                         'effort="100" velocity="10"/>')
        if j.mimic is not None:
            lines.append(f'    <mimic joint="{j.mimic[0]}" multiplier="{_n(j.mimic[1])}" '
                         f'offset="{_n(j.mimic[2])}"/>')
        lines.append("  </joint>")
    if embed_muscles:
        lines += muscles_lines(arm, "  ")
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


# -- the OpenSim twin (tests) ----------------------------------------------------------------

def _rpy_matrix(rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    # Rz(y) Ry(p) Rx(r)
    return [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]


def body_fixed_xyz_of_rpy(rpy) -> tuple[float, float, float]:
    """OpenSim's orientation (body-fixed X-Y-Z Euler angles, R = Rx(a) Ry(b) Rz(c))
    of URDF's rpy rotation."""
    m = _rpy_matrix(rpy)
    b = math.asin(max(-1.0, min(1.0, m[0][2])))
    a = math.atan2(-m[1][2], m[2][2])
    c = math.atan2(-m[0][1], m[0][0])
    return a, b, c


def _orthogonal(axis):
    """Two unit vectors completing ``axis`` to an orthogonal frame."""
    norm = math.sqrt(sum(v * v for v in axis))
    a = [v / norm for v in axis]
    k = min(range(3), key=lambda i: abs(a[i]))
    e = [0.0, 0.0, 0.0]
    e[k] = 1.0
    b = [a[1] * e[2] - a[2] * e[1], a[2] * e[0] - a[0] * e[2], a[0] * e[1] - a[1] * e[0]]
    nb = math.sqrt(sum(v * v for v in b))
    b = [v / nb for v in b]
    c = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    return b, c


def _frame_path(link: str) -> str:
    return f"/{ROOT}" if link == ROOT else f"/bodyset/{link}"


def osim_text(arm: Arm) -> str:
    """The same arm as an OpenSim 4 model: CustomJoints (one rotation or
    translation axis driven by the joint's coordinate), WeldJoints, a
    CoordinateCouplerConstraint per mimic joint, the same muscle elements."""
    settings = {c.name: c for c in arm.coordinates}
    lines = ['<?xml version="1.0" encoding="UTF-8" ?>', '<OpenSimDocument Version="40000">',
             f'  <Model name="{NAME}">', f'    <Ground name="{ROOT}"/>',
             "    <gravity>0 -9.80665 0</gravity>", '    <BodySet name="bodyset">', "      <objects>"]
    for link in arm.links:
        if link.name == ROOT:
            continue
        mass = link.mass if link.mass is not None else 0.001
        inertia = round(0.01 * mass, 9)
        lines += [f'        <Body name="{link.name}">', f"          <mass>{_n(mass)}</mass>",
                  "          <mass_center>0 0 0</mass_center>",
                  f"          <inertia>{_n(inertia)} {_n(inertia)} {_n(inertia)} 0 0 0</inertia>"]
        wraps = [w for w in arm.wraps if w.link == link.name]
        if wraps:
            lines += ['          <WrapObjectSet name="wrapobjectset">', "            <objects>"]
            for w in wraps:
                lines += [f'              <WrapCylinder name="{w.name}">',
                          f"                <xyz_body_rotation>{_v(w.xyz_body_rotation)}</xyz_body_rotation>",
                          f"                <translation>{_v(w.translation)}</translation>",
                          f"                <radius>{_n(w.radius)}</radius>",
                          f"                <length>{_n(w.length)}</length>",
                          f"                <quadrant>{w.quadrant}</quadrant>",
                          "              </WrapCylinder>"]
            lines += ["            </objects>", "          </WrapObjectSet>"]
        lines.append("        </Body>")
    lines += ["      </objects>", "    </BodySet>", '    <JointSet name="jointset">', "      <objects>"]
    for j in arm.joints:
        kind = "WeldJoint" if j.type == "fixed" else "CustomJoint"
        lines += [f'        <{kind} name="{j.name}">',
                  f"          <socket_parent_frame>{j.parent}_offset</socket_parent_frame>",
                  f"          <socket_child_frame>{j.child}_offset</socket_child_frame>"]
        if j.type != "fixed":
            setting = settings.get(j.name, CoordinateSpec(j.name))
            value_range = setting.range or j.limits or (-math.pi, math.pi)
            default = setting.default_value if setting.default_value is not None else 0.0
            lines += ["          <coordinates>", f'            <Coordinate name="{j.name}">',
                      f"              <default_value>{_n(default)}</default_value>",
                      f"              <range>{_v(value_range)}</range>",
                      f"              <clamped>{'false' if j.type == 'continuous' else 'true'}</clamped>",
                      "              <locked>false</locked>",
                      "            </Coordinate>", "          </coordinates>"]
        lines += ["          <frames>",
                  f'            <PhysicalOffsetFrame name="{j.parent}_offset">',
                  f"              <socket_parent>{_frame_path(j.parent)}</socket_parent>",
                  f"              <translation>{_v(j.xyz)}</translation>",
                  f"              <orientation>{_v(body_fixed_xyz_of_rpy(j.rpy))}</orientation>",
                  "            </PhysicalOffsetFrame>",
                  f'            <PhysicalOffsetFrame name="{j.child}_offset">',
                  f"              <socket_parent>{_frame_path(j.child)}</socket_parent>",
                  "              <translation>0 0 0</translation>",
                  "              <orientation>0 0 0</orientation>",
                  "            </PhysicalOffsetFrame>",
                  "          </frames>"]
        if j.type != "fixed":
            b, c = _orthogonal(j.axis)
            revolute = j.type != "prismatic"
            moving = (j.axis, j.name)
            rotation_axes = [moving, (b, None), (c, None)] if revolute else \
                [((1, 0, 0), None), ((0, 1, 0), None), ((0, 0, 1), None)]
            translation_axes = [((1, 0, 0), None), ((0, 1, 0), None), ((0, 0, 1), None)] if revolute \
                else [moving, (b, None), (c, None)]
            lines.append("          <SpatialTransform>")
            for label, axes in (("rotation", rotation_axes), ("translation", translation_axes)):
                for k, (axis, coordinate) in enumerate(axes, start=1):
                    lines += [f'            <TransformAxis name="{label}{k}">',
                              f"              <coordinates>{coordinate or ''}</coordinates>",
                              f"              <axis>{_v(axis)}</axis>"]
                    if coordinate:
                        lines.append('              <LinearFunction name="function">'
                                     "<coefficients>1 0</coefficients></LinearFunction>")
                    else:
                        lines.append('              <Constant name="function"><value>0</value></Constant>')
                    lines.append("            </TransformAxis>")
            lines.append("          </SpatialTransform>")
        lines.append(f"        </{kind}>")
    lines += ["      </objects>", "    </JointSet>", '    <ConstraintSet name="constraintset">',
              "      <objects>"]
    for j in arm.joints:
        if j.mimic is None:
            continue
        lines += [f'        <CoordinateCouplerConstraint name="{j.name}_mimic">',
                  "          <isEnforced>true</isEnforced>",
                  "          <coupled_coordinates_function>",
                  f"            <LinearFunction><coefficients>{_n(j.mimic[1])} {_n(j.mimic[2])}"
                  "</coefficients></LinearFunction>",
                  "          </coupled_coordinates_function>",
                  f"          <independent_coordinate_names>{j.mimic[0]}</independent_coordinate_names>",
                  f"          <dependent_coordinate_name>{j.name}</dependent_coordinate_name>",
                  "        </CoordinateCouplerConstraint>"]
    lines += ["      </objects>", "    </ConstraintSet>", '    <ForceSet name="forceset">', "      <objects>"]
    for m in arm.muscles:
        lines.append(f'        <{m.type} name="{m.name}">')
        lines += _muscle_properties(m, "          ")
        lines += ['          <GeometryPath name="geometrypath">', "            <PathPointSet>",
                  "              <objects>"]
        for p in m.points:
            kind = "PathPoint" if p.coordinate is None else "ConditionalPathPoint"
            lines += [f'                <{kind} name="{p.name}">',
                      f"                  <socket_parent_frame>{_frame_path(p.link)}</socket_parent_frame>",
                      f"                  <location>{_v(p.location)}</location>"]
            if p.coordinate is not None:
                lines += [f"                  <socket_coordinate>/jointset/{p.coordinate}/{p.coordinate}"
                          "</socket_coordinate>",
                          f"                  <range>{_v(p.range)}</range>"]
            lines.append(f"                </{kind}>")
        lines += ["              </objects>", "            </PathPointSet>"]
        if m.wraps:
            lines += ["            <PathWrapSet>", "              <objects>"]
            for wrap in m.wraps:
                lines.append(f'                <PathWrap name="{m.name}-{wrap}"><wrap_object>{wrap}'
                             "</wrap_object><method>hybrid</method><range>-1 -1</range></PathWrap>")
            lines += ["              </objects>", "            </PathWrapSet>"]
        lines += ["          </GeometryPath>", f"        </{m.type}>"]
    lines += ["      </objects>", "    </ForceSet>", "  </Model>", "</OpenSimDocument>"]
    return "\n".join(lines) + "\n"


# -- files ------------------------------------------------------------------------------------

COMMENTS = {
    "reference": "muscleopt sample model: a right arm, the reference "
                 "(written by sample_models/make_sample_urdf.py; do not edit)",
    "target": "muscleopt sample model: the reference arm scaled (thorax and scapula 1.05, "
              "humerus 1.12, forearm 0.92, hand 0.95) "
              "(written by sample_models/make_sample_urdf.py; do not edit)",
}


def sample_files() -> dict[str, str]:
    return {"arm_reference.urdf": urdf_text(reference_arm(), comment=COMMENTS["reference"]),
            "arm_target.urdf": urdf_text(target_arm(), comment=COMMENTS["target"])}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=HERE, help="folder to write to (default: here)")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if the files differ from what would be written")
    parser.add_argument("--osim", type=Path, default=None,
                        help="also write the OpenSim twins arm_reference.osim and arm_target.osim here")
    arguments = parser.parse_args(argv)
    files = sample_files()
    if arguments.check:
        stale = [name for name, text in files.items()
                 if not (arguments.out / name).exists()
                 or (arguments.out / name).read_bytes() != text.encode()]
        for name in stale:
            print(f"{arguments.out / name} is out of date", file=sys.stderr)
        return 1 if stale else 0
    for name, text in files.items():
        (arguments.out / name).write_bytes(text.encode())
    if arguments.osim is not None:
        (arguments.osim / "arm_reference.osim").write_bytes(osim_text(reference_arm()).encode())
        (arguments.osim / "arm_target.osim").write_bytes(osim_text(target_arm()).encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
