"""tools/scale_mjcf.py: scaled copies of MyoSuite's MJCF models (issue 16's targets),
checked against what MuJoCo compiles from them."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import tool_script, mujoco_or_skip, myosim_model

ELBOW = "legacy/elbow/myoelbow_2dof6muscles.xml"
OSL = "legacy/osl/myolegs_osl.xml"


@pytest.fixture(scope="module")
def scale_mjcf():
    mujoco_or_skip()
    return tool_script("scale_mjcf")


def model_path(name, myosuite_models):
    if name in myosuite_models:
        return myosuite_models[name]
    return myosim_model({"elbow": ELBOW, "osl": OSL}[name])


def random_poses(mujoco, model, count, rng, scale_mjcf):
    """Hinge and slide joints uniformly in their ranges, couplers applied."""
    qpos = np.tile(model.qpos0, (count, 1))
    for joint in range(model.njnt):
        # (int(): `numpy integer in (enum, ...)` compares with the enum's == and is False)
        if int(model.jnt_type[joint]) in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE) \
                and model.jnt_limited[joint]:
            low, high = model.jnt_range[joint]
            qpos[:, model.jnt_qposadr[joint]] = rng.uniform(low, high, count)
    return scale_mjcf.coupled_qpos(model, qpos)


@pytest.mark.parametrize("name", ["elbow", "osl", "myolegs", "myoarm"])
def test_a_uniform_factor_scales_every_actuator_length_by_it(name, myosuite_models, scale_mjcf,
                                                            tmp_path, rng):
    # A uniform scale is a similarity: every site, wrap geom and coupled translation moves
    # by s, so every muscle length (wrapped or not) is s times the reference's, pose by pose.
    mujoco = mujoco_or_skip()
    source = model_path(name, myosuite_models)
    result = scale_mjcf.write_scaled_mjcf(source, tmp_path, 1.1)
    reference = mujoco.MjModel.from_xml_path(str(source))
    target = mujoco.MjModel.from_xml_path(str(result.top_level))
    poses = random_poses(mujoco, reference, 25, rng, scale_mjcf)
    muscles = scale_mjcf.muscle_actuators(reference)
    assert len(muscles) == {"elbow": 6, "osl": 54, "myolegs": 80, "myoarm": 63}[name]
    before = scale_mjcf.actuator_lengths(reference, poses)[:, muscles]
    after = scale_mjcf.actuator_lengths(target, scale_mjcf.coupled_qpos(target, poses))[:, muscles]
    np.testing.assert_allclose(after, 1.1 * before, rtol=1e-12, atol=0)
    # the Scale tool's rule for the muscles' parameters: lengthrange times after/before
    np.testing.assert_allclose(target.actuator_lengthrange[muscles],
                               1.1 * reference.actuator_lengthrange[muscles], rtol=1e-12)


def test_coupled_poses_satisfy_mujocos_joint_equalities(myosuite_models, scale_mjcf, rng):
    mujoco = mujoco_or_skip()
    model = mujoco.MjModel.from_xml_path(str(myosuite_models["myolegs"]))
    assert model.neq == 14
    data = mujoco.MjData(model)
    for qpos in random_poses(mujoco, model, 5, rng, scale_mjcf):
        data.qpos[:] = qpos
        mujoco.mj_fwdPosition(model, data)
        rows = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        assert rows.sum() == 14
        assert np.abs(data.efc_pos[rows]).max() < 1e-14


def expected_geometry(mujoco, model, factors, fromto):
    """What a body-wise scaling must give, from the compiled reference alone: positions in
    a body's frame times its factors, primitive sizes by OpenSim's wrap-object rules
    (geoms given by `fromto` are cylinders: their radius is size[0], also a box's)."""
    body_scale = np.array([factors.get(model.body(b).name, np.ones(3)) for b in range(model.nbody)])
    expected = {
        "body_pos": body_scale[model.body_parentid] * model.body_pos,
        "site_pos": body_scale[model.site_bodyid] * model.site_pos,
        "jnt_pos": body_scale[model.jnt_bodyid] * model.jnt_pos,
    }
    primitive = model.geom_type != mujoco.mjtGeom.mjGEOM_MESH
    sizes = model.geom_size.copy()
    for geom in np.flatnonzero(primitive):
        scale = body_scale[model.geom_bodyid[geom]]
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, model.geom_quat[geom])
        stretch = np.linalg.norm(scale[:, None] * rotation.reshape(3, 3), axis=0)
        kind = int(model.geom_type[geom])
        if model.geom(geom).name in fromto:
            sizes[geom] *= [(stretch[0] + stretch[1]) / 2] * 2 + [stretch[2]] \
                if kind in (mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_BOX) \
                else [(stretch[0] + stretch[1]) / 2, stretch[2], 1]
        elif kind in (mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE):
            sizes[geom, :2] *= [(stretch[0] + stretch[1]) / 2, stretch[2]]
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            sizes[geom, 0] *= scale.mean()
        elif kind in (mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_BOX):
            sizes[geom] *= stretch
    expected["geom_pos"] = (body_scale[model.geom_bodyid] * model.geom_pos)[primitive]
    expected["geom_size"] = sizes[primitive]
    return expected, primitive, body_scale


@pytest.mark.parametrize("name", ["elbow", "osl", "myolegs"])
def test_per_body_factors_scale_each_segment_in_its_own_frame(name, myosuite_models, scale_mjcf,
                                                              tmp_path, rng):
    # Random (sx, sy, sz) per body: MuJoCo's compiled positions (frames and euler/zaxis/
    # quat orientations resolved by MuJoCo) must be the reference's times the factors.
    mujoco = mujoco_or_skip()
    source = model_path(name, myosuite_models)
    reference = mujoco.MjModel.from_xml_path(str(source))
    names = [reference.body(b).name for b in range(1, reference.nbody)]
    factors = {body: rng.uniform(0.8, 1.25, 3) for body in names}
    result = scale_mjcf.write_scaled_mjcf(source, tmp_path, factors, lengthrange="keep")
    target = mujoco.MjModel.from_xml_path(str(result.top_level))
    fromto = {geom.name for geom in mujoco.MjSpec.from_file(str(source)).geoms
              if not np.isnan(geom.fromto[0])}
    assert len(fromto) == {"elbow": 0, "osl": 14, "myolegs": 12}[name]
    expected, primitive, body_scale = expected_geometry(mujoco, reference, factors, fromto)
    for field in ("body_pos", "site_pos", "jnt_pos"):
        np.testing.assert_allclose(getattr(target, field), expected[field], rtol=0, atol=1e-12,
                                   err_msg=field)
    np.testing.assert_allclose(target.geom_pos[primitive], expected["geom_pos"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(target.geom_size[primitive], expected["geom_size"], rtol=1e-12, atol=0)
    # coupled slide joints: range and polynomial times |S_parent axis|
    for equality in range(reference.neq):
        joint = reference.eq_obj1id[equality]
        if int(reference.jnt_type[joint]) != mujoco.mjtJoint.mjJNT_SLIDE:
            continue
        body = reference.jnt_bodyid[joint]
        rotation = np.empty(9)
        mujoco.mju_quat2Mat(rotation, reference.body_quat[body])
        axis = rotation.reshape(3, 3) @ reference.jnt_axis[joint]
        factor = np.linalg.norm(body_scale[reference.body_parentid[body]] * axis)
        np.testing.assert_allclose(target.eq_data[equality, :5], factor * reference.eq_data[equality, :5],
                                   rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(target.jnt_range[joint], factor * reference.jnt_range[joint], rtol=1e-12)
    np.testing.assert_array_equal(target.actuator_lengthrange, reference.actuator_lengthrange)


def test_the_copy_of_a_model_of_several_files(myosuite_models, scale_mjcf, tmp_path):
    mujoco = mujoco_or_skip()
    source = myosuite_models["myolegs"]
    chain = scale_mjcf.myosim_models_dir() / "leg/assets/myolegs_chain.xml"
    original = chain.read_bytes()
    result = scale_mjcf.write_scaled_mjcf(source, tmp_path / "out", 1.2)
    assert sorted(p.name for p in result.files) == [
        "myolegs.xml", "myolegs_assets.xml", "myolegs_chain.xml", "myolegs_muscle.xml",
        "myolegs_tendon.xml"]
    top = result.top_level.read_text()
    for part in ("myolegs_assets.xml", "myolegs_tendon.xml", "myolegs_muscle.xml", "myolegs_chain.xml"):
        assert f'<include file="{part}"/>' in top
    assert f'meshdir="{scale_mjcf.myosim_models_dir()}"' in top
    assert chain.read_bytes() == original  # the installed files are never written
    assert (tmp_path / "out" / "myolegs_chain.xml").read_text().count('pos="') > 300
    # the meshes of bodies with one factor each are scaled through <mesh scale>: MuJoCo's
    # centred vertices of the right femur are 1.2 times the reference's
    assert result.notes == ()
    reference = mujoco.MjModel.from_xml_path(str(source))
    target = mujoco.MjModel.from_xml_path(str(result.top_level))
    mesh = reference.mesh("r_femur").id
    start, count = reference.mesh_vertadr[mesh], reference.mesh_vertnum[mesh]
    np.testing.assert_allclose(target.mesh_vert[start:start + count],
                               1.2 * reference.mesh_vert[start:start + count], rtol=1e-5, atol=1e-7)
    # a second copy into the same folder is refused, unless asked
    with pytest.raises(scale_mjcf.ScaleError, match="exists"):
        scale_mjcf.write_scaled_mjcf(source, tmp_path / "out", 1.2)
    scale_mjcf.write_scaled_mjcf(source, tmp_path / "out", 1.2, overwrite=True)


def test_bad_factors_and_modes_write_nothing(myosuite_models, scale_mjcf, tmp_path):
    source = myosim_model(ELBOW)
    with pytest.raises(scale_mjcf.ScaleError, match="not in the model: femur_x"):
        scale_mjcf.write_scaled_mjcf(source, tmp_path / "a", {"femur_x": 1.1})
    with pytest.raises(scale_mjcf.ScaleError, match="lengthrange must be"):
        scale_mjcf.write_scaled_mjcf(source, tmp_path / "b", 1.1, lengthrange="half")
    assert not any(tmp_path.rglob("*.xml"))


def test_lengthrange_removed_is_computed_by_mujoco(scale_mjcf, tmp_path):
    mujoco = mujoco_or_skip()
    source = myosim_model(ELBOW)
    result = scale_mjcf.write_scaled_mjcf(source, tmp_path, 1.0, lengthrange="remove")
    assert result.top_level.read_text() and "0 0" in (tmp_path / "myoelbow_2dof6muscles_body.xml").read_text()
    target = mujoco.MjModel.from_xml_path(str(result.top_level))
    assert np.all(target.actuator_lengthrange[:, 1] > target.actuator_lengthrange[:, 0])


SYNTHETIC = """<mujoco model="frames">
  <compiler angle="degree" eulerseq="zYx"/>
  <default>
    <default class="wrap"><geom type="cylinder" size="0.02 0.05" euler="10 20 30"/></default>
  </default>
  <worldbody>
    <body name="thigh" pos="0.1 0.2 0.3" axisangle="1 1 0 40">
      <joint name="hip" type="hinge" axis="0 0 1" pos="0.01 0.02 0.03"/>
      <site name="origin" pos="0.03 -0.02 0.05"/>
      <geom class="wrap" name="w1" pos="0.01 0.02 -0.1"/>
      <geom class="wrap" name="w2" pos="0.01 0.02 -0.1" axisangle="1 2 3 50"/>
      <frame pos="0.02 0.01 -0.2" euler="30 -40 50">
        <site name="in_frame" pos="0.04 0.05 -0.06"/>
        <geom name="e1" type="ellipsoid" size="0.01 0.02 0.03" pos="0.01 0 0" xyaxes="1 1 0 0 1 1"/>
        <frame pos="0.01 0.02 0.03" zaxis="1 2 3">
          <body name="shank" pos="0.01 -0.3 0.02" quat="0.9 0.1 0.2 0.3">
            <joint name="knee_slide" type="slide" axis="1 0.2 0.1" pos="0 0 0"/>
            <joint name="knee" type="hinge" axis="0 0 1"/>
            <site name="insertion" pos="-0.02 0.1 0.03"/>
            <geom name="b1" type="box" size="0.01 0.02 0.03" fromto="0 0 0 0.1 0.2 -0.3"/>
            <geom name="c1" type="capsule" size="0.01" fromto="0 0.1 0 0.05 0.2 -0.3"/>
          </body>
        </frame>
      </frame>
    </body>
  </worldbody>
  <tendon><spatial name="t"><site site="origin"/><site site="in_frame"/><site site="insertion"/></spatial></tendon>
  <equality><joint joint1="knee_slide" joint2="knee" polycoef="0.01 0.02 -0.003 0 0"/></equality>
  <actuator><muscle name="m" tendon="t" lengthrange="0.3 0.5"/></actuator>
</mujoco>
"""


def test_frames_and_every_orientation_form_in_degrees(scale_mjcf, tmp_path):
    # Our own model: nested rotated frames, axisangle/euler (zYx, degrees)/xyaxes/zaxis/
    # quat/fromto and a default-class geom: MuJoCo's compiled local positions must be the
    # reference's times the body's factors, sizes by OpenSim's rules.
    mujoco = mujoco_or_skip()
    source = tmp_path / "frames.xml"
    source.write_text(SYNTHETIC)
    factors = {"thigh": (1.3, 0.8, 1.1), "shank": (0.7, 1.2, 0.9)}
    result = scale_mjcf.write_scaled_mjcf(source, tmp_path / "out", factors)
    reference = mujoco.MjModel.from_xml_path(str(source))
    target = mujoco.MjModel.from_xml_path(str(result.top_level))
    fromto = {"b1", "c1"}
    expected, primitive, body_scale = expected_geometry(mujoco, reference, factors, fromto)
    for field in ("body_pos", "site_pos", "jnt_pos"):
        np.testing.assert_allclose(getattr(target, field), expected[field], rtol=0, atol=1e-15,
                                   err_msg=field)
    np.testing.assert_allclose(target.geom_pos, expected["geom_pos"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(target.geom_size, expected["geom_size"], rtol=1e-13, atol=0)
    assert not np.allclose(target.site_pos[1], reference.site_pos[1])
    # the coupled slide: |S_thigh axis in the thigh's frame| (axis turned by both frames
    # and the shank's quat), then the muscle's lengthrange by the Scale tool's ratio
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, reference.body_quat[2])
    axis = rotation.reshape(3, 3) @ reference.jnt_axis[1]
    factor = np.linalg.norm(np.array(factors["thigh"]) * axis)
    np.testing.assert_allclose(target.eq_data[0, :3], factor * np.array([0.01, 0.02, -0.003]), rtol=1e-14)
    before = scale_mjcf.actuator_lengths(reference, scale_mjcf.coupled_qpos(reference, reference.qpos0))
    after = scale_mjcf.actuator_lengths(target, scale_mjcf.coupled_qpos(target, target.qpos0))
    np.testing.assert_allclose(target.actuator_lengthrange[0], np.array([0.3, 0.5]) * after[0, 0] / before[0, 0],
                               rtol=1e-14)
    assert 0.5 < after[0, 0] / before[0, 0] < 2 and abs(after[0, 0] / before[0, 0] - 1) > 0.01


def test_a_flattened_copy_is_one_file_with_the_same_model(myosuite_models, scale_mjcf, tmp_path, rng):
    mujoco = mujoco_or_skip()
    source = myosuite_models["myolegs"]
    several = scale_mjcf.write_scaled_mjcf(source, tmp_path / "several", 1.07)
    flat = scale_mjcf.write_scaled_mjcf(source, tmp_path / "flat", 1.07, flatten=True)
    assert [p.name for p in flat.files] == ["myolegs.xml"]
    assert sorted(p.name for p in (tmp_path / "flat").iterdir()) == ["myolegs.xml"]
    from lxml import etree

    tree = etree.parse(str(flat.top_level), etree.XMLParser(recover=True))
    assert not tree.findall(".//include") and len(tree.findall("actuator/general")) == 80
    one = mujoco.MjModel.from_xml_path(str(several.top_level))
    other = mujoco.MjModel.from_xml_path(str(flat.top_level))
    poses = random_poses(mujoco, one, 10, rng, scale_mjcf)
    np.testing.assert_array_equal(scale_mjcf.actuator_lengths(one, poses),
                                  scale_mjcf.actuator_lengths(other, poses))
    np.testing.assert_array_equal(one.actuator_lengthrange, other.actuator_lengthrange)
    # given lengthranges replace the file's, muscle by muscle
    given = scale_mjcf.write_scaled_mjcf(source, tmp_path / "given", 1.07,
                                         lengthrange={"addbrev_r": (0.08, 0.2)})
    model = mujoco.MjModel.from_xml_path(str(given.top_level))
    np.testing.assert_array_equal(model.actuator_lengthrange[model.actuator("addbrev_r").id], [0.08, 0.2])
    np.testing.assert_array_equal(model.actuator_lengthrange[1:], mujoco.MjModel.from_xml_path(
        str(source)).actuator_lengthrange[1:])
