"""Speed of `muscleopt forces` against OpenSim's AnalyzeTool static
optimization on the same job, in the same run (issue 13).

Cases:

* arm26: OpenSim's own static optimization test (the shared
  opensim-static-optimization folder): 61 frames, 6 muscles, 2 coordinates.
* gait: OpenSim's Gait10dof18musc walking trial over the whole trial
  (subject01_walk_IK.mot, 151 frames at 60 Hz, 0-2.5 s), the scaled
  subject01 model (18 muscles), the ground reaction forces on both calcanei
  and the pipeline's residual and reserve actuators; coordinates low-passed
  at 6 Hz, activation exponent 2. The benchmark writes the AnalyzeTool setup
  itself (into a temporary folder, absolute paths) and hands the very same
  file to both programs.
* myolegs: MyoSuite's MyoLeg (myo-sim's files under tools/scale_mjcf.py's
  top level: 80 muscles, 14 knee couplers) over a synthetic motion of
  ``--myolegs-frames`` (default 201) frames at 100 Hz, every independent joint
  a sine of 5 % of its range; in this process, muscleopt only (OpenSim cannot
  read MJCF): CPU time of reading the model and of the static optimization
  (ms per frame), and MuJoCo's certificate (muscleopt.forces.mujoco.certificate:
  the activations set as act) — the worst |actuator force - predicted| and
  |generalized force - inverse dynamics| about the independent joints.
* cohort: ``--cohort`` (default 10) trials of the gait case, each its own
  setup and outputs, in one process per program: ``muscleopt forces`` with
  one ``--setup`` per trial, and OpenSim's AnalyzeTool run on each setup in
  turn in one Python process (as a lab's script loops over its trials).

Each program runs in its own process, end to end as a user runs it (the
interpreter, the imports, reading, inverse dynamics, the optimization,
writing the two .sto files): wall time, and CPU time (user + system of the
child) which is the comparable number on a shared machine. Inside that
process the work after the imports is timed too ("work"). The best of
``--repeat`` runs is shown. The muscles' activations and forces of the two
programs are compared on the frames both wrote, and so is the objective
sum |x|^p over every column (muscles and actuators): the arm26 and gait
cases run at each ``--exponent`` (default 2 and 1), so that the LP and the
QP are both measured against OpenSim's answer.

The gait files come from OpenSim's models repository
(github.com/opensim-org/opensim-models). Populate a folder with them once:

    G=opensim-models/.git   # a clone; or the bare mirror of that repository
    P=HEAD:Pipelines/Gait10dof18musc
    mkdir gait && for f in OutputReference/IK/subject01_walk_IK.mot \\
        ExperimentalData/subject01_walk_grf.mot ExperimentalData/subject01_walk_grf.xml \\
        gait10dof_Reserve_Actuators.xml; do git --git-dir=$G show $P/$f > gait/${f##*/}; done

Run:

    .venv/bin/python benchmarks/bench_forces.py [--gait-folder gait] [--repeat 3]
        [--case arm26 --case gait] [--no-opensim] [--gait-model MODEL.osim]
        [--no-external-loads] [--no-actuators] [--keep DIR] [--exponent 2 --exponent 1]
        [--case myolegs --myolegs-frames 201]

Floor: muscleopt >= 10x faster than OpenSim end to end.
Units: seconds (ms per frame), activations unitless, forces N.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SHARED = Path(os.environ.get("MUSCLEOPT_SHARED_MODELS",
                             Path(__file__).resolve().parents[2] / "shared" / "models"))
ARM26_SETUP = SHARED / "opensim-static-optimization" / "arm26_Setup_StaticOptimization.xml"
GAIT_MODEL = SHARED / "opensim-models" / "gait10dof18musc_subject01.osim"
GAIT_FILES = {"coordinates": "subject01_walk_IK.mot", "loads": "subject01_walk_grf.xml",
              "load data": "subject01_walk_grf.mot", "actuators": "gait10dof_Reserve_Actuators.xml"}
FLOOR = 10.0

GAIT_SETUP = """<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="40000">
  <AnalyzeTool name="{name}">
    <model_file>{model}</model_file>
    <replace_force_set>false</replace_force_set>
    <force_set_files>{actuators}</force_set_files>
    <results_directory>.</results_directory>
    <initial_time>{start}</initial_time>
    <final_time>{end}</final_time>
    <AnalysisSet name="Analyses">
      <objects>
        <StaticOptimization name="StaticOptimization">
          <on>true</on>
          <start_time>{start}</start_time>
          <end_time>{end}</end_time>
          <step_interval>1</step_interval>
          <in_degrees>true</in_degrees>
          <use_model_force_set>true</use_model_force_set>
          <activation_exponent>{exponent}</activation_exponent>
          <use_muscle_physiology>true</use_muscle_physiology>
        </StaticOptimization>
      </objects>
      <groups/>
    </AnalysisSet>
    <external_loads_file>{loads}</external_loads_file>
    <coordinates_file>{coordinates}</coordinates_file>
    <lowpass_cutoff_frequency_for_coordinates>6</lowpass_cutoff_frequency_for_coordinates>
  </AnalyzeTool>
</OpenSimDocument>
"""


def _motion_window(path: Path) -> tuple[float, float]:
    """First and last time of a .mot/.sto file (the whole trial)."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader") + 2
    rows = [line for line in lines[start:] if line.strip()]
    return float(rows[0].split()[0]), float(rows[-1].split()[0])


def gait_setup(folder: Path, model: Path, work: Path, loads: bool, actuators: bool,
               exponent: float = 2.0) -> Path:
    missing = [name for name in GAIT_FILES.values() if not (folder / name).is_file()]
    if missing:
        sys.exit(f"{folder}: missing {', '.join(missing)} (see the recipe in this file's "
                 "docstring)")
    start, end = _motion_window(folder / GAIT_FILES["coordinates"])
    path = work / f"subject01_walk_p{exponent:g}_Setup_StaticOptimization.xml"
    path.write_text(GAIT_SETUP.format(
        name="subject01_walk", model=model.resolve(), start=repr(start), end=repr(end),
        exponent=f"{exponent:g}",
        coordinates=(folder / GAIT_FILES["coordinates"]).resolve(),
        loads=(folder / GAIT_FILES["loads"]).resolve() if loads else "",
        actuators=(folder / GAIT_FILES["actuators"]).resolve() if actuators else ""))
    return path


# -- the timed processes ---------------------------------------------------------------

def inner_muscleopt(setups: list[str], results: str) -> dict:
    """In the child: the whole command's work after the imports, timed."""
    started, cpu = time.perf_counter(), time.process_time()
    from muscleopt.cli import entry  # first, as the command: it sets BLAS threads before numpy

    import muscleopt.forces.setup  # noqa: F401  (what the command imports when it runs)
    import muscleopt.forces.sharing  # noqa: F401
    import muscleopt.io.files  # noqa: F401
    import muscleopt.kinematics.dynamics  # noqa: F401

    imported, imported_cpu = time.perf_counter(), time.process_time()
    given = [argument for setup in setups for argument in ("--setup", setup)]
    code = entry(["-q", "forces", *given, "--results-dir", results, "--force"])
    return {"code": code, "import_wall": imported - started, "import_cpu": imported_cpu - cpu,
            "work_wall": time.perf_counter() - imported,
            "work_cpu": time.process_time() - imported_cpu}


def inner_opensim(setups: list[str], results: str) -> dict:
    started, cpu = time.perf_counter(), time.process_time()
    import opensim

    opensim.Logger.setLevelString("error")
    imported, imported_cpu = time.perf_counter(), time.process_time()
    ok = True
    for setup in setups:
        tool = opensim.AnalyzeTool(setup)
        tool.setResultsDir(results)
        ok = tool.run() and ok
    return {"code": 0 if ok else 1, "import_wall": imported - started,
            "import_cpu": imported_cpu - cpu, "work_wall": time.perf_counter() - imported,
            "work_cpu": time.process_time() - imported_cpu}


def timed_child(which: str, setups: list[Path], results: Path) -> dict:
    """Run one program in a child process: wall and CPU seen from outside,
    the child's own import/work split, and its last stderr line. The child
    may cache bytecode, as an installed package has it (a machine that sets
    PYTHONDONTWRITEBYTECODE would recompile every changed module at start)."""
    results.mkdir(parents=True, exist_ok=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    environment = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    done = subprocess.run([sys.executable, __file__, f"--inner-{which}", str(results),
                           *map(str, setups)], capture_output=True, text=True, env=environment)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    lines = done.stdout.strip().splitlines()
    try:
        inner = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        inner = {"code": done.returncode}
    errors = [line for line in done.stderr.splitlines() if line.strip()]
    return {**inner, "wall": wall, "cpu": cpu, "returncode": done.returncode,
            "message": errors[-1] if errors else ""}


def best(runs: list[dict]) -> dict:
    """The run with the least CPU time (the others were slowed by the machine)."""
    return min(runs, key=lambda r: r["cpu"])


def frames_of(results: Path, name: str) -> int:
    path = results / f"{name}_StaticOptimization_activation.sto"
    if not path.is_file():
        return 0
    header = path.read_text().split("endheader", 1)[0]
    return next(int(line.split("=")[1]) for line in header.splitlines() if line.startswith("nRows"))


def model_muscles(setup: Path) -> set[str]:
    from muscleopt.io import read_osim
    from muscleopt.io.xml import parse_xml

    tool = parse_xml(setup).getroot().find("AnalyzeTool")
    return set(read_osim(setup.parent / tool.findtext("model_file").strip()).muscles)


def differences(ours: Path, theirs: Path, name: str, muscles: set[str]) -> dict | None:
    """Largest |activation| and |force| differences over the muscles and
    frames both wrote (columns matched by name, frames by time)."""
    import numpy as np

    from muscleopt.io.motion import read_motion

    result = {}
    for kind in ("activation", "force"):
        files = [folder / f"{name}_StaticOptimization_{kind}.sto" for folder in (ours, theirs)]
        if not all(f.is_file() for f in files):
            return None
        a, b = (read_motion(f) for f in files)
        common = [c for c in a.labels if c in b.labels and c in muscles]
        rows = [int(np.argmin(np.abs(b.time - t))) for t in a.time]
        close = np.abs(b.time[rows] - a.time) < 1e-6
        if not common or not close.any():
            return None
        first = np.column_stack([a.column(c) for c in common])[close]
        second = np.column_stack([b.column(c) for c in common])[rows][close]
        result[kind] = float(np.abs(first - second).max())
        result["compared"] = (len(common), int(close.sum()))
    return result


def objectives(ours: Path, theirs: Path, name: str, exponent: float) -> dict | None:
    """sum |x|^p over every column (muscles and actuators) of both activation
    files, on the frames both wrote: the largest excess of ours over
    OpenSim's, and the frames where ours is above it by more than 1e-6."""
    import numpy as np

    from muscleopt.io.motion import read_motion

    files = [folder / f"{name}_StaticOptimization_activation.sto" for folder in (ours, theirs)]
    if not all(f.is_file() for f in files):
        return None
    a, b = (read_motion(f) for f in files)
    if a.labels != b.labels:
        return None
    rows = [int(np.argmin(np.abs(b.time - t))) for t in a.time]
    close = np.abs(b.time[rows] - a.time) < 1e-6
    first = np.sum(np.abs(a.values[close]) ** exponent, axis=1)
    second = np.sum(np.abs(b.values[rows][close]) ** exponent, axis=1)
    excess = first - second
    return {"exponent": exponent, "max_excess": float(excess.max()),
            "min_excess": float(excess.min()), "above": int((excess > 1e-6).sum()),
            "frames": int(close.sum()), "objective": float(first.max())}


# -- the table ------------------------------------------------------------------------

def run_case(case: str, setups: list[Path], name: str, work: Path, repeat: int, opensim: bool,
             keep: Path | None, exponent: float = 2.0) -> dict:
    """``name``: the first setup's trial name (its outputs are compared)."""
    outputs = keep if keep is not None else work
    ours = [timed_child("muscleopt", setups, outputs / case / "muscleopt")
            for _ in range(repeat)]
    theirs = []
    if opensim:
        theirs = [timed_child("opensim", setups, outputs / case / "opensim")
                  for _ in range(repeat)]
    frames = (frames_of(outputs / case / "muscleopt", name)
              or frames_of(outputs / case / "opensim", name))
    row = {"case": case, "muscleopt": best(ours), "opensim": best(theirs) if theirs else None,
           "frames": frames * len(setups), "trials": len(setups)}
    if row["opensim"] is not None and row["muscleopt"]["code"] == 0:
        row["differences"] = differences(outputs / case / "muscleopt", outputs / case / "opensim",
                                         name, model_muscles(setups[0]))
        row["objectives"] = objectives(outputs / case / "muscleopt", outputs / case / "opensim",
                                       name, exponent)
    return row


def cohort_setups(setup: Path, count: int, work: Path) -> list[Path]:
    """``count`` copies of a setup, trials named <name>_1 ... <name>_count."""
    text = setup.read_text()
    name = 'name="subject01_walk"'
    assert name in text
    paths = []
    for trial in range(1, count + 1):
        path = work / f"subject01_walk_{trial}_Setup_StaticOptimization.xml"
        path.write_text(text.replace(name, f'name="subject01_walk_{trial}"', 1))
        paths.append(path)
    return paths


def print_table(rows: list[dict]) -> None:
    print(f"{'case':<9} {'program':<10} {'frames':>6} {'wall [s]':>9} {'CPU [s]':>8} "
          f"{'imports':>8} {'work CPU':>9} {'ms/frame':>9} {'speed-up CPU':>13} {'work':>6}")
    for row in rows:
        frames = max(row["frames"], 1)
        ours, theirs = row["muscleopt"], row["opensim"]
        for program, r in (("muscleopt", ours), ("OpenSim", theirs)):
            if r is None:
                continue
            if r.get("code", r["returncode"]) != 0 or r["returncode"] != 0:
                print(f"{row['case']:<9} {program:<10} failed: {r['message']}")
                continue
            speed = work = ""
            if program == "muscleopt" and theirs is not None and theirs["returncode"] == 0:
                speed = f"{theirs['cpu'] / r['cpu']:.1f}x"
                work = f"{theirs['work_cpu'] / r['work_cpu']:.1f}x"
            print(f"{row['case']:<9} {program:<10} {row['frames']:>6} {r['wall']:>9.2f} "
                  f"{r['cpu']:>8.2f} {r['import_cpu']:>8.2f} {r['work_cpu']:>9.3f} "
                  f"{1000 * r['work_cpu'] / frames:>9.2f} {speed:>13} {work:>6}")
        found = row.get("differences")
        if found:
            muscles, frames = found["compared"]
            print(f"{'':<9} max |a - a_OpenSim| = {found['activation']:.1e}, "
                  f"max |F - F_OpenSim| = {found['force']:.2f} N ({muscles} "
                  f"muscles, {frames} frames)")
        objective = row.get("objectives")
        if objective:
            print(f"{'':<9} sum |x|^{objective['exponent']:g} (every column) minus OpenSim's: "
                  f"{objective['min_excess']:.2e} to {objective['max_excess']:.2e} (largest "
                  f"objective {objective['objective']:.4g}); above it by > 1e-6 at "
                  f"{objective['above']} of {objective['frames']} frames")
    print(f"floor: muscleopt >= {FLOOR:g}x faster than OpenSim end to end (CPU); 'work' excludes "
          "the interpreter and imports on both sides")


def myolegs_case(frames: int, repeat: int) -> dict:
    """The MyoLeg case (see the module notes): best CPU of ``repeat`` runs."""
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
    import scale_mjcf

    from muscleopt.forces.mujoco import balanced_coordinates, certificate, static_optimization
    from muscleopt.io.formats.mjcf import read_mjcf
    from muscleopt.model.motion import Motion

    with tempfile.TemporaryDirectory() as folder:
        path = scale_mjcf.write_myosuite_top_level("myolegs", folder)
        cpu = time.process_time()
        model = read_mjcf(path)
        read_cpu = time.process_time() - cpu
    names = balanced_coordinates(model)
    t = np.arange(frames) * 0.01
    columns = []
    for k, name in enumerate(names):
        low, high = model.coordinates[name].range
        middle = min(max(model.coordinates[name].default_value, low + 0.3 * (high - low)),
                     high - 0.3 * (high - low))
        columns.append(middle + 0.05 * (high - low) * np.sin(2 * np.pi * (0.5 + 0.05 * k) * t + k))
    motion = Motion("myolegs", t, names, np.column_stack(columns), False, {}, "synthetic")
    runs = []
    for _ in range(repeat):
        cpu = time.process_time()
        result = static_optimization(model, motion)
        runs.append(time.process_time() - cpu)
    check = certificate(model, result)
    return {"frames": frames, "muscles": len(model.muscles), "joints": len(names),
            "read_cpu": read_cpu, "cpu": min(runs),
            "infeasible": int(result.sharing.infeasible_frames.size),
            "force_residual": float(check.force_residual.max()),
            "moment_residual": float(check.moment_residual.max()),
            "largest_moment": float(np.abs(result.sharing.moments).max())}


def print_myolegs(row: dict) -> None:
    print(f"myolegs: {row['frames']} frames, {row['muscles']} muscles, {row['joints']} "
          f"independent joints; read {row['read_cpu']:.2f} s CPU; static optimization "
          f"{row['cpu']:.3f} s CPU = {1000 * row['cpu'] / row['frames']:.2f} ms/frame; "
          f"{row['infeasible']} infeasible")
    print(f"myolegs certificate (MuJoCo, act = the activations): max |force - predicted| = "
          f"{row['force_residual']:.1e} N, max |generalized force - inverse dynamics| = "
          f"{row['moment_residual']:.1e} N m (largest moment {row['largest_moment']:.1f} N m)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=("arm26", "gait", "cohort", "myolegs"),
                        action="append")
    parser.add_argument("--myolegs-frames", type=int, default=201,
                        help="frames of the MyoLeg motion (default 201)")
    parser.add_argument("--cohort", type=int, default=10,
                        help="trials in the cohort case (default 10)")
    parser.add_argument("--arm26-setup", type=Path, default=ARM26_SETUP)
    parser.add_argument("--gait-folder", type=Path, default=None,
                        help="folder with the Gait10dof18musc files (recipe in the docstring)")
    parser.add_argument("--gait-model", type=Path, default=GAIT_MODEL)
    parser.add_argument("--no-external-loads", action="store_true",
                        help="leave the ground reaction forces out of the gait setup")
    parser.add_argument("--no-actuators", action="store_true",
                        help="leave the residual and reserve actuators out of the gait setup")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--exponent", type=float, action="append",
                        help="activation exponents of the arm26 and gait cases (default 2 "
                             "and 1; the cohort runs 2 only); each reports sum |x|^p against "
                             "OpenSim's")
    parser.add_argument("--no-opensim", action="store_true")
    parser.add_argument("--keep", type=Path, default=None,
                        help="write both programs' outputs under this folder (kept)")
    parser.add_argument("--inner-muscleopt", nargs="+", help=argparse.SUPPRESS)
    parser.add_argument("--inner-opensim", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.inner_muscleopt:  # results folder, then the setups
        print(json.dumps(inner_muscleopt(args.inner_muscleopt[1:], args.inner_muscleopt[0])))
        return
    if args.inner_opensim:
        print(json.dumps(inner_opensim(args.inner_opensim[1:], args.inner_opensim[0])))
        return
    cases = args.case or (["arm26", "gait", "cohort"] if args.gait_folder else ["arm26"])
    if args.case is None:
        import importlib.util
        if importlib.util.find_spec("myo_sim") and importlib.util.find_spec("mujoco"):
            cases.append("myolegs")
    if "myolegs" in cases:
        print_myolegs(myolegs_case(args.myolegs_frames, args.repeat))
        cases = [case for case in cases if case != "myolegs"]
        if not cases:
            return
    opensim = not args.no_opensim
    if opensim:
        try:
            import opensim as _  # noqa: F401  (only to know it is there; it runs in a child)
        except ImportError:
            print("opensim is not installed: muscleopt only", file=sys.stderr)
            opensim = False
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        work = Path(folder)
        exponents = args.exponent or [2.0, 1.0]
        for case in cases:
            for exponent in (exponents if case != "cohort" else [2.0]):
                label = case if exponent == 2.0 else f"{case}-p{exponent:g}"
                if case == "arm26":
                    setup = args.arm26_setup
                    if not setup.is_file():
                        sys.exit(f"{setup}: not here (--arm26-setup)")
                    setups, name = [setup], "arm26"
                    if exponent != 2.0:
                        # The same setup with another exponent, beside it (its paths are
                        # relative to its folder), under another name.
                        text = setup.read_text()
                        text = re.sub(r"<activation_exponent>[^<]*<",
                                      f"<activation_exponent>{exponent:g}<", text)
                        name = f"arm26_bench_p{exponent:g}"
                        text = text.replace('<AnalyzeTool name="arm26">',
                                            f'<AnalyzeTool name="{name}">')
                        copy = work / f"{name}_Setup_StaticOptimization.xml"
                        copy.write_text(text.replace(
                            "../opensim-models/", str(setup.parent.parent / "opensim-models") + "/")
                            .replace("arm26_InverseKinematics.mot",
                                     str(setup.parent / "arm26_InverseKinematics.mot")))
                        setups = [copy]
                else:
                    if args.gait_folder is None:
                        sys.exit(f"the {case} case needs --gait-folder (recipe in the docstring)")
                    setups = [gait_setup(args.gait_folder, args.gait_model, work,
                                         not args.no_external_loads, not args.no_actuators,
                                         exponent)]
                    name = "subject01_walk"
                    if case == "cohort":
                        setups = cohort_setups(setups[0], args.cohort, work)
                        name = "subject01_walk_1"
                rows.append(run_case(label, setups, name, work, args.repeat, opensim, args.keep,
                                     exponent))
                print(f"{label}: done", file=sys.stderr, flush=True)
    print_table(rows)


if __name__ == "__main__":
    main()
