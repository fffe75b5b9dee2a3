"""Static optimization of MuJoCo (MJCF) models: the inputs of the force
sharing computed by MuJoCo itself.

* Motion: a .mot/.sto of joint coordinates or a qpos CSV
  (muscleopt.io.qpos_csv), columns named by hinge and slide joints, values
  MuJoCo's qpos. q, q' and q'' are a quintic spline through each column and
  its derivatives (muscleopt.kinematics.motion, optionally low-pass filtered
  as OpenSim does). Joints without a column stay at qpos0.
* Joint equality constraints (MyoLeg's knee couplers) are couplers, as
  muscleopt.io.formats.mjcf reads them: q_d = q_d0 + p(q_i - q_i0) for a
  polynomial p, so q_d' = p' q_i' and q_d'' = p'' q_i'^2 + p' q_i''
  (exactly, from the coefficients). A dependent joint's column in the
  motion is replaced so.
* Inverse dynamics: MuJoCo's ``mj_inverse`` with its constraints switched
  off (``mjDSBL_CONSTRAINT``: no equality, limit or contact forces), so
  ``qfrc_inverse`` = M q'' + c(q, q') - qfrc_passive (gravity, joint damping,
  armature and springs as the model has them) at every dof.
* The moments to balance are about the *independent* joints (hinges and
  slides that are neither a coupler's dependent nor held): the virtual work
  of the generalized forces along the coupled motion, tau_j = sum_k
  (dq_k/dq_j) qfrc_k, which is what remains once the equality constraints
  take their share (their forces do no work along the constraint). The
  same projection of a muscle's ``actuator_moment`` is its moment arm.
* Muscles: MuJoCo's force gain(l, v) act + bias(l) (mju_muscleGain,
  mju_muscleBias; muscleopt.mechanics.mujoco_muscle), linear in the
  activation; the passive bias always acts (it is part of MuJoCo's actuator
  force). Forces are reported as tensions, -actuator_force. Activation
  bounds: [0, 1] (mju_muscleDynamics clamps to it), narrowed by ctrlrange
  when ctrllimited.
* Other actuators (motors, `<general>` with a fixed or affine gain and no
  or an affine bias: an exoskeleton's motor, the OSL's knee and ankle) are
  unknowns too, as OpenSim's StaticOptimization takes every ScalarActuator:
  their control x (``ctrl``; ``act`` when they have activation dynamics)
  gives MuJoCo's actuator_force gain(l, v) x + bias(l, v), reported with
  MuJoCo's sign; bounds from ctrlrange (filters: also actrange; integrators:
  actrange only) and, for a fixed gain without bias, forcerange / gain.
  x enters the objective sum |x|^p as the muscles' activations do.
* A dof no muscle reaches gets its moment from ``reserves`` (a
  CoordinateActuator of that optimal force on every balanced joint), or the
  frame is reported infeasible with its missing moment. Ball and free
  joints (and unlimited slides) are held at qpos0 and not balanced (a
  warning gives their largest generalized force); joints an equality holds
  or couples pass their force to the constraint.

Units: metres, radians, seconds, newtons, N m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from muscleopt.errors import ModelError, UserError
from muscleopt.forces.sharing import CRITERIA, ForceSharing, MuscleCapacities, share_forces
from muscleopt.io.formats.mjcf import JointPolynomial, import_mujoco
from muscleopt.model.motion import Motion
from muscleopt.kinematics.motion import coordinate_trajectories
from muscleopt.mechanics.muscles import mechanics_of, muscle_type


@dataclass(frozen=True)
class MujocoFrames:
    """What MuJoCo computes at the motion's frames. ``coordinates``: the
    balanced (independent) joints; ``qpos`` (F, nq), ``qvel``/``qacc`` (F,
    nv) as set; ``generalized_forces`` (F, nv) mj_inverse's qfrc_inverse
    without constraint forces; ``coupling`` (F, nv, C) d qvel / d q'_j of
    the coupled motion; ``muscles`` and their actuator ids ``actuators``;
    ``actuator_length``/``actuator_velocity`` (F, M) and
    ``actuator_moment`` (F, M, nv) dense; ``held_forces`` (F,) the largest
    |generalized force| at the dofs nothing balances (ball and free joints,
    unlimited slides held at qpos0; not the joints equality constraints hold)."""

    time: np.ndarray
    coordinates: tuple[str, ...]
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    generalized_forces: np.ndarray
    coupling: np.ndarray
    muscles: tuple[str, ...]
    actuators: np.ndarray
    actuator_length: np.ndarray
    actuator_velocity: np.ndarray
    actuator_moment: np.ndarray
    held_forces: np.ndarray
    # The other actuators (not muscles; see the module notes), as for the muscles.
    motors: tuple[str, ...] = ()
    motor_actuators: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    motor_length: np.ndarray | None = None
    motor_velocity: np.ndarray | None = None
    motor_moment: np.ndarray | None = None

    def moments(self) -> np.ndarray:
        """(F, C): the moments the actuation must produce about ``coordinates``."""
        return np.einsum("fkc,fk->fc", self.coupling, self.generalized_forces)

    def moment_arms(self) -> np.ndarray:
        """(F, M, C): -d(length)/dq_j along the coupled motion (OpenSim's sign:
        a positive arm makes a pull produce a positive moment)."""
        return -np.einsum("fmk,fkc->fmc", self.actuator_moment, self.coupling)


@dataclass(frozen=True)
class MujocoStaticOptimization:
    """The result: ``sharing`` (activations, forces, moments, feasibility,
    as for OpenSim models; reserves among its columns when asked for) and
    the ``frames`` MuJoCo computed; ``warnings`` for the user."""

    sharing: ForceSharing
    frames: MujocoFrames
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class Certificate:
    """Per frame, with the activations set as MuJoCo's ``act`` (the other
    actuators' controls as ``ctrl``, or ``act`` with activation dynamics):
    ``force_residual`` max |(-actuator_force) - predicted force| over the
    muscles, |actuator_force - predicted| over the others (N); ``moment_residual`` max |moments produced - moments
    required| over the balanced joints (N m, or N), the produced ones from
    MuJoCo's qfrc_actuator (plus the reserves' moments) and the required
    ones from a fresh mj_inverse, both taken about the independent joints."""

    force_residual: np.ndarray
    moment_residual: np.ndarray


def check_motion_columns(model, motion: Motion) -> None:
    """One line naming the motion's columns that are not hinge or slide
    joints of the model."""
    unknown = [label for label in motion.labels if label not in model.coordinates]
    if unknown:
        shown = ", ".join(unknown[:8]) + (f" and {len(unknown) - 8} more" if len(unknown) > 8
                                          else "")
        raise UserError(f"{motion.file}: {len(unknown)} column{'s' * (len(unknown) > 1)} "
                        f"{'are' if len(unknown) > 1 else 'is'} not a hinge or slide joint of "
                        f"{model.file}: {shown}")
    if not motion.labels:
        raise UserError(f"{motion.file}: no joint columns (only time)")


def check_time_window(motion: Motion, start: float, end: float) -> None:
    """One line when [start, end] is empty or misses the motion's times."""
    first, last = float(motion.time[0]), float(motion.time[-1])
    if math.isnan(start) or math.isnan(end) or start > end:
        raise UserError(f"--start {start:g} --end {end:g}: not a time window")
    if start > last or end < first:
        raise UserError(f"{motion.file}: its times {first:g}..{last:g} s miss the window "
                        f"{start:g}..{end:g} s")


def read_motion_file(path) -> Motion:
    """A .mot/.sto (OpenSim's Storage) or a .csv of qpos."""
    if Path(path).suffix.lower() == ".csv":
        from muscleopt.io.qpos_csv import read_qpos_csv
        return read_qpos_csv(path)
    from muscleopt.io.motion import read_motion
    return read_motion(path)


def balanced_coordinates(model) -> tuple[str, ...]:
    """Hinges and slides that are neither a coupler's dependent nor held."""
    dependent = {c.dependent for c in model.couplers}
    return tuple(name for name, c in model.coordinates.items()
                 if name not in dependent and not c.locked)


def _coupled_motion(model, names, values, speeds, accelerations, balanced):
    """Values, speeds, accelerations (F, n) with each coupler's dependent as
    its polynomial moves it, and d q / d q_j (F, n, C) for the ``balanced``
    joints. Couplers come in dependency order (io.mjcf orders them)."""
    q, u, a = (np.array(x, dtype=float) for x in (values, speeds, accelerations))
    frames = q.shape[0]
    column = {name: k for k, name in enumerate(names)}
    jacobian = np.zeros((frames, len(names), len(balanced)))
    for c, name in enumerate(balanced):
        jacobian[:, column[name], c] = 1.0
    for coupler in model.couplers:
        function = coupler.function
        if not isinstance(function, JointPolynomial) or len(coupler.independents) != 1:
            raise ModelError(f"coupler {coupler.name!r} is not a MuJoCo joint equality",
                             model.file)
        d, i = column[coupler.dependent], column[coupler.independents[0]]
        x = q[:, i] - function.independent_reference
        value = np.zeros(frames)
        slope = np.zeros(frames)
        curvature = np.zeros(frames)
        for power, coefficient in enumerate(function.coefficients):
            value += coefficient * x ** power
            if power >= 1:
                slope += power * coefficient * x ** (power - 1)
            if power >= 2:
                curvature += power * (power - 1) * coefficient * x ** (power - 2)
        q[:, d] = function.dependent_reference + value
        u[:, d] = slope * u[:, i]
        a[:, d] = curvature * u[:, i] ** 2 + slope * a[:, i]
        jacobian[:, d] = slope[:, None] * jacobian[:, i]
    return q, u, a, jacobian


def mujoco_frames(model, motion: Motion, cutoff: float = -1.0, start: float = -math.inf,
                  end: float = math.inf) -> MujocoFrames:
    """MuJoCo's inverse dynamics, actuator lengths, speeds and moments at
    the frames of ``motion`` (see the module notes). One MjData reused over
    the frames (MuJoCo has no batched mj_inverse)."""
    engine = model.length_engine
    mujoco = import_mujoco(model.file, "static optimization of MJCF models needs")
    check_motion_columns(model, motion)
    check_time_window(motion, start, end)
    trajectories = coordinate_trajectories(model, motion, cutoff, start, end)
    names = trajectories.coordinates
    balanced = balanced_coordinates(model)
    q, u, a, jacobian = _coupled_motion(model, names, trajectories.values, trajectories.speeds,
                                        trajectories.accelerations, balanced)
    # A copy of the compiled model: switching its constraints off must not
    # change the model the lengths are computed with.
    mj_model = engine.mj_model.__copy__()
    mj_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    frames = q.shape[0]
    nv, nu = mj_model.nv, mj_model.nu
    joint = {name: mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names}
    dof = np.array([mj_model.jnt_dofadr[joint[name]] for name in names], dtype=int)
    coupling = np.zeros((frames, nv, len(balanced)))
    coupling[:, dof, :] = jacobian
    qpos = engine.qpos(names, q)
    qvel = np.zeros((frames, nv))
    qvel[:, dof] = u
    qacc = np.zeros((frames, nv))
    qacc[:, dof] = a
    muscles = tuple(model.muscles)
    actuators = np.array([engine.actuator_index[m] for m in muscles], dtype=int)
    generalized = np.empty((frames, nv))
    length = np.empty((frames, nu))
    velocity = np.empty((frames, nu))
    moment = np.empty((frames, nu, nv))
    dense = np.empty((nu, nv))
    data = mujoco.MjData(mj_model)
    for f in range(frames):
        data.qpos[:], data.qvel[:], data.qacc[:] = qpos[f], qvel[f], qacc[f]
        mujoco.mj_inverse(mj_model, data)
        generalized[f] = data.qfrc_inverse
        length[f] = data.actuator_length
        velocity[f] = data.actuator_velocity
        mujoco.mju_sparse2dense(dense, data.actuator_moment, data.moment_rownnz,
                                data.moment_rowadr, data.moment_colind)
        moment[f] = dense
    # Dofs whose generalized force nothing takes: not balanced, not a
    # coupler's dependent, not held by an active joint equality (ball and
    # free joints, an unlimited slide muscleopt holds at qpos0).
    taken = np.zeros(nv, dtype=bool)
    taken[dof] = [name in balanced for name in names]
    dependent = {c.dependent for c in model.couplers}
    for e in range(mj_model.neq):
        if (mj_model.eq_active0[e] and mj_model.eq_type[e] == int(mujoco.mjtEq.mjEQ_JOINT)):
            dependent.add(mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT,
                                            int(mj_model.eq_obj1id[e])))
    taken[dof] |= [name in dependent for name in names]
    held = np.abs(generalized[:, ~taken]).max(axis=1, initial=0.0)
    others = np.setdiff1d(np.arange(nu), actuators)
    motors = tuple(mujoco_name(mj_model, i) for i in others)
    return MujocoFrames(trajectories.time, balanced, qpos, qvel, qacc, generalized, coupling,
                        muscles, actuators, length[:, actuators], velocity[:, actuators],
                        moment[:, actuators], held, motors, others, length[:, others],
                        velocity[:, others], moment[:, others])


def activation_bounds(mj_model, actuators) -> tuple[np.ndarray, np.ndarray]:
    """(M,) [0, 1] (mju_muscleDynamics clamps the control to it), narrowed
    by ctrlrange where ctrllimited and by actrange where actlimited (MuJoCo
    clamps act to it)."""
    low, high = np.zeros(len(actuators)), np.ones(len(actuators))
    for flag, bounds in (("actuator_ctrllimited", "actuator_ctrlrange"),
                         ("actuator_actlimited", "actuator_actrange")):
        limited = np.asarray(getattr(mj_model, flag), dtype=bool)[actuators]
        ranges = np.asarray(getattr(mj_model, bounds), dtype=float)[actuators]
        low[limited] = np.maximum(low[limited], ranges[limited, 0])
        high[limited] = np.minimum(high[limited], ranges[limited, 1])
    empty = np.flatnonzero(low > high)
    if empty.size:
        raise ModelError(f"actuator {mujoco_name(mj_model, actuators[empty[0]])!r}: its "
                         f"ctrlrange and actrange leave no activation within [0, 1]")
    return low, high


def mujoco_name(mj_model, actuator: int) -> str:
    import mujoco
    return mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(actuator)) or str(actuator)


def muscle_capacities(model, frames: MujocoFrames) -> MuscleCapacities:
    """The force sharing's inputs: moment arms about the balanced joints,
    MuJoCo's tension per unit activation (-gain) and passive tension
    (-bias) at each frame's actuator length and speed, activation bounds."""
    active = np.empty_like(frames.actuator_length)
    passive = np.empty_like(frames.actuator_length)
    for m, name in enumerate(frames.muscles):
        muscle = model.muscles[name]
        forces = muscle_type(muscle.type).inextensible_tendon(
            muscle, mechanics_of(muscle), frames.actuator_length[:, m],
            frames.actuator_velocity[:, m])
        active[:, m], passive[:, m] = forces.active, forces.passive
    low, high = activation_bounds(model.length_engine.mj_model, frames.actuators)
    return MuscleCapacities(frames.time, frames.muscles, frames.coordinates,
                            frames.moment_arms(), active, passive, frames.actuator_velocity,
                            low, high)


@dataclass(frozen=True)
class MujocoActuator:
    """A non-muscle actuator as an unknown: its control bounds (the
    force per control and the known force are per frame, see with_motors)."""

    name: str
    min_control: float = -math.inf
    max_control: float = math.inf
    optimal_force: float = math.nan


def motor_capacities(model, frames: MujocoFrames):
    """The other actuators' unknowns: (actuators, force per control (F, A),
    known force (F, A), moment arms (F, A, C) per unit force) from MuJoCo's
    gainprm/biasprm at each frame's actuator length and speed. An actuator
    whose force is not linear in its control that way is refused."""
    mujoco = import_mujoco(model.file, "static optimization of MJCF models needs")
    m = model.length_engine.mj_model
    ids = frames.motor_actuators
    count = frames.time.size
    gain = np.empty((count, ids.size))
    bias = np.zeros((count, ids.size))
    actuators = []
    fixed, affine = int(mujoco.mjtGain.mjGAIN_FIXED), int(mujoco.mjtGain.mjGAIN_AFFINE)
    no_bias, affine_bias = int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE)
    dynamics = {int(mujoco.mjtDyn.mjDYN_NONE): "none", int(mujoco.mjtDyn.mjDYN_INTEGRATOR):
                "integrator", int(mujoco.mjtDyn.mjDYN_FILTER): "filter",
                int(mujoco.mjtDyn.mjDYN_FILTEREXACT): "filter"}
    for k, (i, name) in enumerate(zip(ids, frames.motors)):
        gaintype, biastype = int(m.actuator_gaintype[i]), int(m.actuator_biastype[i])
        dyntype = dynamics.get(int(m.actuator_dyntype[i]))
        if gaintype not in (fixed, affine) or biastype not in (no_bias, affine_bias) or \
                dyntype is None:
            raise UserError(f"{model.file}: actuator {name!r} is neither a muscle nor an "
                            f"actuator whose force is linear in its control (gain fixed or "
                            f"affine, bias none or affine, dynamics none, filter or "
                            f"integrator): static optimization cannot share moments with it")
        length, speed = frames.motor_length[:, k], frames.motor_velocity[:, k]
        g, b = m.actuator_gainprm[i], m.actuator_biasprm[i]
        gain[:, k] = g[0] if gaintype == fixed else g[0] + g[1] * length + g[2] * speed
        if biastype == affine_bias:
            bias[:, k] = b[0] + b[1] * length + b[2] * speed
        low, high = -math.inf, math.inf
        limits = []
        if dyntype != "integrator" and m.actuator_ctrllimited[i]:
            limits.append(m.actuator_ctrlrange[i])
        if dyntype != "none" and m.actuator_actlimited[i]:
            limits.append(m.actuator_actrange[i])
        if m.actuator_forcelimited[i]:
            if gaintype != fixed or biastype != no_bias or g[0] == 0:
                raise UserError(f"{model.file}: actuator {name!r}: a forcerange with a gain "
                                f"or bias that depends on the state is not supported")
            limits.append(sorted(np.asarray(m.actuator_forcerange[i], float) / g[0]))
        for lower, upper in limits:
            low, high = max(low, float(lower)), min(high, float(upper))
        if low > high:
            raise ModelError(f"actuator {name!r}: its ranges leave no control", model.file)
        actuators.append(MujocoActuator(name, low, high))
    arms = np.einsum("fak,fkc->fac", frames.motor_moment, frames.coupling)
    return tuple(actuators), gain, bias, arms


def _with_motors(model, capacities: MuscleCapacities, frames: MujocoFrames):
    """The capacities with the other actuators as unknowns (after the muscles)."""
    from muscleopt.forces.actuators import with_actuators

    if not frames.motors:
        return capacities
    actuators, gain, bias, arms = motor_capacities(model, frames)
    return with_actuators(capacities, actuators, arms, force_per_control=gain,
                          known_force=bias)


def _with_reserves(capacities: MuscleCapacities, reserves: float):
    from muscleopt.forces.actuators import reserve_actuators, with_actuators

    if not reserves > 0 or not np.isfinite(reserves):
        raise UserError(f"--reserves {reserves:g}: the optimal force must be positive")
    actuators = reserve_actuators(capacities.coordinates, reserves)
    count = len(actuators)
    arms = np.broadcast_to(np.eye(count), (capacities.time.size, count, count))
    return with_actuators(capacities, actuators, arms), tuple(a.name for a in actuators)


def static_optimization(model, motion: Motion, criterion: str | None = None,
                        exponent: float = 2.0, reserves: float | None = None,
                        cutoff: float = -1.0, start: float = -math.inf,
                        end: float = math.inf) -> MujocoStaticOptimization:
    """Activations and forces of an MJCF ``model``'s muscles over
    ``motion`` (see the module notes). ``criterion``: "activation" for an
    exponent of 1 (the LP), else "activation-squared" with ``exponent``,
    unless given; ``reserves``: optimal force of a reserve on every balanced
    joint; ``cutoff``: low-pass filter of the coordinates (Hz, negative:
    none); ``start``/``end``: the time window."""
    if not math.isfinite(exponent) or exponent <= 0:
        raise UserError(f"--exponent {exponent:g}: must be a positive number")
    if criterion is None:
        criterion = "activation" if exponent == 1.0 else "activation-squared"
    if criterion not in CRITERIA:
        raise UserError(f"criterion {criterion!r}: one of {', '.join(CRITERIA)}")
    if not model.muscles:
        raise UserError(f"{model.file}: no muscles to share the moments among")
    frames = mujoco_frames(model, motion, cutoff, start, end)
    capacities = _with_motors(model, muscle_capacities(model, frames), frames)
    reserve_names: tuple[str, ...] = ()
    if reserves is not None:
        capacities, reserve_names = _with_reserves(capacities, reserves)
    sharing = share_forces(capacities, frames.moments(), criterion, exponent, passive=True)
    if frames.motors or reserve_names:
        sharing = replace(sharing, actuators=frames.motors + reserve_names)
    warnings = []
    worst = float(frames.held_forces.max(initial=0.0))
    if worst > 0.0:
        warnings.append(f"{model.file}: the ball and free joints (and unlimited slides) are "
                        f"held at qpos0 and not balanced (their generalized forces reach "
                        f"{worst:.6g})")
    return MujocoStaticOptimization(sharing, frames, tuple(warnings))


def certificate(model, result: MujocoStaticOptimization) -> Certificate:
    """MuJoCo's own check of a result (see Certificate): per frame, the
    activations set as ``act`` (other actuators' act and every ctrl 0),
    mj_fwdPosition, mj_fwdVelocity and mj_fwdActuation give actuator_force
    and qfrc_actuator, and mj_inverse (constraints off) the generalized
    forces required."""
    mujoco = import_mujoco(model.file, "the certificate needs")
    frames, sharing = result.frames, result.sharing
    mj_model = model.length_engine.mj_model.__copy__()
    mj_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    data = mujoco.MjData(mj_model)
    columns = [sharing.muscles.index(m) for m in frames.muscles]
    reserves = [sharing.muscles.index(a) for a in sharing.actuators if a not in frames.motors]
    address = np.asarray(mj_model.actuator_actadr)[frames.actuators]
    # The other actuators' controls: ctrl, or act where they have activation dynamics.
    motor_columns = [sharing.muscles.index(m) for m in frames.motors]
    motor_address = np.asarray(mj_model.actuator_actadr)[frames.motor_actuators]
    by_ctrl = motor_address < 0
    count = frames.time.size
    force_residual = np.empty(count)
    moment_residual = np.empty(count)
    for f in range(count):
        data.qpos[:], data.qvel[:], data.qacc[:] = (frames.qpos[f], frames.qvel[f],
                                                    frames.qacc[f])
        data.ctrl[:] = 0.0
        data.act[:] = 0.0
        data.act[address] = sharing.activations[f, columns]
        controls = sharing.activations[f, motor_columns]
        data.ctrl[frames.motor_actuators[by_ctrl]] = controls[by_ctrl]
        data.act[motor_address[~by_ctrl]] = controls[~by_ctrl]
        mujoco.mj_fwdPosition(mj_model, data)
        mujoco.mj_fwdVelocity(mj_model, data)
        mujoco.mj_fwdActuation(mj_model, data)
        force_residual[f] = max(
            np.abs(-data.actuator_force[frames.actuators]
                   - sharing.forces[f, columns]).max(initial=0.0),
            np.abs(data.actuator_force[frames.motor_actuators]
                   - sharing.forces[f, motor_columns]).max(initial=0.0))
        produced = frames.coupling[f].T @ data.qfrc_actuator
        if reserves:  # reserve k acts on balanced joint k with an arm of 1
            produced = produced + sharing.forces[f, reserves]
        data.qacc[:] = frames.qacc[f]
        mujoco.mj_inverse(mj_model, data)
        required = frames.coupling[f].T @ data.qfrc_inverse
        moment_residual[f] = np.abs(produced - required).max(initial=0.0)
    return Certificate(force_residual, moment_residual)
