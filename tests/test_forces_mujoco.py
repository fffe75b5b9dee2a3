"""``muscleopt forces`` on MJCF models (muscleopt.forces.mujoco), checked by
MuJoCo itself: its muscle gain and bias, its actuator forces with the
activations set as ``act``, its inverse dynamics, its equality constraints'
Jacobian; and the sharing's optimum against scipy solving the same problem."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import mujoco_or_skip, myosim_model, run_cli, tool_script

ELBOW = "legacy/elbow/myoelbow_2dof6muscles.xml"


def _smooth_motion(model, names, frames=41, duration=1.0, amplitude=0.05, centre=None):
    """A smooth synthetic trajectory within the joint ranges: per joint a
    sine of ``amplitude`` times its range about ``centre`` (default a point
    inside the range near qpos0); (time, values, speeds, accelerations)."""
    t = np.linspace(0.0, duration, frames)
    q, u, a = [], [], []
    for k, name in enumerate(names):
        low, high = model.coordinates[name].range
        middle = (centre or {}).get(name, min(max(model.coordinates[name].default_value,
                                                  low + 0.3 * (high - low)),
                                              high - 0.3 * (high - low)))
        size, omega, phase = amplitude * (high - low), 2 * math.pi * (0.5 + 0.05 * k), k
        q.append(middle + size * np.sin(omega * t + phase))
        u.append(size * omega * np.cos(omega * t + phase))
        a.append(-size * omega ** 2 * np.sin(omega * t + phase))
    return t, np.column_stack(q), np.column_stack(u), np.column_stack(a)


def _write_csv(path, names, time, values):
    lines = [",".join(("time", *names))]
    lines += [",".join(repr(float(v)) for v in (t, *row)) for t, row in zip(time, values)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_mot(path, names, time, values, degrees=False):
    header = (f"motion\nversion=1\nnRows={len(time)}\nnColumns={len(names) + 1}\n"
              f"inDegrees={'yes' if degrees else 'no'}\nendheader\n")
    rows = ["\t".join(("time", *names))]
    rows += ["\t".join(repr(float(v)) for v in (t, *row)) for t, row in zip(time, values)]
    path.write_text(header + "\n".join(rows) + "\n")
    return path


def _elbow_motion(model, frames=41):
    return _smooth_motion(model, ("r_shoulder_elev", "r_elbow_flex"), frames, amplitude=0.05,
                          centre={"r_shoulder_elev": -0.3, "r_elbow_flex": 0.9})


@pytest.fixture(scope="module")
def elbow():
    from muscleopt.io.formats.mjcf import read_mjcf
    return read_mjcf(myosim_model(ELBOW))


@pytest.fixture(scope="module")
def myolegs(tmp_path_factory):
    myosim_model("leg/assets/myolegs_chain.xml")
    from muscleopt.io.formats.mjcf import read_mjcf
    path = tool_script("scale_mjcf").write_myosuite_top_level(
        "myolegs", tmp_path_factory.mktemp("myolegs"))
    return read_mjcf(path)


def _motion(names, time, values, file="synthetic.csv"):
    from muscleopt.model.motion import Motion
    return Motion("synthetic", time, tuple(names), values, False, {}, file)


def _mujoco_check(model, result, reserves=0.0):
    """MuJoCo's own check, independent of muscleopt.forces.mujoco.certificate:
    per frame (force residual N, generalized residual) where the generalized
    residual is the part of qfrc_inverse - qfrc_actuator - reserves that the
    active equality constraints cannot take (the distance from the range of
    their Jacobian's transpose, MuJoCo's efc_J), at every dof."""
    mujoco = mujoco_or_skip()
    frames, sharing = result.frames, result.sharing
    free = model.length_engine.mj_model.__copy__()
    free.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    constrained = model.length_engine.mj_model.__copy__()
    constrained.opt.jacobian = int(mujoco.mjtJacobian.mjJAC_DENSE)
    data, kinematic = mujoco.MjData(free), mujoco.MjData(constrained)
    identify = lambda name: mujoco.mj_name2id(free, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
    actuators = [identify(m) for m in sharing.muscles if m not in sharing.actuators]
    columns = [sharing.muscles.index(m) for m in sharing.muscles if m not in sharing.actuators]
    # The other actuators (motors, servos): their control as ctrl, or act with dynamics.
    reserves = [a for a in sharing.actuators if a.endswith("_reserve")]
    motors = [a for a in sharing.actuators if a not in reserves]
    motor_ids = [identify(m) for m in motors]
    motor_columns = [sharing.muscles.index(m) for m in motors]
    forces, generalized = [], []
    for f in range(frames.time.size):
        data.qpos[:], data.qvel[:], data.qacc[:] = frames.qpos[f], frames.qvel[f], frames.qacc[f]
        data.ctrl[:] = 0.0
        data.act[:] = 0.0
        data.act[free.actuator_actadr[actuators]] = sharing.activations[f, columns]
        for i, column in zip(motor_ids, motor_columns):
            if free.actuator_actadr[i] < 0:
                data.ctrl[i] = sharing.activations[f, column]
            else:
                data.act[free.actuator_actadr[i]] = sharing.activations[f, column]
        mujoco.mj_forward(free, data)  # actuator_force, qfrc_actuator at these act
        actuator_force = data.actuator_force[actuators].copy()
        motor_force = data.actuator_force[motor_ids].copy()
        qfrc_actuator = data.qfrc_actuator.copy()
        data.qacc[:] = frames.qacc[f]  # mj_forward wrote its own accelerations there
        mujoco.mj_inverse(free, data)
        residual = data.qfrc_inverse - qfrc_actuator
        for name in reserves:  # reserves act on their joint's dof
            joint = mujoco.mj_name2id(free, mujoco.mjtObj.mjOBJ_JOINT, name[:-len("_reserve")])
            residual[free.jnt_dofadr[joint]] -= sharing.forces[f, sharing.muscles.index(name)]
        kinematic.qpos[:], kinematic.qvel[:] = frames.qpos[f], frames.qvel[f]
        mujoco.mj_forward(constrained, kinematic)
        rows = kinematic.efc_type[:kinematic.nefc] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        jacobian = kinematic.efc_J[:kinematic.nefc * free.nv].reshape(-1, free.nv)[rows]
        if jacobian.shape[0]:
            taken = jacobian.T @ np.linalg.lstsq(jacobian.T, residual, rcond=None)[0]
            residual = residual - taken
        forces.append(max(np.abs(-actuator_force - sharing.forces[f, columns]).max(),
                          np.abs(motor_force - sharing.forces[f, motor_columns]).max(initial=0)))
        generalized.append(np.abs(residual).max())
    return np.array(forces), np.array(generalized)


def test_muscle_gain_and_bias_are_mujocos(elbow, myolegs, rng):
    """The tension per unit activation and the passive tension equal
    -mju_muscleGain and -mju_muscleBias, over lengths beyond the lengthrange
    and speeds beyond vmax both ways (every piece of the curves)."""
    mujoco = mujoco_or_skip()
    from muscleopt.mechanics.muscles import mechanics_of, muscle_type

    for model in (elbow, myolegs):
        m = model.length_engine.mj_model
        for name, i in model.length_engine.actuator_index.items():
            muscle = model.muscles[name]
            low, high = (float(v) for v in m.actuator_lengthrange[i])
            lengths = rng.uniform(low - 0.5 * (high - low), high + 1.5 * (high - low), 300)
            speeds = rng.uniform(-2.0, 2.0, 300) * muscle.optimal_fiber_length * \
                muscle.properties["vmax"]
            ours = muscle_type(muscle.type).inextensible_tendon(muscle, mechanics_of(muscle),
                                                                lengths, speeds)
            lengthrange = np.array([low, high])
            gain = np.array([mujoco.mju_muscleGain(l, v, lengthrange, m.actuator_acc0[i],
                                                   m.actuator_gainprm[i, :9].copy())
                             for l, v in zip(lengths, speeds)])
            bias = np.array([mujoco.mju_muscleBias(l, lengthrange, m.actuator_acc0[i],
                                                   m.actuator_biasprm[i, :9].copy())
                             for l in lengths])
            scale = muscle.max_isometric_force
            assert np.abs(ours.active + gain).max() <= 1e-13 * scale, name
            assert np.abs(ours.passive + bias).max() <= 1e-13 * scale, name
            assert (gain < 0).any() and (bias < 0).any() and (gain == 0).any()


def test_elbow_certificate_and_the_splines(elbow, tmp_path):
    """myo-sim's elbow over a smooth motion: the splines give the motion's
    q, q', q'' (to their interpolation error), every frame is feasible, and
    with the activations as MuJoCo's act its actuator_force is the predicted
    force and its qfrc_actuator the inverse dynamics, within 1e-9."""
    from muscleopt.forces.mujoco import certificate, read_motion_file, static_optimization

    names = ("r_shoulder_elev", "r_elbow_flex")
    time, q, u, a = _elbow_motion(elbow, 81)
    motion = read_motion_file(_write_csv(tmp_path / "elbow.csv", names, time, q))
    result = static_optimization(elbow, motion)
    frames, sharing = result.frames, result.sharing
    assert sharing.feasible.all() and sharing.coordinates == names
    assert sharing.activations.min() >= 0.001 - 1e-12  # the elbow's ctrlrange 0.001..1
    inner = slice(10, -10)  # the spline's ends are free (natural), the sine's are not
    np.testing.assert_allclose(frames.qpos[inner], q[inner], atol=1e-12)
    np.testing.assert_allclose(frames.qvel[inner], u[inner], atol=1e-5)
    np.testing.assert_allclose(frames.qacc[inner], a[inner], atol=1e-3)
    forces, generalized = _mujoco_check(elbow, result)
    assert forces.max() <= 1e-9 and generalized.max() <= 1e-9
    assert np.abs(sharing.moments).max() > 1.0  # N m: a real load (gravity, the motion)
    ours = certificate(elbow, result)
    assert ours.force_residual.max() <= 1e-9 and ours.moment_residual.max() <= 1e-9


def test_myoleg_certificate_with_the_knee_couplers(myolegs):
    """MyoLeg (80 muscles, 14 joint equality constraints): the dependent
    joints follow their polynomials (MuJoCo's equality residual efc_pos, J q'
    and d/dt (J q') = J q'' + J' q' are 0; the last by a central difference
    along q', q''), and the muscles' generalized forces equal MuJoCo's
    inverse dynamics up to what the equality constraints take, within 1e-9."""
    mujoco = mujoco_or_skip()
    from muscleopt.forces.mujoco import balanced_coordinates, static_optimization

    names = balanced_coordinates(myolegs)
    assert "knee_angle_r" in names and "knee_angle_translation2_r" not in names
    time, q, _, _ = _smooth_motion(myolegs, names, 21, duration=0.5)
    result = static_optimization(myolegs, _motion(names, time, q))
    assert result.sharing.feasible.all() and not result.warnings
    m = myolegs.length_engine.mj_model
    assert m.nq == m.nv  # hinges and slides only: qpos + h qvel is a motion
    data = mujoco.MjData(m)

    def equality(qpos, qvel):
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(m, data)
        rows = data.efc_type[:data.nefc] == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        assert rows.sum() == 14
        return data.efc_pos[:data.nefc][rows].copy(), data.efc_vel[:data.nefc][rows].copy()

    h = 1e-4
    frames = result.frames
    for f in range(time.size):
        q, u, a = frames.qpos[f], frames.qvel[f], frames.qacc[f]
        position, velocity = equality(q, u)
        assert np.abs(position).max() <= 1e-12 and np.abs(velocity).max() <= 1e-12
        ahead = equality(q + h * u + 0.5 * h * h * a, u + h * a)[1]
        behind = equality(q - h * u + 0.5 * h * h * a, u - h * a)[1]
        assert np.abs(ahead - behind).max() / (2 * h) <= 1e-6
    forces, generalized = _mujoco_check(myolegs, result)
    assert forces.max() <= 1e-9 and generalized.max() <= 1e-9
    assert np.abs(result.sharing.moments).max() > 5.0  # N m: gravity on the legs


def _reference_optimum(matrix, moments, low, high, exponent):
    """scipy's answer to min sum |a|^p, A a = tau, low <= a <= high."""
    from scipy.optimize import linprog, minimize

    if exponent == 1:
        return linprog(np.ones(matrix.shape[1]), A_eq=matrix, b_eq=moments,
                       bounds=list(zip(low, high)), method="highs").fun
    result = minimize(lambda x: np.sum(np.abs(x) ** exponent), 0.5 * (low + high),
                      jac=lambda x: exponent * np.abs(x) ** (exponent - 1) * np.sign(x),
                      constraints=[{"type": "eq", "fun": lambda x: matrix @ x - moments,
                                    "jac": lambda x: matrix}],
                      bounds=list(zip(low, high)), method="SLSQP",
                      options={"ftol": 1e-15, "maxiter": 1000})
    return result.fun


@pytest.mark.parametrize("exponent", [2.0, 1.0])
def test_the_criteria_are_the_optimum(elbow, exponent):
    """Each frame's objective is no greater than scipy's on the same problem
    (moment matrix from MuJoCo's arms and gains, bounds from ctrlrange)."""
    from muscleopt.forces.mujoco import static_optimization

    names = ("r_shoulder_elev", "r_elbow_flex")
    time, q, _, _ = _elbow_motion(elbow, 11)
    result = static_optimization(elbow, _motion(names, time, q), exponent=exponent)
    sharing = result.sharing
    assert sharing.criterion == ("activation" if exponent == 1 else "activation-squared")
    from muscleopt.forces.mujoco import muscle_capacities

    capacities = muscle_capacities(elbow, result.frames)
    passive = np.einsum("fmc,fm->fc", capacities.moment_arms, capacities.passive_force)
    matrix = capacities.moment_matrix()
    for f in range(time.size):
        ours = np.sum(np.abs(sharing.activations[f]) ** exponent)
        theirs = _reference_optimum(matrix[f], sharing.moments[f] - passive[f],
                                    capacities.minimum_activation,
                                    capacities.maximum_activation, exponent)
        assert ours <= theirs + 1e-9


TWO_HINGES = """<mujoco model="two_hinges">
  <compiler angle="radian"/>
  <worldbody>
    <body name="upper" pos="0 0 0">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="2"/>
      <site name="a" pos="0.04 0 -0.05"/>
      <body name="lower" pos="0 0 -0.3">
        <joint name="elbow" type="hinge" axis="0 1 0" range="0 2"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.02" mass="1"/>
        <site name="b" pos="0.03 0 -0.05"/>
      </body>
      <site name="c" pos="0.04 0 -0.25"/>
      <site name="d" pos="-0.04 0 -0.25"/>
      <site name="e" pos="-0.03 0 -0.35"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="flexor_path"><site site="c"/><site site="b"/></spatial>
    <spatial name="extensor_path"><site site="d"/><site site="e"/></spatial>
  </tendon>
  <actuator>
    <muscle name="flexor" tendon="flexor_path" force="400" lengthrange="0.05 0.4"/>
    <general name="capped" tendon="extensor_path" dyntype="muscle" gaintype="muscle"
             biastype="muscle" gainprm="0.75 1.05 100 200 0.5 1.6 1.5 1.3 1.2"
             biasprm="0.75 1.05 100 200 0.5 1.6 1.5 1.3 1.2" lengthrange="0.05 0.4"
             actlimited="true" actrange="0.1 0.6"/>
    <general name="extensor" tendon="extensor_path" dyntype="muscle" gaintype="muscle"
             biastype="muscle" gainprm="0.75 1.05 300 200 0.5 1.6 1.5 1.3 1.2"
             biasprm="0.75 1.05 300 200 0.5 1.6 1.5 1.3 1.2"
             lengthrange="0.05 0.4" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


def test_a_joint_no_muscle_spans_gets_a_reserve_or_is_reported(tmp_path):
    """The shoulder of a two-hinge arm has no muscle: without reserves every
    frame is infeasible with the shoulder's inverse-dynamics moment missing
    (the elbow still balanced); with --reserves the reserve carries exactly
    that moment and MuJoCo's check holds. The extensor's ctrllimited false
    keeps the default bounds [0, 1], "capped" has actrange 0.1..0.6; a joint
    without a column stays at qpos0."""
    mujoco_or_skip()
    from muscleopt.forces.mujoco import static_optimization
    from muscleopt.io.formats.mjcf import read_mjcf

    path = tmp_path / "arm.xml"
    path.write_text(TWO_HINGES)
    model = read_mjcf(path)
    time, q, _, _ = _smooth_motion(model, ("shoulder", "elbow"), 21, amplitude=0.1)
    bare = static_optimization(model, _motion(("shoulder", "elbow"), time, q))
    assert not bare.sharing.feasible.any()
    np.testing.assert_allclose(bare.sharing.missing_moment[:, 0], bare.sharing.moments[:, 0],
                               rtol=1e-9, atol=1e-12)
    assert np.abs(bare.sharing.moments[:, 0]).min() > 0.1  # N m: gravity on the arm
    helped = static_optimization(model, _motion(("shoulder", "elbow"), time, q), reserves=10.0)
    sharing = helped.sharing
    assert sharing.feasible.all()
    assert sharing.muscles == ("flexor", "capped", "extensor", "shoulder_reserve",
                               "elbow_reserve")
    np.testing.assert_allclose(sharing.forces[:, 3], sharing.moments[:, 0], rtol=1e-9)
    forces, generalized = _mujoco_check(model, helped)
    assert forces.max() <= 1e-9 and generalized.max() <= 1e-9
    from muscleopt.forces.mujoco import activation_bounds, certificate
    ours = certificate(model, helped)
    assert ours.force_residual.max() <= 1e-9 and ours.moment_residual.max() <= 1e-9
    assert certificate(model, bare).moment_residual.min() > 0.1  # the missing shoulder moment
    engine = model.length_engine
    low, high = activation_bounds(engine.mj_model, [engine.actuator_index[m] for m in
                                                    ("flexor", "capped", "extensor")])
    assert low.tolist() == [0.0, 0.1, 0.0] and high.tolist() == [1.0, 0.6, 1.0]
    assert np.all(sharing.activations[:, 1] >= 0.1 - 1e-12)
    elbow_only = static_optimization(model, _motion(("elbow",), time, q[:, 1:]), reserves=10.0)
    assert np.all(elbow_only.frames.qpos[:, 0] == 0.0)  # the shoulder's qpos0


# The two-hinge arm with other actuators: a motor on the shoulder (its force
# capped by forcerange), a position servo on the elbow (affine bias), a
# filtered <general> on the flexor's tendon (activation dynamics, ctrlrange).
MOTORS = """
    <motor name="shoulder_motor" joint="shoulder" gear="2" forcelimited="true"
           forcerange="-3 4"/>
    <position name="elbow_servo" joint="elbow" kp="1" ctrllimited="true" ctrlrange="-2 2"/>
    <general name="filtered" tendon="flexor_path" dyntype="filter" dynprm="0.05" gainprm="30"
             ctrllimited="true" ctrlrange="0 1"/>
  </actuator>"""


def _moment_columns(model, result, f):
    """MuJoCo's own moment matrix of frame f: for each unknown, the change of
    qfrc_actuator (at the balanced dofs) per unit of it (act for muscles and
    filters, ctrl otherwise), and what acts at zero (the bias forces)."""
    mujoco = mujoco_or_skip()
    free = model.length_engine.mj_model.__copy__()
    free.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    data = mujoco.MjData(free)
    frames, sharing = result.frames, result.sharing
    dofs = [free.jnt_dofadr[mujoco.mj_name2id(free, mujoco.mjtObj.mjOBJ_JOINT, c)]
            for c in sharing.coordinates]

    def produced(name=None):
        data.qpos[:], data.qvel[:] = frames.qpos[f], frames.qvel[f]
        data.ctrl[:], data.act[:] = 0.0, 0.0
        if name is not None:
            i = mujoco.mj_name2id(free, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if free.actuator_actadr[i] < 0:
                data.ctrl[i] = 1.0
            else:
                data.act[free.actuator_actadr[i]] = 1.0
        mujoco.mj_forward(free, data)
        return data.qfrc_actuator[dofs].copy()

    zero = produced()
    return np.column_stack([produced(n) - zero for n in sharing.muscles]), zero


def test_motors_servos_and_filtered_actuators_are_unknowns_as_opensims_actuators(tmp_path):
    """Every non-muscle actuator whose force is linear in its control is an
    unknown of the sharing (OpenSim's StaticOptimization takes every
    ScalarActuator): the shoulder, which no muscle spans, is balanced by its
    motor; MuJoCo, given the controls, produces the moments the motion needs
    and the forces reported (MuJoCo's sign); the bounds are ctrlrange and
    forcerange / gain; each frame is the optimum of MuJoCo's own moment
    matrix (scipy)."""
    mujoco_or_skip()
    from muscleopt.forces.mujoco import certificate, motor_capacities, static_optimization
    from muscleopt.io.formats.mjcf import read_mjcf

    path = tmp_path / "arm.xml"
    path.write_text(TWO_HINGES.replace("  </actuator>", MOTORS))
    model = read_mjcf(path)
    names = ("shoulder", "elbow")
    time, q, _, _ = _smooth_motion(model, names, 11, amplitude=0.1)
    result = static_optimization(model, _motion(names, time, q))
    sharing = result.sharing
    assert sharing.muscles == ("flexor", "capped", "extensor", "shoulder_motor", "elbow_servo",
                               "filtered")
    assert sharing.actuators == ("shoulder_motor", "elbow_servo", "filtered")
    assert sharing.feasible.all() and set(sharing.status) == {"optimal"}
    assert (sharing.activations[:, 4:] > 0.01).all()  # the servo and the filter both share
    forces, generalized = _mujoco_check(model, result)
    assert forces.max() <= 1e-9 and generalized.max() <= 1e-9
    ours = certificate(model, result)
    assert ours.force_residual.max() <= 1e-9 and ours.moment_residual.max() <= 1e-9
    # The motor carries the shoulder's whole moment: gear 2 x its force.
    shoulder = sharing.muscles.index("shoulder_motor")
    np.testing.assert_allclose(2 * sharing.forces[:, shoulder], sharing.moments[:, 0],
                               rtol=1e-9, atol=1e-12)
    actuators, gain, bias, _ = motor_capacities(model, result.frames)
    assert [(a.name, a.min_control, a.max_control) for a in actuators] == [
        ("shoulder_motor", -3.0, 4.0), ("elbow_servo", -2.0, 2.0), ("filtered", 0.0, 1.0)]
    elbow = q[:, 1]
    np.testing.assert_allclose(bias[:, 1], -result.frames.qpos[:, 1], rtol=1e-12)
    assert gain[:, 0].tolist() == [1.0] * time.size and gain[:, 2].tolist() == [30.0] * time.size
    assert np.abs(elbow).max() > 0.1
    low = np.array([0.0, 0.1, 0.0, -3.0, -2.0, 0.0])
    high = np.array([1.0, 0.6, 1.0, 4.0, 2.0, 1.0])
    for f in range(time.size):
        matrix, zero = _moment_columns(model, result, f)
        theirs = _reference_optimum(matrix, sharing.moments[f] - zero, low, high, 2.0)
        assert np.sum(sharing.activations[f] ** 2) <= theirs + 1e-9
        assert np.all(sharing.activations[f] >= low - 1e-12)
        assert np.all(sharing.activations[f] <= high + 1e-12)


def test_an_actuator_not_linear_in_its_control_is_refused_in_one_line(tmp_path):
    mujoco_or_skip()
    from muscleopt.errors import UserError
    from muscleopt.forces.mujoco import static_optimization
    from muscleopt.io.formats.mjcf import read_mjcf

    path = tmp_path / "arm.xml"
    path.write_text(TWO_HINGES.replace("  </actuator>", """
    <general name="user_gain" joint="shoulder" gaintype="user"/>
  </actuator>"""))
    model = read_mjcf(path)
    time, q, _, _ = _smooth_motion(model, ("shoulder", "elbow"), 11, amplitude=0.1)
    with pytest.raises(UserError) as raised:
        static_optimization(model, _motion(("shoulder", "elbow"), time, q))
    message = str(raised.value)
    assert "'user_gain'" in message and "linear in its control" in message and "\n" not in message


def test_the_elbow_exoskeletons_motor_shares_the_moment(tmp_path):
    """myo-sim's elbow with an exoskeleton motor (gear 8.5, no ctrlrange): the
    motor is an unknown beside the six muscles, and MuJoCo's check holds."""
    from muscleopt.forces.mujoco import static_optimization
    from muscleopt.io.formats.mjcf import read_mjcf

    model = read_mjcf(myosim_model("legacy/elbow/myoelbow_1dof6muscles_1dofexo.xml"))
    time = np.linspace(0.0, 1.0, 21)
    q = (0.9 + 0.4 * np.sin(math.pi * time))[:, None]
    result = static_optimization(model, _motion(("r_elbow_flex",), time, q))
    sharing = result.sharing
    assert sharing.actuators == ("Exo",) and sharing.feasible.all()
    exo = sharing.muscles.index("Exo")
    assert np.abs(sharing.forces[:, exo]).min() > 1e-3
    forces, generalized = _mujoco_check(model, result)
    assert forces.max() <= 1e-9 and generalized.max() <= 1e-9


def test_forces_command_on_the_elbow_csv_and_mot_agree(capsys, tmp_path, elbow):
    """The command writes OpenSim's two files and the figures (folders made),
    the forces equal the library's, a .mot of the same motion gives the same
    numbers, --exponent 1 the LP, --lowpass-cutoff OpenSim's filter."""
    from muscleopt.forces.mujoco import read_motion_file, static_optimization
    from muscleopt.io.motion import read_motion

    names = ("r_shoulder_elev", "r_elbow_flex")
    time, q, _, _ = _elbow_motion(elbow, 31)
    model = myosim_model(ELBOW)
    csv = _write_csv(tmp_path / "elbow.csv", names, time, q)
    mot = _write_mot(tmp_path / "elbow_mot.mot", names, time, q)
    out = tmp_path / "results"
    code, stdout, err = run_cli(capsys, "forces", model, "--motion", csv, "--results-dir", out,
                                "--plots", out / "figures")  # both folders made, in order
    assert code == 0, err
    assert "31 frames, 0 infeasible" in stdout
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["activations.png",
                                                                    "forces.png"]
    activations = read_motion(out / "elbow_StaticOptimization_activation.sto")
    written = read_motion(out / "elbow_StaticOptimization_force.sto")
    expected = static_optimization(elbow, read_motion_file(csv)).sharing
    assert written.labels == expected.muscles
    np.testing.assert_allclose(written.values, expected.forces, rtol=0, atol=1e-8)
    np.testing.assert_allclose(activations.values, expected.activations, rtol=0, atol=1e-8)
    # The certificate beside them, as for an OpenSim setup: every frame proven optimal.
    certificate = read_motion(out / "elbow_StaticOptimization_certificate.sto")
    assert certificate.labels == ("objective", "duality_gap", "kkt_residual", "moment_residual",
                                  "status")
    np.testing.assert_allclose(certificate.values[:, 0], expected.objective, rtol=1e-7, atol=0)
    assert (certificate.values[:, 4] == 0).all() and certificate.values[:, 0].min() > 0
    np.testing.assert_allclose(certificate.values[:, 3], expected.moment_residual, rtol=1e-6,
                               atol=1e-12)
    code, _, err = run_cli(capsys, "forces", model, "--motion", mot, "--results-dir", out,
                           "--exponent", "1")
    assert code == 0, err
    lp = read_motion(out / "elbow_mot_StaticOptimization_activation.sto")
    assert lp.values.sum(axis=1).max() <= activations.values.sum(axis=1).max() + 1e-6
    code, stdout, err = run_cli(capsys, "forces", model, "--motion", mot, "--results-dir", out,
                                "--force", "-q")
    assert code == 0 and stdout == "", err
    again = read_motion(out / "elbow_mot_StaticOptimization_activation.sto")
    np.testing.assert_array_equal(again.values, activations.values)
    code, _, err = run_cli(capsys, "forces", model, "--motion", csv, "--results-dir",
                           tmp_path / "window", "--start", "0.2", "--end", "0.5")
    assert code == 0, err
    window = read_motion(tmp_path / "window" / "elbow_StaticOptimization_activation.sto")
    inside = (time >= 0.2 - 1e-12) & (time <= 0.5 + 1e-12)
    np.testing.assert_allclose(window.time, time[inside], rtol=0, atol=1e-8)
    np.testing.assert_allclose(window.values, activations.values[inside], rtol=0, atol=1e-8)
    degrees = _write_mot(tmp_path / "elbow_degrees.mot", names, time, np.degrees(q), True)
    code, _, err = run_cli(capsys, "forces", model, "--motion", degrees, "--results-dir", out)
    assert code == 0, err
    in_degrees = read_motion(out / "elbow_degrees_StaticOptimization_activation.sto")
    np.testing.assert_allclose(in_degrees.values, activations.values, rtol=0, atol=2e-8)  # 8 digits
    code, _, err = run_cli(capsys, "forces", model, "--motion", csv, "--results-dir", out,
                           "--lowpass-cutoff", "2", "--force")
    assert code == 0, err
    filtered = read_motion(out / "elbow_StaticOptimization_activation.sto")
    expected = static_optimization(elbow, read_motion_file(csv), cutoff=2.0).sharing
    np.testing.assert_allclose(filtered.values, expected.activations, rtol=0, atol=1e-8)
    # OpenSim's filter resamples a motion with rounded times at its smallest step
    rows = [int(np.argmin(np.abs(filtered.time - t))) for t in activations.time]
    assert np.abs(filtered.time[rows] - activations.time).max() < 1e-9
    assert np.abs(filtered.values[rows] - activations.values).max() > 1e-4


def _refused(capsys, tmp_path, *args, says):
    out = tmp_path / "never"
    code, stdout, err = run_cli(capsys, "forces", *args, "--results-dir", out)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    for word in says:
        assert word in lines[0], lines[0]
    assert not out.exists()
    return lines[0]


def test_forces_command_bad_mjcf_inputs(capsys, tmp_path, elbow):
    model = myosim_model(ELBOW)
    names = ("r_shoulder_elev", "r_elbow_flex")
    time, q, _, _ = _elbow_motion(elbow, 12)
    unknown = _write_csv(tmp_path / "unknown.csv", ("r_elbow_flex", "wrist", "hip"), time,
                         np.column_stack([q[:, 1], q[:, 1], q[:, 1]]))
    _refused(capsys, tmp_path, model, "--motion", unknown, says=("unknown.csv", "wrist, hip",
                                                                 "2 columns"))
    mot = _write_mot(tmp_path / "unknown.mot", ("r_elbow_flex", "pelvis_tx"), time,
                     np.column_stack([q[:, 1], q[:, 1]]))
    _refused(capsys, tmp_path, model, "--motion", mot, says=("pelvis_tx",))
    for bad in ("nan", "inf", "1e999"):
        values = q.astype(object)
        values[5, 1] = bad
        path = tmp_path / f"bad_{bad}.csv"
        path.write_text("time,r_shoulder_elev,r_elbow_flex\n" + "".join(
            f"{t!r},{row[0]!r},{row[1]}\n" for t, row in zip(time.tolist(), values.tolist())))
        _refused(capsys, tmp_path, model, "--motion", path, says=(f"bad_{bad}.csv:7",))
    nan_mot = _write_mot(tmp_path / "nan.mot", names, time, np.where(time[:, None] > 0.5,
                                                                        np.nan, q))
    _refused(capsys, tmp_path, model, "--motion", nan_mot, says=("nan.mot", "not finite"))
    empty = tmp_path / "empty.csv"
    empty.write_text("time,r_elbow_flex\n")
    _refused(capsys, tmp_path, model, "--motion", empty, says=("empty.csv", "no frames"))
    empty.write_text("")
    _refused(capsys, tmp_path, model, "--motion", empty, says=("empty.csv", "empty"))
    empty_mot = _write_mot(tmp_path / "empty.mot", names, time[:0], q[:0])
    _refused(capsys, tmp_path, model, "--motion", empty_mot, says=("empty.mot", "no rows"))
    short = _write_csv(tmp_path / "short.csv", names, time[:3], q[:3])
    _refused(capsys, tmp_path, model, "--motion", short, says=("short.csv", "3 rows"))
    only_time = tmp_path / "only_time.csv"
    only_time.write_text("time\n0\n0.1\n0.2\n0.3\n0.4\n0.5\n")
    _refused(capsys, tmp_path, model, "--motion", only_time, says=("no joint columns",))
    good = _write_csv(tmp_path / "good.csv", names, time, q)
    for exponent in ("0", "-1", "nan", "inf"):
        _refused(capsys, tmp_path, model, "--motion", good, "--exponent", exponent,
                 says=("--exponent",))
    _refused(capsys, tmp_path, model, "--motion", good, "--reserves", "0", says=("--reserves",))
    last = time[-1]
    _refused(capsys, tmp_path, model, "--motion", good, "--start", str(last + 0.1),
             says=("good.csv", "miss the window"))
    _refused(capsys, tmp_path, model, "--motion", good, "--end", "-1", says=("miss the window",))
    _refused(capsys, tmp_path, model, "--motion", good, "--start", "0.5", "--end", "0.2",
             says=("not a time window",))
    _refused(capsys, tmp_path, model, says=("--motion",))
    _refused(capsys, tmp_path, model, "--motion", good, "--passive", says=("--passive",))
    _refused(capsys, tmp_path, "--motion", good, says=("MODEL.xml",))
    _refused(capsys, tmp_path, model, "--motion", good, "--setup", good, says=("--setup",))
    _refused(capsys, tmp_path, model, "--motion", good, "--moments", good, says=("--moments",))
    _refused(capsys, tmp_path, model, "--motion", tmp_path / "none.csv", says=("none.csv",
                                                                               "no such file"))
    osim = tmp_path / "model.osim"
    osim.write_text("<OpenSimDocument/>")
    _refused(capsys, tmp_path, osim, "--motion", good, says=("not an MJCF model",))
    backwards = _write_csv(tmp_path / "backwards.csv", names, time[::-1], q)
    _refused(capsys, tmp_path, model, "--motion", backwards, says=("backwards.csv:3",
                                                                   "times must increase"))


def test_exponent_replaces_the_setups_and_the_setup_refuses_mjcf_options(capsys, tmp_path):
    """--exponent 1 with an OpenSim setup (whose exponent is 2) is the LP,
    as --criterion activation; --lowpass-cutoff belongs to MJCF runs; no
    model and no setup is one line."""
    from conftest import shared_model
    from muscleopt.io.motion import read_motion

    setup = shared_model("opensim-static-optimization/arm26_Setup_StaticOptimization.xml")
    results = {}
    for name, option in (("exponent", ("--exponent", "1")),
                         ("criterion", ("--criterion", "activation"))):
        folder = tmp_path / name
        folder.mkdir()
        code, _, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", folder,
                               *option)
        assert code == 0, err
        results[name] = read_motion(folder / "arm26_StaticOptimization_activation.sto").values
    np.testing.assert_array_equal(results["exponent"], results["criterion"])
    (tmp_path / "p2").mkdir()
    code, _, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path / "p2")
    assert code == 0, err
    squared = read_motion(tmp_path / "p2" / "arm26_StaticOptimization_activation.sto").values
    assert np.abs(squared - results["exponent"]).max() > 1e-3  # the exponent did change
    _refused(capsys, tmp_path, "--setup", setup, "--lowpass-cutoff", "6",
             says=("--lowpass-cutoff",))
    _refused(capsys, tmp_path, "--setup", setup, "--exponent", "0", says=("--exponent",))
    _refused(capsys, tmp_path, "--setup", setup, "--start", "0.1", says=("--start",))
    _refused(capsys, tmp_path, says=("--setup", "MODEL.xml"))


def test_a_ball_joint_is_held_and_its_forces_are_warned_about(capsys, tmp_path):
    """A ball joint is held at qpos0 and not balanced: the warning gives its
    largest generalized force, here gravity's torque on a 0.5 kg point 0.1 m
    beside the pivot, m g r; a hinge an equality holds passes its torque to
    the constraint; an unlimited slide is held and its force (m g) counted."""
    mujoco_or_skip()
    from muscleopt.forces.mujoco import static_optimization
    from muscleopt.io.formats.mjcf import read_mjcf

    path = tmp_path / "arm_and_pendulum.xml"
    path.write_text(TWO_HINGES.replace("  </worldbody>", """    <body name="pendulum" pos="0.5 0 0">
      <joint name="swivel" type="ball"/>
      <geom type="sphere" pos="0.1 0 0" size="0.02" mass="0.5"/>
    </body>
    <body name="lever" pos="-0.5 0 0">
      <joint name="held" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom type="sphere" pos="0.2 0 0" size="0.02" mass="3"/>
    </body>
  </worldbody>
  <equality><joint joint1="held" polycoef="0.1 0 0 0 0"/></equality>"""))
    model = read_mjcf(path)
    assert "swivel" not in model.coordinates
    time, q, _, _ = _smooth_motion(model, ("shoulder", "elbow"), 11, amplitude=0.1)
    result = static_optimization(model, _motion(("shoulder", "elbow"), time, q), reserves=10.0)
    assert result.sharing.feasible.all()
    # the held hinge's gravity torque (about 5.9 N m) is the equality's, not warned about
    np.testing.assert_allclose(result.frames.held_forces, 0.5 * 9.81 * 0.1, rtol=1e-12)
    assert len(result.warnings) == 1 and "0.4905" in result.warnings[0]
    good = _write_csv(tmp_path / "good.csv", ("shoulder", "elbow"), time, q)
    _refused(capsys, tmp_path, path, "--motion", good, "--reserves", "10", "--strict",
             says=("0.4905", "--strict"))
    slider = tmp_path / "arm_and_slider.xml"
    slider.write_text(TWO_HINGES.replace("  </worldbody>", """    <body name="cart" pos="0.5 0 0">
      <joint name="rail" type="slide" axis="0 0 1"/>
      <geom type="sphere" size="0.02" mass="0.25"/>
    </body>
  </worldbody>"""))
    unlimited = read_mjcf(slider)
    assert unlimited.coordinates["rail"].locked  # held at qpos0: not sampled, not balanced
    result = static_optimization(unlimited, _motion(("shoulder", "elbow"), time, q),
                                 reserves=10.0)
    assert "rail" not in result.sharing.coordinates
    np.testing.assert_allclose(result.frames.held_forces, 0.25 * 9.81, rtol=1e-12)
    plain = static_optimization(read_mjcf(myosim_model(ELBOW)),
                                _motion(("r_elbow_flex",), time, 0.9 + 0 * time[:, None]))
    assert plain.warnings == ()  # no ball or free joint, no warning
