"""Parameters carried from OpenSim to MuJoCo (issue 22): MyoLeg from Rajagopal2016.

Per muscle, the RMSE of MuJoCo's own normalized muscle length against OpenSim 4.6's
normalized fiber length at full activation, at random poses inside the reference's
ranges, for
  (a) MyoLeg as shipped (myo-sim),
  (b) MyoLeg after `muscleopt scale Rajagopal2016.osim myolegs.xml` (N=10, the CLI),
  (c) the floor: the least RMSE any (L0, LT) reaches at those poses. MuJoCo's muscle is
      rigid and unpennate, l~ = range0 + (l - lengthrange0)/L0 = (l - LT)/L0 = a l + b,
      so the floor is the linear least squares of OpenSim's l~m on [l, 1].
Both sides are computed by the simulators themselves:
  * OpenSim (in a subprocess: its <defaults> are process-wide): coordinates set, couplers
    assembled, every muscle's activation 1, Model.equilibrateMuscles, then
    Muscle.getNormalizedFiberLength;
  * MuJoCo: qpos set, dependent joints posed through the model's joint equalities
    (scale_mjcf.coupled_qpos), mj_kinematics/mj_comPos/mj_tendon/mj_transmission, then
    MuJoCo's normalized length as mju_muscleGain (engine_util_misc.c) computes it from the
    compiled actuator_lengthrange and gainprm:
        L0 = (lr1 - lr0) / max(mjMINVAL, range1 - range0)
        l~ = range0 + (actuator_length - lr0) / max(mjMINVAL, L0).
Poses: the independent, unlocked coordinates the two models share (hips, knees, ankles),
uniform in Rajagopal's ranges (seeded); the others at their defaults. Poses where
OpenSim's l~m is not above the method's minimum (max(0.5, sin(alpha_o)/sin(acos 0.1))) or
not finite are left out, for every column alike.

Goal: >= 95 % of muscles within 0.01 of the floor, median <= 0.015, scale in < 15 s.

    python benchmarks/bench_transfer.py [--poses 300] [--n-eval 10] [--keep DIR] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
import scale_mjcf  # noqa: E402  (the MJCF model generator, in tools/)

HERE = Path(__file__).resolve().parent
SHARED = HERE.parent.parent / "shared" / "models"
RAJAGOPAL = SHARED / "opensim-models" / "Rajagopal2016.osim"
MINIMUM_VALUE = 1e-15  # mjMINVAL
GOAL_SECONDS = 15.0
GOAL_MEDIAN = 0.015
GOAL_NEAR_FLOOR = 0.01
GOAL_FRACTION = 0.95


def random_poses(reference, coordinates, count, seed=22):
    """{coordinate: (count,)} uniform in the reference model's ranges."""
    rng = np.random.default_rng(seed)
    return {name: rng.uniform(*reference.coordinates[name].range, size=count)
            for name in coordinates}


def shared_coordinates(reference, mj_model) -> list[str]:
    """Independent, unlocked coordinates of the reference that are joints of the MJCF model."""
    import mujoco

    joints = {mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(mj_model.njnt)}
    dependents = {c.dependent for c in reference.couplers}
    return [name for name, c in reference.coordinates.items()
            if not c.locked and name not in dependents and name in joints]


def opensim_fiber_lengths(model_path, poses, muscles, timeout=600.0):
    """OpenSim 4.6's normalized fiber length at activation 1 at each pose, in a
    subprocess: {muscle: (count,)}."""
    with tempfile.TemporaryDirectory() as folder:
        given, out = Path(folder) / "poses.npz", Path(folder) / "fibers.npz"
        np.savez(given, **poses)
        (Path(folder) / "muscles.json").write_text(json.dumps(list(muscles)))
        subprocess.run([sys.executable, __file__, "--opensim-worker", str(model_path), folder],
                       check=True, timeout=timeout)
        with np.load(out) as data:
            return {name: data[name] for name in muscles}


def _opensim_worker(model_path: str, folder: str) -> int:
    import opensim

    opensim.Logger.setLevelString("error")
    folder = Path(folder)
    muscles = json.loads((folder / "muscles.json").read_text())
    with np.load(folder / "poses.npz") as data:
        poses = {name: data[name] for name in data.files}
    model = opensim.Model(model_path)
    state = model.initSystem()
    coordinate_set, muscle_set = model.getCoordinateSet(), model.getMuscles()
    count = len(next(iter(poses.values())))
    out = {name: np.empty(count) for name in muscles}
    for i in range(count):
        for name, values in poses.items():
            coordinate_set.get(name).setValue(state, float(values[i]), False)
        if model.getConstraintSet().getSize() > 0:
            model.assemble(state)
        for name in muscles:
            muscle_set.get(name).setActivation(state, 1.0)
        model.equilibrateMuscles(state)
        model.realizeVelocity(state)
        for name in muscles:
            out[name][i] = muscle_set.get(name).getNormalizedFiberLength(state)
    np.savez(folder / "fibers.npz", **out)
    return 0


def mujoco_lengths(xml_path, poses, muscles):
    """MuJoCo's actuator_length and normalized length (mju_muscleGain's L) at each
    pose: ({muscle: (count,)}, {muscle: (count,)})."""
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(xml_path))
    count = len(next(iter(poses.values())))
    qpos = np.tile(model.qpos0, (count, 1))
    for name, values in poses.items():
        joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        qpos[:, model.jnt_qposadr[joint]] = values
    lengths = scale_mjcf.actuator_lengths(model, scale_mjcf.coupled_qpos(model, qpos))
    actuator_length, normalized = {}, {}
    for name in muscles:
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        low, high = model.actuator_lengthrange[a]
        range0, range1 = model.actuator_gainprm[a, 0], model.actuator_gainprm[a, 1]
        optimal = (high - low) / max(MINIMUM_VALUE, range1 - range0)
        actuator_length[name] = lengths[:, a]
        normalized[name] = range0 + (lengths[:, a] - low) / max(MINIMUM_VALUE, optimal)
    return actuator_length, normalized


def floor_rmse(reference_fiber, actuator_length) -> float:
    matrix = np.column_stack([actuator_length, np.ones_like(actuator_length)])
    solution, *_ = np.linalg.lstsq(matrix, reference_fiber, rcond=None)
    return float(np.sqrt(np.mean((matrix @ solution - reference_fiber) ** 2)))


def rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def compare(reference_path, models, poses, muscles):
    """{model name: {muscle: RMSE}} and {"floor": {muscle: RMSE}} (floors on the first
    model's geometry, which the others share), and the poses used per muscle."""
    from muscleopt.io.models import read_model
    from muscleopt.mapping.sampling import minimum_normalized_fiber_length

    reference = read_model(reference_path)
    fibers = opensim_fiber_lengths(reference_path, poses, muscles)
    results, used = {"floor": {}}, {}
    for label, path in models.items():
        lengths, normalized = mujoco_lengths(path, poses, muscles)
        results[label] = {}
        for name in muscles:
            lowest = minimum_normalized_fiber_length(reference.muscles[name].pennation_angle_at_optimal)
            keep = np.isfinite(fibers[name]) & (fibers[name] > lowest)
            used[name] = int(np.count_nonzero(keep))
            results[label][name] = rmse(fibers[name][keep], normalized[name][keep])
            if label == next(iter(models)):
                results["floor"][name] = floor_rmse(fibers[name][keep], lengths[name][keep])
    return results, used


def run_scale(reference, target, output, n_eval):
    """`muscleopt scale` in a process: (CPU seconds of the process, wall seconds)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    subprocess.run([sys.executable, "-m", "muscleopt", "-q", "scale", str(reference), str(target),
                    "-o", str(output), "--n-eval", str(n_eval), "--force", "--no-cache",
                    "--report", str(output.with_suffix(".csv"))], check=True,
                   env={**os.environ, "PYTHONPATH": str(HERE.parent)})
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall


def summary(values, floors) -> dict:
    names = list(values)
    errors = np.array([values[n] for n in names])
    near = np.array([values[n] - floors[n] <= GOAL_NEAR_FLOOR for n in names])
    return {"median": float(np.median(errors)), "worst": float(np.max(errors)),
            "worst_muscle": names[int(np.argmax(errors))], "near_floor": int(near.sum()),
            "muscles": len(names)}


def main(argv=None) -> int:
    if argv is None and len(sys.argv) == 4 and sys.argv[1] == "--opensim-worker":
        return _opensim_worker(sys.argv[2], sys.argv[3])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=300)
    parser.add_argument("--n-eval", type=int, default=10)
    parser.add_argument("--keep", type=Path, help="folder for the target and output")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    import mujoco
    from muscleopt.io.models import read_model

    folder = args.keep or Path(tempfile.mkdtemp(prefix="bench_transfer_"))
    folder.mkdir(parents=True, exist_ok=True)
    shipped = scale_mjcf.write_myosuite_top_level("myolegs", folder)
    output = folder / "myolegs_opt.xml"
    cpu, wall = run_scale(RAJAGOPAL, shipped, output, args.n_eval)
    print(f"muscleopt scale Rajagopal2016 -> MyoLeg, N={args.n_eval}: {cpu:.2f} CPU s, "
          f"{wall:.2f} s wall (goal < {GOAL_SECONDS:g} s); load average {os.getloadavg()[0]:.1f}")
    reference = read_model(RAJAGOPAL)
    mj_model = mujoco.MjModel.from_xml_path(str(shipped))
    muscles = [mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
               for a in scale_mjcf.muscle_actuators(mj_model)]
    muscles = [m for m in muscles if m in reference.muscles]
    poses = random_poses(reference, shared_coordinates(reference, mj_model), args.poses)
    started = time.process_time()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    results, used = compare(RAJAGOPAL, {"shipped": shipped, "output": output}, poses, muscles)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    opensim_cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    print(f"{len(muscles)} muscles, {args.poses} poses over {', '.join(poses)} "
          f"(poses used per muscle {min(used.values())}-{max(used.values())}); comparison "
          f"{time.process_time() - started:.1f} CPU s here (MuJoCo, floors), OpenSim's "
          f"subprocess {opensim_cpu:.1f} CPU s")
    table = {label: summary(results[label], results["floor"]) for label in results}
    print("| model | median RMSE | worst | muscles within 0.01 of the floor |")
    print("|---|---|---|---|")
    for label, text in (("shipped", "MyoLeg as shipped"), ("output", "after `muscleopt scale`"),
                        ("floor", "floor (least squares at those poses)")):
        row = table[label]
        print(f"| {text} | {row['median']:.4f} | {row['worst']:.3f} ({row['worst_muscle']}) | "
              f"{row['near_floor']} / {row['muscles']} |")
    out = table["output"]
    met = (out["near_floor"] >= GOAL_FRACTION * out["muscles"] and out["median"] <= GOAL_MEDIAN
           and cpu < GOAL_SECONDS)
    print(f"goal (>= 95 % within 0.01 of the floor, median <= 0.015, < 15 s): "
          f"{'met' if met else 'NOT met'}")
    if args.json:
        print(json.dumps({"cpu_seconds": cpu, "wall_seconds": wall, "summary": table,
                          "per_muscle": results}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
