"""URDF models with muscles (issue: URDF through Pinocchio): the skeleton as
Pinocchio's URDF parser loads it, the muscles document, and the sample arm
described once as URDF and once as .osim giving the same lengths and the
same optimized parameters."""
from __future__ import annotations

import math
import re
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from conftest import REPO, SAMPLE_MODELS, opensim_or_skip, sample_generator
from opensim_poses import opensim_at_poses, random_independent_values
from muscleopt.errors import ModelError, UnsupportedError
from muscleopt.io import read_osim
from muscleopt.io.models import read_model
from muscleopt.io.formats.urdf import read_urdf
from muscleopt.io.formats.urdf_schema import XSD, schema
from muscleopt.kinematics.skeleton import (body_placements, build_skeleton, configurations,
                                           coordinate_values)
from muscleopt.mapping.scale import scale
from muscleopt.model.functions import LinearFunction
from muscleopt.paths.length import musculotendon_lengths
from muscleopt.paths.wrapping.cylinder import CylinderDimensions

POSES = 300


def _generator():
    return sample_generator("make_sample_urdf")


make = _generator()


@pytest.fixture(scope="module")
def twins(tmp_path_factory):
    """The sample arms as URDF (the shipped files) and as .osim (written here)."""
    folder = tmp_path_factory.mktemp("twins")
    paths = {}
    for which, arm in (("reference", make.reference_arm()), ("target", make.target_arm())):
        osim = folder / f"arm_{which}.osim"
        osim.write_text(make.osim_text(arm))
        paths[which] = (SAMPLE_MODELS / f"arm_{which}.urdf", osim)
    return paths


def test_sample_files_are_reproducible():
    for name, text in make.sample_files().items():
        assert (SAMPLE_MODELS / name).read_bytes() == text.encode(), \
            f"{name} is out of date: run python sample_models/make_sample_urdf.py"
    result = subprocess.run([sys.executable, str(SAMPLE_MODELS / "make_sample_urdf.py"), "--check"],
                            capture_output=True)
    assert result.returncode == 0, result.stderr


def test_sample_arm_description():
    model = read_urdf(SAMPLE_MODELS / "arm_reference.urdf")
    assert model.format == "urdf" and model.ground == "ground"
    assert list(model.bodies) == ["ground", "thorax", "scapula", "humerus_plane", "humerus_elv",
                                  "humerus", "ulna", "radius", "hand"]
    assert list(model.coordinates) == ["scapula_rotation", "elv_angle", "shoulder_elv",
                                       "shoulder_rot", "elbow_flexion", "pro_sup"]
    assert len(model.muscles) == 9
    assert {m.type for m in model.muscles.values()} == {"Thelen2003Muscle",
                                                         "Millard2012EquilibriumMuscle"}
    # continuous joint: range from the <Coordinate> element; default pose given there too
    assert model.coordinates["shoulder_rot"].range == (-1.0, 1.3)
    assert model.coordinates["shoulder_rot"].default_value == 0.1
    assert model.coordinates["elbow_flexion"].default_value == 0.3
    assert model.coordinates["elbow_flexion"].range == (0.0, 2.4)
    (coupler,) = model.couplers
    assert (coupler.dependent, coupler.independents) == ("scapula_rotation", ("shoulder_elv",))
    assert isinstance(coupler.function, LinearFunction)
    assert (coupler.function.slope, coupler.function.intercept) == (0.4, 0.05)
    assert [j.type for j in model.joints].count("fixed") == 2
    lat = model.muscles["LAT"]
    assert [p.kind for p in lat.path] == ["fixed", "conditional", "fixed"]
    assert lat.path[1].coordinate == "shoulder_elv" and lat.path[1].range == (0.8, 2.5)
    (wrap,) = model.muscles["TRIlong"].wraps
    assert wrap.wrap_object == "TRI_cyl" and wrap.method == "hybrid" and wrap.range == (-1, -1)
    cylinder = model.wrap_objects["TRI_cyl"]
    assert cylinder.type == "WrapCylinder" and cylinder.body == "humerus"
    assert cylinder.dimensions == CylinderDimensions(radius=0.016, length=0.05)
    assert cylinder.quadrant == "-x"


def _pinocchio_q(pin_model, model, skeleton, coordinates):
    """Configurations of Pinocchio's own URDF model for our coordinate values."""
    index = {name: i for i, name in enumerate(skeleton.coordinate_names)}
    q = np.tile(pin.neutral(pin_model), (coordinates.shape[0], 1))
    for j in range(1, pin_model.njoints):
        value = coordinates[:, index[pin_model.names[j]]]
        start = pin_model.idx_qs[j]
        if pin_model.nqs[j] == 2:  # continuous: (cos, sin)
            q[:, start], q[:, start + 1] = np.cos(value), np.sin(value)
        else:
            q[:, start] = value
    return q


GENERAL_URDF = """<?xml version="1.0"?>
<robot name="general">
  <link name="base"/>
  <link name="a"/><link name="a_tip"/><link name="b"/><link name="c"/><link name="d"/>
  <link name="e"/><link name="f"/>
  <joint name="j_a" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.7"/><axis xyz="0.3 -0.4 0.8"/>
    <limit lower="-1.2" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="j_tip" type="fixed"><parent link="a"/><child link="a_tip"/>
    <origin xyz="0 -0.3 0.05" rpy="0.1 0.2 -0.3"/></joint>
  <joint name="j_b" type="continuous"><parent link="a_tip"/><child link="b"/>
    <origin xyz="0.02 -0.1 0" rpy="-0.4 0.1 0"/><axis xyz="0 0 1"/></joint>
  <joint name="j_c" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="0 -0.2 0" rpy="0 0 1.1"/><axis xyz="1 1 0"/>
    <limit lower="-0.05" upper="0.08" effort="1" velocity="1"/></joint>
  <joint name="j_d" type="revolute"><parent link="c"/><child link="d"/>
    <origin xyz="0.01 -0.05 0.02"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
    <mimic joint="j_b" multiplier="-0.5" offset="0.2"/></joint>
  <joint name="j_e" type="fixed"><parent link="base"/><child link="e"/>
    <origin xyz="-0.1 0 0" rpy="0 1.2 0"/></joint>
  <joint name="j_f" type="revolute"><parent link="e"/><child link="f"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
    <mimic joint="j_d" multiplier="2"/></joint>
  <muscles version="1">
    <Coordinate name="j_b"><range>-2 2.5</range><default_value>0.25</default_value></Coordinate>
    <Coordinate name="j_a"><locked>true</locked><default_value>0.4</default_value></Coordinate>
  </muscles>
</robot>
"""


def test_joint_types_map_to_coordinates_and_couplers(tmp_path):
    path = tmp_path / "general.urdf"
    path.write_text(GENERAL_URDF)
    model = read_urdf(path)
    c = model.coordinates
    assert list(c) == ["j_a", "j_b", "j_c", "j_d", "j_f"]  # fixed joints: no coordinate
    assert c["j_a"].range == (-1.2, 1.5) and c["j_a"].locked and c["j_a"].default_value == 0.4
    assert c["j_b"].range == (-2.0, 2.5) and c["j_b"].default_value == 0.25
    assert c["j_c"].motion_type == "translational" and c["j_c"].range == (-0.05, 0.08)
    assert c["j_d"].motion_type == "rotational" and c["j_d"].range == (-3.0, 3.0)
    assert [(k.dependent, k.independents[0], k.function.slope, k.function.intercept)
            for k in model.couplers] == [("j_d", "j_b", -0.5, 0.2), ("j_f", "j_d", 2.0, 0.0)]
    joints = {j.name: j for j in model.joints}
    assert joints["j_tip"].type == "fixed" and not joints["j_tip"].coordinates
    np.testing.assert_allclose(joints["j_c"].translations[0].axis, np.array([1, 1, 0]) / math.sqrt(2))
    # A continuous joint without a <Coordinate> range is ranged [-pi, pi].
    path.write_text(GENERAL_URDF.replace("<range>-2 2.5</range>", ""))
    assert read_urdf(path).coordinates["j_b"].range == (-math.pi, math.pi)


@pytest.mark.parametrize("which", ["general", "arm_reference", "arm_target"])
def test_kinematics_equal_pinocchio_urdf_model(which, tmp_path, rng):
    """Our description, built into a skeleton, places every link where
    Pinocchio's own URDF model does (fixed joints folded, continuous joints
    as cos/sin, mimic joints set from their couplers)."""
    if which == "general":
        path = tmp_path / "general.urdf"
        path.write_text(GENERAL_URDF.replace("<locked>true</locked>", ""))
    else:
        path = SAMPLE_MODELS / f"{which}.urdf"
    model = read_urdf(path)
    skeleton = build_skeleton(model)
    pin_model = pin.buildModelFromUrdf(str(path))
    count = 25
    coordinates = coordinate_values(skeleton, random_independent_values(model, rng, count), count)
    ours = body_placements(skeleton, configurations(skeleton, coordinates))
    q = _pinocchio_q(pin_model, model, skeleton, coordinates)
    data = pin_model.createData()
    worst = 0.0
    for i in range(count):
        pin.forwardKinematics(pin_model, data, q[i])
        pin.updateFramePlacements(pin_model, data)
        for frame_id, frame in enumerate(pin_model.frames):
            if frame.type != pin.FrameType.BODY:
                continue
            rotation, translation = ours[frame.name]
            worst = max(worst, np.max(np.abs(rotation[i] - data.oMf[frame_id].rotation)),
                        np.max(np.abs(translation[i] - data.oMf[frame_id].translation)))
    assert set(ours) == {f.name for f in pin_model.frames if f.type == pin.FrameType.BODY}
    assert worst < 1e-12


def test_unsupported_and_invalid_joints(tmp_path):
    path = tmp_path / "bad.urdf"
    path.write_text(GENERAL_URDF.replace('type="prismatic"', 'type="floating"'))
    with pytest.raises(UnsupportedError, match="floating joints are not supported"):
        read_urdf(path)
    path.write_text(GENERAL_URDF.replace('<parent link="c"/>', '<parent link="nowhere"/>'))
    with pytest.raises(ModelError, match="parent link 'nowhere' does not exist") as error:
        read_urdf(path)
    assert error.value.line is not None
    path.write_text(GENERAL_URDF.replace('mimic joint="j_d"', 'mimic joint="j_tip"'))
    with pytest.raises(ModelError, match="mimicked joint 'j_tip' is fixed"):
        read_urdf(path)
    path.write_text(GENERAL_URDF.replace('<Coordinate name="j_b">', '<Coordinate name="j_e">'))
    with pytest.raises(ModelError, match="coordinate 'j_e' is a fixed joint"):
        read_urdf(path)


def test_pinocchio_ignores_the_muscles_element():
    with_muscles = (SAMPLE_MODELS / "arm_reference.urdf").read_text()
    skeleton_only = make.urdf_text(make.reference_arm(), embed_muscles=False)
    a, b = pin.buildModelFromXML(with_muscles), pin.buildModelFromXML(skeleton_only)
    assert (a.nq, a.njoints, a.nframes) == (b.nq, b.njoints, b.nframes)
    for x, y in zip(a.jointPlacements, b.jointPlacements):
        assert x.isApprox(y, 0.0)


def test_schema_compiles_and_validates_the_samples():
    from lxml import etree
    assert schema() is not None
    for which in ("reference", "target"):
        root = etree.parse(str(SAMPLE_MODELS / f"arm_{which}.urdf")).getroot()
        assert schema().validate(root.find("muscles")), schema().error_log
    printed = subprocess.run([sys.executable, "-m", "muscleopt.io.formats.urdf_schema"], capture_output=True,
                             text=True, cwd=REPO, check=True).stdout
    assert printed == XSD


# -- the same model as .osim and as URDF ---------------------------------------------------

def test_properties_and_coordinates_equal_the_osim_reader(twins):
    for urdf, osim in twins.values():
        a, b = read_urdf(urdf), read_osim(osim)
        assert list(a.coordinates) == list(b.coordinates)
        for name in a.coordinates:
            x, y = a.coordinates[name], b.coordinates[name]
            assert (x.range, x.default_value, x.motion_type, x.locked, x.clamped) == \
                (y.range, y.default_value, y.motion_type, y.locked, y.clamped), name
        assert list(a.muscles) == list(b.muscles)
        for name, muscle in a.muscles.items():
            other = b.muscles[name]
            assert muscle.type == other.type
            assert muscle.properties.keys() == other.properties.keys()
            assert repr(dict(muscle.properties)) == repr(dict(other.properties))
            assert [(p.name, p.kind, p.frame.body, tuple(p.location), p.coordinate, p.range)
                    for p in muscle.path] == \
                [(p.name, p.kind, p.frame.body, tuple(p.location), p.coordinate, p.range)
                 for p in other.path]
        assert a.wrap_objects.keys() == b.wrap_objects.keys()
        for name, wrap in a.wrap_objects.items():
            other = b.wrap_objects[name]
            assert (wrap.type, wrap.body, wrap.quadrant, wrap.active, wrap.dimensions) == \
                (other.type, other.body, other.quadrant, other.active, other.dimensions)
            np.testing.assert_array_equal(wrap.placement.rotation, other.placement.rotation)


def test_lengths_equal_the_osim_twin(twins, rng):
    worst = {}
    for which, (urdf, osim) in twins.items():
        a, b = read_urdf(urdf), read_osim(osim)
        sa, sb = build_skeleton(a), build_skeleton(b)
        given = random_independent_values(a, rng, POSES)
        lengths_a = musculotendon_lengths(sa, coordinate_values(sa, given, POSES))
        lengths_b = musculotendon_lengths(sb, coordinate_values(sb, given, POSES))
        for name in lengths_a:
            worst[f"{which}/{name}"] = float(np.max(np.abs(lengths_a[name] - lengths_b[name])))
    print(f"URDF vs .osim twin, {POSES} poses: max |difference| = {max(worst.values()):.2e} m "
          f"(wrapped TRIlong: {max(v for k, v in worst.items() if 'TRIlong' in k):.2e} m)")
    assert max(worst.values()) < 1e-12


def test_opensim_loads_the_twin_and_agrees_with_the_urdf(twins, rng):
    opensim = opensim_or_skip()
    for which, (urdf, osim) in twins.items():
        model = read_urdf(urdf)
        skeleton = build_skeleton(model)
        given = random_independent_values(model, rng, 100)
        read_back, expected = opensim_at_poses(opensim, osim, given, 100)
        # OpenSim assembles the mimic coupler to its tolerance; use its values.
        coordinates = coordinate_values(skeleton, {n: read_back[n] for n in given}, 100)
        lengths = musculotendon_lengths(skeleton, coordinates)
        assert set(lengths) == set(expected)
        unwrapped = max(np.max(np.abs(lengths[n] - expected[n]))
                        for n, m in model.muscles.items() if not m.wraps)
        wrapped = max(np.max(np.abs(lengths[n] - expected[n]))
                      for n, m in model.muscles.items() if m.wraps)
        print(f"{which}: URDF vs OpenSim 4.6: unwrapped {unwrapped:.2e} m, wrapped {wrapped:.2e} m")
        assert unwrapped < 1e-12
        assert wrapped < 1e-9


def test_scale_gives_equal_parameters_across_formats(twins):
    (ref_urdf, ref_osim), (target_urdf, target_osim) = twins["reference"], twins["target"]
    runs = {
        "osim": scale(read_model(ref_osim), read_model(target_osim), n_eval=6),
        "urdf": scale(read_model(ref_urdf), read_model(target_urdf), n_eval=6),
        "osim->urdf": scale(read_model(ref_osim), read_model(target_urdf), n_eval=6),
        "urdf->osim": scale(read_model(ref_urdf), read_model(target_osim), n_eval=6),
    }
    expected = runs["osim"].parameters()
    assert len(expected) == 9
    worst = 0.0
    for label, result in runs.items():
        parameters = result.parameters()
        assert parameters.keys() == expected.keys(), label
        for muscle, values in parameters.items():
            for tag, value in values.items():
                worst = max(worst, abs(value / expected[muscle][tag] - 1))
    print(f"optimized parameters, URDF vs .osim: max relative difference {worst:.2e}")
    assert worst < 1e-12


# -- muscles in a separate file ---------------------------------------------------------------

@pytest.fixture
def sidecar(tmp_path):
    arm = make.reference_arm()
    skeleton = tmp_path / "arm_skeleton.urdf"
    skeleton.write_text(make.urdf_text(arm, embed_muscles=False))
    muscles = tmp_path / "arm_muscles.xml"
    muscles.write_text(make.muscles_text(arm))
    return skeleton, muscles


def test_sidecar_reads_like_embedded(sidecar, rng):
    skeleton_path, muscles_path = sidecar
    a = read_model(skeleton_path, muscles_path)
    b = read_model(SAMPLE_MODELS / "arm_reference.urdf")
    assert a.muscles.keys() == b.muscles.keys()
    assert a.muscles["DELT1"].source.file == str(muscles_path)
    assert repr({n: dict(m.properties) for n, m in a.muscles.items()}) == \
        repr({n: dict(m.properties) for n, m in b.muscles.items()})
    assert {n: c.default_value for n, c in a.coordinates.items()} == \
        {n: c.default_value for n, c in b.coordinates.items()}
    sa, sb = build_skeleton(a), build_skeleton(b)
    given = random_independent_values(a, rng, 50)
    la = musculotendon_lengths(sa, coordinate_values(sa, given, 50))
    lb = musculotendon_lengths(sb, coordinate_values(sb, given, 50))
    assert all(np.array_equal(la[n], lb[n]) for n in la)
    assert read_model(skeleton_path).muscles == {}


def test_a_muscle_that_names_no_type_gets_the_hill_model(tmp_path):
    from muscleopt.mechanics import equilibrate
    text = (SAMPLE_MODELS / "arm_reference.urdf").read_text()
    first = re.search(r"<(Thelen2003Muscle|Millard2012EquilibriumMuscle) name=\"([^\"]+)\"", text)
    kind, name = first.group(1), first.group(2)
    start = first.start()
    end = text.index(f"</{kind}>", start) + len(f"</{kind}>")
    block = text[start:end]
    # Keep only the five classic parameters and the path: a generic muscle.
    body = "".join(re.findall(r"\s*<(?:max_isometric_force|optimal_fiber_length|tendon_slack_length|"
                              r"pennation_angle_at_optimal|max_contraction_velocity)>[^<]*</[^>]+>",
                              block))
    path_xml = re.search(r"<GeometryPath>.*?</GeometryPath>", block, re.S).group(0)
    generic = f'<Muscle name="{name}">{body}{path_xml}</Muscle>'
    urdf = tmp_path / "generic.urdf"
    urdf.write_text(text[:start] + generic + text[end:])
    muscle = read_urdf(urdf).muscles[name]
    assert muscle.type == "Hill"
    lengths = np.linspace(0.9, 1.1, 7) * (muscle.optimal_fiber_length + muscle.tendon_slack_length)
    state = equilibrate(muscle, lengths)
    assert np.all(state.converged)
    assert np.all(np.diff(state.normalized_fiber_length) > 0)
