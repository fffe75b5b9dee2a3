"""MuJoCo (MJCF) models: reading through MuJoCo, poses (independent and
coupled joints), lengths against MuJoCo's own actuator_length, the muscle
model against mju_muscleGain/mju_muscleBias, the self-map, the lengthrange
writer, and the command line."""
from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from conftest import run_cli
from muscleopt.errors import ModelError, UserError
from muscleopt.io.formats import format_of_file
from muscleopt.io.models import read_model
from muscleopt.io.xml_edit import write_attribute_values
from muscleopt.kinematics.skeleton import (body_placements, build_skeleton, configurations,
                                           coordinate_values)
from muscleopt.paths.length import musculotendon_lengths

mujoco = pytest.importorskip("mujoco")

ELBOW = "legacy/elbow/myoelbow_2dof6muscles.xml"
LEGS = "legacy/osl/myolegs_osl.xml"

# A small arm, every feature the reader handles: a hinge with ref followed by a
# slide in one body, a slide coupled to the hinge by a joint equality, a spatial
# tendon over a wrap cylinder with a sidesite, muscles with a default class, with
# lengthrange in the element or computed by MuJoCo (MJCF defaults cannot hold a
# lengthrange), and a muscle on a joint.
ARM = """<mujoco model="arm">
  <!-- a test model -->
  <compiler angle="radian"/>
  <default>
    <default class="m"><muscle range="0.7 1.1" lmin="0.4"/></default>
  </default>
  <worldbody>
    <body name="upper" pos="0 0 1">
      <geom type="capsule" size="0.03" fromto="0 0 0 0 0 -0.3" mass="2"/>
      <site name="o1" pos="0.04 0 -0.02"/>
      <site name="o2" pos="-0.04 0 -0.05"/>
      <body name="lower" pos="0 0 -0.3" quat="0.9950042 0 0.0998334 0">
        <joint name="elbow" type="hinge" axis="0 1 0" pos="0 0 0.01" range="0 2.4" ref="0.1"/>
        <joint name="slide" type="slide" axis="0 0 1" range="-0.02 0.02"/>
        <geom name="knob" type="cylinder" size="0.02 0.03" quat="0.7071068 0.7071068 0 0" mass="0.1"/>
        <site name="side" pos="0.06 0 0"/>
        <geom type="capsule" size="0.025" fromto="0 0 0 0 0 -0.3" mass="1"/>
        <site name="i1" pos="0.03 0 -0.1"/>
        <site name="i2" pos="-0.03 0 -0.08"/>
        <body name="hand" pos="0 0 -0.3">
          <joint name="wrist" type="hinge" axis="1 0 0" range="-1 1"/>
          <geom type="sphere" size="0.03" mass="0.3"/>
          <site name="i3" pos="0.02 0.01 -0.02"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <spatial name="flexor_tendon"><site site="o1"/><geom geom="knob" sidesite="side"/><site site="i1"/></spatial>
    <spatial name="extensor_tendon"><site site="o2"/><site site="i2"/></spatial>
    <spatial name="long_tendon"><site site="o1"/><site site="i1"/><site site="i3"/></spatial>
  </tendon>
  <equality>
    <joint name="slide_follows_elbow" joint1="slide" joint2="elbow" polycoef="0.001 0.004 -0.002 0.0005 0"/>
  </equality>
  <actuator>
    <muscle name="flexor" class="m" tendon="flexor_tendon" lengthrange="0.28 0.42"/>
    <muscle name="extensor" tendon="extensor_tendon" force='300'/>
    <muscle name="long" tendon="long_tendon" lengthrange='0.55 0.7'/>
    <muscle name="wrist_muscle" joint="wrist" lengthrange="-1 1" range="0.5 1.5"/>
  </actuator>
</mujoco>
"""


def myo_sim_model(relative: str) -> Path:
    try:
        import myo_sim
    except ImportError:
        pytest.skip("MyoSuite's models are not installed (pip install myo-sim)")
    path = Path(myo_sim.__file__).parent / "models" / relative
    if not path.is_file():
        pytest.skip(f"{relative} is not in this myo-sim")
    return path


@pytest.fixture
def arm(tmp_path) -> Path:
    path = tmp_path / "arm.xml"
    path.write_text(ARM)
    return path


def random_given(model, count: int, rng) -> dict[str, np.ndarray]:
    dependent = {c.dependent for c in model.couplers}
    return {name: rng.uniform(*c.range, count) for name, c in model.coordinates.items()
            if not c.locked and name not in dependent}


def mujoco_check(path, model, given, count):
    """MuJoCo's actuator_length and equality violations after muscleopt's posing, and
    the qpos of each independent joint as MuJoCo reads it by name."""
    mj_model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(mj_model)
    skeleton = build_skeleton(model)
    coordinates = coordinate_values(skeleton, given, count)
    qpos = model.length_engine.qpos(skeleton.coordinate_names, coordinates)
    lengths = np.empty((count, mj_model.nu))
    violation = np.zeros(count)
    by_name = {name: np.empty(count) for name in given}
    for pose in range(count):
        data.qpos[:] = qpos[pose]
        mujoco.mj_fwdPosition(mj_model, data)
        lengths[pose] = data.actuator_length
        equality = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        violation[pose] = np.max(np.abs(data.efc_pos[equality]), initial=0.0)
        for name in given:
            by_name[name][pose] = data.joint(name).qpos[0]
    return mj_model, skeleton, coordinates, lengths, violation, by_name


@pytest.mark.parametrize("which", ["arm", ELBOW, LEGS])
def test_lengths_are_mujocos_at_random_poses_with_the_coupled_joints_satisfied(which, arm, rng):
    path = arm if which == "arm" else myo_sim_model(which)
    model = read_model(path)
    assert format_of_file(path).name == "MuJoCo (MJCF)" and model.format == "mjcf"
    count = 60
    given = random_given(model, count, rng)
    mj_model, skeleton, coordinates, lengths, violation, by_name = mujoco_check(
        path, model, given, count)
    ours = musculotendon_lengths(skeleton, coordinates, list(model.muscles))
    index = {mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, i): i
             for i in range(mj_model.nu)}
    for name, values in ours.items():
        np.testing.assert_allclose(values, lengths[:, index[name]], rtol=0, atol=1e-12)
    # The dependent joints follow their independent one as MuJoCo's equality says.
    assert violation.max() < 1e-12
    for name, values in given.items():
        np.testing.assert_array_equal(by_name[name], values)
    # The independent joints moved the lengths (not all poses at the default).
    assert np.ptp(lengths, axis=0).max() > 1e-3


def test_the_couplers_and_held_joints_of_myolegs(rng):
    model = read_model(myo_sim_model(LEGS))
    assert len(model.muscles) == 54
    dependents = {c.dependent: c.independents[0] for c in model.couplers}
    assert dependents["knee_angle_l_translation2"] == "knee_angle_l"
    assert len(dependents) == 7
    assert any("free joint 'root' is not sampled" in note for note in model.unsupported)
    assert "root" not in model.coordinates


@pytest.mark.parametrize("which", ["arm", ELBOW])
def test_the_skeleton_places_bodies_where_mujoco_does(which, arm, rng):
    path = arm if which == "arm" else myo_sim_model(which)
    model = read_model(path)
    count = 20
    given = random_given(model, count, rng)
    mj_model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(mj_model)
    skeleton = build_skeleton(model)
    coordinates = coordinate_values(skeleton, given, count)
    qpos = model.length_engine.qpos(skeleton.coordinate_names, coordinates)
    bodies = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, mj_model.nbody)]
    placements = body_placements(skeleton, configurations(skeleton, coordinates), bodies)
    for pose in range(count):
        data.qpos[:] = qpos[pose]
        mujoco.mj_kinematics(mj_model, data)
        for b, name in enumerate(bodies, start=1):
            rotation, translation = placements[name]
            np.testing.assert_allclose(translation[pose], data.xpos[b], rtol=0, atol=1e-12)
            np.testing.assert_allclose(rotation[pose], data.xmat[b].reshape(3, 3), rtol=0, atol=1e-12)


def test_muscle_forces_are_mujocos_gain_and_bias(arm):
    from muscleopt.mechanics import equilibrate

    model = read_model(arm)
    mj_model = mujoco.MjModel.from_xml_path(str(arm))
    for name, muscle in model.muscles.items():
        i = mj_model.actuator(name).id
        low, high = mj_model.actuator_lengthrange[i]
        length = np.linspace(low - 0.6 * (high - low), high + 2.5 * (high - low), 401)
        for activation in (0.0, 0.3, 1.0):
            state = equilibrate(muscle, length, activation)
            expected = np.array([
                -(activation * mujoco.mju_muscleGain(l, 0.0, mj_model.actuator_lengthrange[i],
                                                     mj_model.actuator_acc0[i],
                                                     mj_model.actuator_gainprm[i, :9])
                  + mujoco.mju_muscleBias(l, mj_model.actuator_lengthrange[i],
                                          mj_model.actuator_acc0[i],
                                          mj_model.actuator_biasprm[i, :9])) for l in length])
            np.testing.assert_allclose(state.tendon_force, expected, rtol=1e-12, atol=1e-9)
            mujoco_normalized = (mj_model.actuator_gainprm[i, 0]
                                 + (length - low) / muscle.optimal_fiber_length)
            np.testing.assert_allclose(state.normalized_fiber_length[length > muscle.tendon_slack_length],
                                       mujoco_normalized[length > muscle.tendon_slack_length],
                                       rtol=0, atol=1e-12)
            assert np.all(state.normalized_tendon_length == 1.0)


def test_a_muscle_across_a_ball_joint_says_it_is_not_sampled(tmp_path):
    path = tmp_path / "ball.xml"
    path.write_text(ARM.replace('<joint name="wrist" type="hinge" axis="1 0 0" range="-1 1"/>',
                                '<joint name="wrist" type="ball"/>')
                    .replace('<muscle name="wrist_muscle" joint="wrist" lengthrange="-1 1" range="0.5 1.5"/>', ""))
    model = read_model(path)
    assert "wrist" not in model.coordinates
    assert model.muscles["long"].properties["notes"] == ("crosses ball joint 'wrist', which is not sampled",)
    assert model.muscles["flexor"].properties["notes"] == ()
    assert "ball joint 'wrist' is not sampled (held at its qpos0)" in model.unsupported


def test_the_arm_reads_lengthranges_from_class_element_and_mujoco(arm):
    model = read_model(arm)
    mj_model = mujoco.MjModel.from_xml_path(str(arm))
    assert list(model.muscles) == ["flexor", "extensor", "long", "wrist_muscle"]
    flexor, extensor, long, wrist = model.muscles.values()
    assert flexor.properties["range"] == (0.7, 1.1) and flexor.properties["lmin"] == 0.4
    assert wrist.properties["lengthrange"] == (-1.0, 1.0)
    assert wrist.optimal_fiber_length == 2.0 and wrist.tendon_slack_length == -2.0
    assert long.optimal_fiber_length == pytest.approx(0.15 / 0.3, abs=1e-15)
    assert long.tendon_slack_length == pytest.approx(0.55 - 0.75 * 0.15 / 0.3, abs=1e-15)
    assert extensor.max_isometric_force == 300
    assert flexor.max_isometric_force == pytest.approx(  # force = -1: scale / acc0
        mj_model.actuator_gainprm[0, 3] / mj_model.actuator_acc0[0], rel=1e-15)
    computed = [m.properties["lengthrange_computed"] for m in model.muscles.values()]
    assert computed == [False, True, False, False]
    for i, muscle in enumerate(model.muscles.values()):
        assert tuple(mj_model.actuator_lengthrange[i]) == muscle.properties["lengthrange"]
    assert any("computed by MuJoCo at compile time" in n and n.endswith(": extensor")
               for n in model.unsupported)
    assert [p.frame.body for p in wrist.path] == ["lower", "hand"]
    assert [w.wrap_object for w in flexor.wraps] == ["knob"]
    assert model.wrap_objects["knob"].type == "WrapCylinder"


def test_the_wrap_cylinder_is_mujocos_geom(arm):
    """The description's cylinder is MuJoCo's compiled geom: radius size[0],
    length twice the half-height size[1], placed on its body as MuJoCo places it."""
    model = read_model(arm)
    mj_model = mujoco.MjModel.from_xml_path(str(arm))
    geom = mj_model.geom("knob")
    knob = model.wrap_objects["knob"]
    assert knob.body == "lower" and mj_model.body(int(geom.bodyid[0])).name == "lower"
    assert knob.dimensions.radius == geom.size[0] == 0.02
    assert knob.dimensions.length == 2 * geom.size[1] == 0.06
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, geom.quat)
    np.testing.assert_allclose(knob.placement.rotation, rotation.reshape(3, 3), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(knob.placement.translation, geom.pos)


@pytest.mark.parametrize("which, n_eval", [("arm", 8), (ELBOW, 10), (LEGS, 4)])
def test_a_self_map_returns_every_lengthrange(which, n_eval, arm):
    from muscleopt.io.formats.mjcf_write import lengthrange_text
    from muscleopt.mapping.scale import scale

    path = arm if which == "arm" else myo_sim_model(which)
    model = read_model(path)
    result = scale(model, model, n_eval=n_eval)
    assert len(result.optimized) == len(model.muscles)
    negative = 0
    for m in result.optimized:
        muscle = model.muscles[m.muscle]
        written = [float(v) for v in lengthrange_text(muscle, m.optimal_fiber_length,
                                                     m.tendon_slack_length).split()]
        np.testing.assert_allclose(written, muscle.properties["lengthrange"], rtol=0, atol=1e-12)
        assert m.method == "lstsq"
        negative += m.tendon_slack_length < 0
    if which == LEGS:
        assert negative == 2  # glmax3_r/l: LT < 0 is a valid offset, not a failed fit


def scaled_copy(source: Path, target: Path, bodies: dict[str, float], meshdir: str | None = None):
    """The file with the pos of the named bodies multiplied by their factors (lxml)."""
    tree = etree.parse(str(source))
    for body in tree.getroot().iter("body"):
        if body.get("name") in bodies:
            pos = np.array(body.get("pos").split(), dtype=float) * bodies[body.get("name")]
            body.set("pos", " ".join(repr(float(v)) for v in pos))
    if meshdir is not None:
        tree.getroot().find("compiler").set("meshdir", meshdir)
    tree.write(str(target))
    return target


def flattened_elbow(tmp_path) -> Path:
    source = myo_sim_model(ELBOW)
    xml = mujoco.MjSpec.from_file(str(source)).to_xml()
    path = tmp_path / "elbow.xml"
    path.write_text(xml)
    meshes = (source.parent / "../../meshes").resolve()
    return scaled_copy(path, path, {}, str(meshes))


def assert_lengthranges_are_the_fit(output: Path, result):
    """MuJoCo loads ``output`` with each optimized muscle's lengthrange at
    LT + range * L0 of the fit; returns the loaded model."""
    loaded = mujoco.MjModel.from_xml_path(str(output))
    assert result.optimized
    for m in result.optimized:
        i = loaded.actuator(m.muscle).id
        low, high = loaded.actuator_gainprm[i, :2]
        np.testing.assert_allclose(loaded.actuator_lengthrange[i],
                                   [m.tendon_slack_length + low * m.optimal_fiber_length,
                                    m.tendon_slack_length + high * m.optimal_fiber_length],
                                   rtol=0, atol=1e-15)
    return loaded


def changed_attributes(before: bytes, after: bytes, attribute: str) -> int:
    """How many values of ``attribute`` differ; everything else must be identical."""
    pattern = re.compile(rb'(\s' + attribute.encode() + rb'=")([^"]*)(")')
    assert pattern.sub(rb"\1\3", before) == pattern.sub(rb"\1\3", after)
    return sum(a != b for a, b in zip(pattern.findall(before), pattern.findall(after)))


def test_a_scaled_elbow_gets_new_lengthranges_and_nothing_else(tmp_path):
    from muscleopt.mapping.scale import scale

    reference = flattened_elbow(tmp_path)
    target = scaled_copy(reference, tmp_path / "elbow_scaled.xml",
                         {"r_humerus": 1.0, "r_ulna_radius_hand": 1.12, "r_ulna": 1.12})
    result = scale(reference, target, n_eval=10)
    assert len(result.optimized) == 6
    data = result.model_bytes()
    before = target.read_bytes()
    assert changed_attributes(before, data, "lengthrange") == 6
    output = tmp_path / "elbow_opt.xml"
    output.write_bytes(data)
    loaded = assert_lengthranges_are_the_fit(output, result)
    old = mujoco.MjModel.from_xml_path(str(target))
    for m in result.optimized:
        i = loaded.actuator(m.muscle).id
        assert np.abs(loaded.actuator_lengthrange[i] - old.actuator_lengthrange[i]).max() > 1e-4
    # The file holds the fitted L0 and LT (to round-off).
    reread = read_model(output)
    for m in result.optimized:
        muscle = reread.muscles[m.muscle]
        assert muscle.optimal_fiber_length == pytest.approx(m.optimal_fiber_length, abs=1e-14)
        assert muscle.tendon_slack_length == pytest.approx(m.tendon_slack_length, abs=1e-14)


def test_the_arm_writer_replaces_inserts_and_keeps_every_other_byte(arm, tmp_path):
    from muscleopt.mapping.scale import scale

    target = tmp_path / "arm_scaled.xml"
    target.write_bytes(arm.read_bytes().replace(b'<body name="lower" pos="0 0 -0.3"',
                                                b'<body name="lower" pos="0 0 -0.33"'))
    from muscleopt.mapping.force import ForceSettings, scale_forces

    result = scale_forces(scale(arm, target, n_eval=6),
                          ForceSettings("volume", height=1.9, mass=80, reference_height=1.8,
                                        reference_mass=75))
    assert len(result.optimized) == 4
    data = result.model_bytes()
    before = target.read_bytes()
    # extensor's lengthrange was computed by MuJoCo: it gets one, after its last attribute.
    assert data.count(b"lengthrange=") == before.count(b"lengthrange=") + 1
    assert re.search(rb'<muscle name="extensor" tendon="extensor_tendon" force=\'[^\']+\' '
                     rb'lengthrange="[^"]+"/>', data)
    assert b"lengthrange='" in data  # the single-quoted value stays single-quoted
    stripped = re.sub(rb"""\s(lengthrange|force)=(["'])[^"']*\2""", b"", data)
    assert stripped == re.sub(rb"""\s(lengthrange|force)=(["'])[^"']*\2""", b"", before)
    output = tmp_path / "arm_opt.xml"
    output.write_bytes(data)
    loaded = assert_lengthranges_are_the_fit(output, result)
    forces = {m.muscle: m.max_isometric_force for m in result.forces.scaled}
    assert loaded.actuator_gainprm[loaded.actuator("extensor").id, 2] == pytest.approx(
        forces["extensor"], rel=1e-15)


def test_actuators_in_an_included_file_are_refused_in_one_line(tmp_path):
    from muscleopt.mapping.scale import scale

    path = myo_sim_model(ELBOW)
    result = scale(path, path, n_eval=3)
    with pytest.raises(ModelError, match=r"myoelbow_2dof6muscles.xml: muscle 'TRIlong' and 5 more "
                       r"is not defined in this file but in an included one .*flatten"):
        result.model_bytes()


def test_missing_meshes_compile_without_them(tmp_path):
    reference = flattened_elbow(tmp_path)
    moved = scaled_copy(reference, tmp_path / "no_meshes.xml", {}, str(tmp_path / "absent"))
    model = read_model(moved)
    assert len(model.muscles) == 6
    assert any(note.startswith("compiled without meshes") for note in model.unsupported)
    with_meshes = read_model(reference)
    rng = np.random.default_rng(3)
    given = random_given(model, 10, rng)
    for m in (model, with_meshes):
        skeleton = build_skeleton(m)
        lengths = musculotendon_lengths(skeleton, coordinate_values(skeleton, given, 10))
        if m is model:
            first = lengths
    for name in lengths:
        np.testing.assert_allclose(first[name], lengths[name], rtol=0, atol=1e-15)


def test_xml_files_go_to_their_format_by_root_element(tmp_path, arm):
    osim = tmp_path / "model.xml"
    osim.write_text('<?xml version="1.0"?>\n<!-- a > b <mujoco> -->\n<OpenSimDocument Version="40000"/>')
    assert format_of_file(osim).name == "OpenSim"
    assert format_of_file(tmp_path / "missing.xml").name == "OpenSim"
    mjcf = tmp_path / "m.xml"
    mjcf.write_bytes(b'\xef\xbb\xbf<?xml version="1.0"?>\n<!-- c -->\n<mujoco model="x"/>')
    assert format_of_file(mjcf).name == "MuJoCo (MJCF)"


def test_without_mujoco_mjcf_input_says_how_to_install(arm, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    code, out, err = run_cli(capsys, "inspect", arm)
    assert code == 2
    assert err.strip().splitlines() == [
        f"muscleopt: error: {arm}: reading MuJoCo (MJCF) models needs the mujoco package "
        "(pip install 'muscleopt[mujoco]')"]


def test_a_broken_mjcf_file_is_one_line(tmp_path, capsys):
    path = tmp_path / "broken.xml"
    path.write_text('<mujoco><worldbody><body name="a"><joint type="hinge" range="1"/></body>'
                    '</worldbody></mujoco>')
    code, out, err = run_cli(capsys, "inspect", path)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert f"{path}: MuJoCo cannot" in err


def test_cli_scale_sample_inspect(arm, tmp_path, capsys):
    target = tmp_path / "arm_scaled.xml"
    target.write_bytes(arm.read_bytes().replace(b'pos="0 0 -0.3" quat', b'pos="0 0 -0.32" quat'))
    code, out, err = run_cli(capsys, "inspect", arm, "--format", "json")
    assert code == 0, err
    import json
    description = json.loads(out)
    assert description["format"] == "mjcf"
    assert [m["type"] for m in description["muscles"]] == ["MuJoCoMuscle"] * 4
    coupled = {c["name"]: c["coupled_to"] for c in description["coordinates"]}
    assert coupled == {"elbow": None, "slide": "elbow", "wrist": None}
    output, report = tmp_path / "out.xml", tmp_path / "report.csv"
    code, out, err = run_cli(capsys, "scale", arm, target, "-o", output, "--report", report,
                             "--n-eval", "5")
    assert code == 0, err
    assert "4 of 4 muscles optimized" in out
    assert mujoco.MjModel.from_xml_path(str(output)).nu == 4
    import pandas as pd
    frame = pd.read_csv(report)
    assert set(frame.type) == {"MuJoCoMuscle"}
    assert "computed by MuJoCo at compile time" in frame.set_index("muscle").warnings["extensor"]
    poses = tmp_path / "poses.csv"
    poses.write_text("elbow,wrist\n0.5,0.1\n1.5,-0.3\n")
    lengths = tmp_path / "lengths.csv"
    code, out, err = run_cli(capsys, "sample", arm, "--poses", poses, "-o", lengths)
    assert code == 0, err
    frame = pd.read_csv(lengths)
    assert len(frame) == 8
    model = read_model(arm)
    skeleton = build_skeleton(model)
    given = {"elbow": np.array([0.5, 1.5]), "wrist": np.array([0.1, -0.3])}
    expected = musculotendon_lengths(skeleton, coordinate_values(skeleton, given, 2))
    for name, values in expected.items():
        np.testing.assert_allclose(frame[frame.muscle == name].mtl, values, rtol=1e-15)


def test_attribute_edits_keep_every_other_byte():
    data = (b"<r>\r\n  <!-- <m name='a' x='9'/> -->\r\n  <m name='a' note=\"x='1'\" x = '1'/>"
            b"<m name=\"b\"\t>t</m><m name='c'/></r>")

    def owners(root):
        return {e.get("name"): e for e in root.iter("m")}

    out = write_attribute_values(data, "t.xml", owners, {"a": {"x": "2 3"}, "b": {"x": "4"},
                                                          "c": {"y": "5"}})
    assert out == (b"<r>\r\n  <!-- <m name='a' x='9'/> -->\r\n  <m name='a' note=\"x='1'\" x = '2 3'/>"
                   b"<m name=\"b\" x=\"4\"\t>t</m><m name='c' y=\"5\"/></r>")
    with pytest.raises(ModelError, match="not found to write: z"):
        write_attribute_values(data, "t.xml", owners, {"z": {"x": "1"}})
    with pytest.raises(UserError):
        write_attribute_values(data, "t.xml", owners, {"a": {"x": "<"}})


def test_moment_arms_are_mujocos_actuator_moment_along_the_coupler(arm, rng):
    from muscleopt.paths.moment_arms import moment_arms

    model = read_model(arm)
    skeleton = build_skeleton(model)
    count = 12
    coordinates = coordinate_values(skeleton, random_given(model, count, rng), count)
    arms = moment_arms(skeleton, coordinates)
    assert arms.coordinates == ("elbow", "wrist") and arms.muscles == tuple(model.muscles)
    mj_model = mujoco.MjModel.from_xml_path(str(arm))
    data = mujoco.MjData(mj_model)
    qpos = model.length_engine.qpos(skeleton.coordinate_names, coordinates)
    dof = {name: mj_model.joint(name).dofadr[0] for name in ("elbow", "slide", "wrist")}
    polycoef = mj_model.eq_data[0, :5]
    for pose in range(count):
        data.qpos[:] = qpos[pose]
        mujoco.mj_fwdPosition(mj_model, data)
        moment = np.zeros((mj_model.nu, mj_model.nv))
        mujoco.mju_sparse2dense(moment, data.actuator_moment, data.moment_rownnz,
                                data.moment_rowadr, data.moment_colind)
        d = qpos[pose, mj_model.joint("elbow").qposadr[0]] - mj_model.qpos0[mj_model.joint("elbow").qposadr[0]]
        slope = polycoef[1] + 2 * polycoef[2] * d + 3 * polycoef[3] * d ** 2 + 4 * polycoef[4] * d ** 3
        np.testing.assert_allclose(arms.values[pose, :, 0],
                                   -(moment[:, dof["elbow"]] + slope * moment[:, dof["slide"]]),
                                   rtol=0, atol=1e-9)
        np.testing.assert_allclose(arms.values[pose, :, 1], -moment[:, dof["wrist"]], rtol=0, atol=1e-9)
    assert np.abs(arms.values).max() > 0.01


def test_the_plan_cache_key_covers_included_files(tmp_path):
    from muscleopt.cohort.cache import plan_key
    from muscleopt.mapping.settings import ScaleSettings

    (tmp_path / "parts").mkdir()
    top = tmp_path / "top.xml"
    top.write_text('<mujoco><!-- <include file="nothing.xml"/> --><include file="parts/a.xml"/></mujoco>')
    (tmp_path / "parts" / "a.xml").write_text('<mujoco><include file="b.xml"/></mujoco>')
    nested = tmp_path / "parts" / "b.xml"  # relative to the including file, as MuJoCo reads it
    nested.write_text("<mujoco/>")
    before = plan_key(top, ScaleSettings())
    nested.write_text('<mujoco><option timestep="0.001"/></mujoco>')
    assert plan_key(top, ScaleSettings()) != before


def test_a_missing_mjcf_file_or_folder_is_one_line(tmp_path, capsys):
    folder = tmp_path / "model.xml"
    folder.mkdir()
    for path in (tmp_path / "absent.xml", folder):
        code, out, err = run_cli(capsys, "inspect", path)
        assert code == 2 and len(err.strip().splitlines()) == 1 and str(path) in err


def test_fixed_tendons_and_pulleys_span_their_joints(tmp_path, rng):
    from muscleopt.mapping.coordinates import spanned_coordinates

    path = tmp_path / "more.xml"
    path.write_text(ARM.replace("  </tendon>", """    <fixed name="fixed_tendon"><joint joint="wrist" coef="0.02"/><joint joint="elbow" coef="-0.01"/></fixed>
    <spatial name="pulley_tendon"><site site="o1"/><site site="i1"/><pulley divisor="2"/><site site="o2"/><site site="i3"/></spatial>
  </tendon>""").replace("  </actuator>", """    <muscle name="on_fixed" tendon="fixed_tendon" lengthrange="-0.03 0.03"/>
    <muscle name="on_pulley" tendon="pulley_tendon" lengthrange="0.4 0.5"/>
  </actuator>"""))
    model = read_model(path)
    skeleton = build_skeleton(model)
    assert set(spanned_coordinates(skeleton, "on_fixed").coordinates) == {"wrist", "elbow"}
    assert set(spanned_coordinates(skeleton, "on_pulley").coordinates) == {"elbow", "wrist"}
    count = 30
    given = random_given(model, count, rng)
    mj_model, skeleton, coordinates, lengths, violation, _ = mujoco_check(path, model, given, count)
    ours = musculotendon_lengths(skeleton, coordinates, ["on_fixed", "on_pulley"])
    for name in ours:
        np.testing.assert_allclose(ours[name], lengths[:, mj_model.actuator(name).id], rtol=0,
                                   atol=1e-12)
