"""Mutation testing: break one behaviour at a time on purpose and check that a
fast test subset goes red.

Each mutation names a file of the package, an exact source snippet (it must
occur exactly once) and its replacement. The package, tests and sample models
are copied once into a temporary folder; each mutation is applied to that copy
(never to the working tree), the chosen tests run there with PYTHONPATH
pointing at the copy and a timeout, and the file is restored. A mutation is
*killed* when the tests fail, *survived* when they pass; a snippet that is no
longer in the source is reported as *stale* (update the list).

    .venv/bin/python benchmarks/mutate.py                # all, ../shared hidden
    .venv/bin/python benchmarks/mutate.py --with-shared  # let the tests see ../shared
    .venv/bin/python benchmarks/mutate.py --only fiber_range_ignored,activation_ignored
    .venv/bin/python benchmarks/mutate.py --list

Exit status: 0 when every mutation is killed, 1 otherwise.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED_MODELS = Path(os.environ.get("MUSCLEOPT_SHARED_MODELS", REPO.parent / "shared" / "models"))
# Tests that need no ../shared and run in about half a minute together (some use
# OpenSim on the sample models).
FAST_TESTS = (
    "tests/test_fit.py",
    "tests/test_scale_sample_models.py",
    "tests/test_settings.py",
    "tests/test_skeleton.py",
    "tests/test_functions.py",
    "tests/test_wrapping_surfaces.py",
    "tests/test_urdf.py",
    "tests/test_urdf_cli.py",
    "tests/test_errors.py",
    "tests/test_mechanics_properties.py",
    "tests/test_sample_models.py",
    "tests/test_ordering.py",
    "tests/test_scale.py",  # without ../shared: only its sample-model tests run
    "tests/test_mjcf.py",  # its own small model; myo-sim's models when installed
    "tests/test_forces_plots.py",  # without ../shared: its synthetic results only
    # forces' hostile-input guards that run in process (the rest of the file runs the CLI
    # in ~50 subprocesses).
    "tests/test_hostile_forces.py::test_a_non_finite_result_is_never_written",
    "tests/test_hostile_forces.py::test_the_library_window_checks",
    "tests/test_hostile_forces.py::test_a_motion_at_the_row_limit_is_read",
    # The force-sharing objective and its thresholds on synthetic problems (issue 23, 28).
    "tests/test_forces_objective.py::test_frames_beyond_capacity_are_infeasible",
    "tests/test_forces_objective.py::test_feasible_frames_need_no_per_frame_solve",
    "tests/test_forces_objective.py::test_minimal_sum_is_not_minimal_signed_sum",
    "tests/test_forces_objective.py::test_certificate_sees_a_sub_optimal_answer",
    "tests/test_forces_objective.py::test_single_entry_point_takes_forces_and_moment_arms",
)


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str  # relative to the repository
    snippet: str  # exact source text, found exactly once
    replacement: str


MUTATIONS = (
    # The behaviours issue 14 found unguarded.
    Mutation("fiber_range_ignored", "muscleopt/mapping/sampling.py",
             "keep &= (fiber >= fiber_range[0]) & (fiber <= fiber_range[1])", "pass"),
    Mutation("activation_ignored", "muscleopt/mapping/sampling.py",
             "equilibrate(muscle, block, activation)", "equilibrate(muscle, block, 1.0)"),
    Mutation("range_warnings_removed", "muscleopt/mapping/scale.py",
             "if not np.allclose(ours, theirs, rtol=0, atol=1e-12):", "if False:"),
    Mutation("condition_number_constant", "muscleopt/mapping/fit.py",
             'condition = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")',
             "condition = 1.0"),
    Mutation("poses_without_target_length_kept", "muscleopt/mapping/scale.py",
             "used = used & np.isfinite(target_length)", "pass"),
    Mutation("model_bytes_without_new_values", "muscleopt/mapping/scale.py",
             "return write_parameters(self.target, self.parameters())",
             "return write_parameters(self.target, {})"),
    Mutation("optimized_model_keeps_old_values", "muscleopt/mapping/scale.py",
             "muscles[name] = replace(muscles[name], **values)",
             "muscles[name] = replace(muscles[name])"),
    Mutation("verbose_warnings_suppressed", "muscleopt/cli.py",
             "if obj.verbose:", "if False:"),
    Mutation("nnls_fallback_skipped", "muscleopt/mapping/fit.py",
             "    if np.min(solution) <= 0:\n        reason =",
             "    if False:\n        reason ="),
    # More of the mapping layer.
    Mutation("tendon_fraction_ignored", "muscleopt/mapping/fit.py",
             "fiber_part = target_length - tendon_fraction * target_length",
             "fiber_part = target_length"),
    Mutation("rmse_not_per_pose", "muscleopt/mapping/fit.py",
             "float(np.sqrt(sum_of_squares / residual.size))", "float(np.sqrt(sum_of_squares))"),
    Mutation("hardly_changes_remark_removed", "muscleopt/mapping/fit.py",
             "if np.ptp(reference_tendon_length) < 1e-4:", "if False:"),
    Mutation("pennation_limit_ignored", "muscleopt/mapping/sampling.py",
             "return max(MINIMUM_NORMALIZED_FIBER_LENGTH,", "return min(MINIMUM_NORMALIZED_FIBER_LENGTH,"),
    Mutation("min_increment_ignored", "muscleopt/mapping/design.py",
             "if min_increment and rotational:", "if False:"),
    Mutation("grid_without_end_point", "muscleopt/mapping/design.py",
             "return np.linspace(low, high, sample_count(low, high, n_eval, min_increment, rotational))",
             "return np.linspace(low, high, sample_count(low, high, n_eval, min_increment, rotational), "
             "endpoint=False)"),
    Mutation("type_warning_removed", "muscleopt/mapping/scale.py",
             "if target_muscle.type != muscle.type:", "if False:"),
    Mutation("no_positive_solution_optimized", "muscleopt/mapping/scale.py",
             "if fit.optimal_fiber_length <= 0 or fit.tendon_slack_length <= 0:", "if False:"),
    Mutation("glob_patterns_taken_literally", "muscleopt/mapping/selection.py",
             "fnmatch.fnmatchcase(name, pattern)", "name == pattern"),
    Mutation("length_change_check_too_coarse", "muscleopt/mapping/coordinates.py",
             "LENGTH_CHANGE_TOLERANCE = 1e-9", "LENGTH_CHANGE_TOLERANCE = 1e-2"),
    # Writers, report, mechanics, kinematics, paths.
    Mutation("written_values_rounded", "muscleopt/io/xml_edit.py",
             "return repr(float(value))", 'return f"{float(value):.6g}"'),
    Mutation("report_rmse_in_metres", "muscleopt/report.py",
             '"rmse_mm": 1000.0 * fit.rmse if fit else math.nan',
             '"rmse_mm": fit.rmse if fit else math.nan'),
    Mutation("normalized_tendon_length_wrong", "muscleopt/mechanics/equilibrium.py",
             "normalized_tendon_length=tendon_length / slack,",
             "normalized_tendon_length=tendon_length / mechanics.optimal_fiber_length,"),
    Mutation("coupler_not_applied", "muscleopt/kinematics/skeleton.py",
             "values[:, index[coupler.dependent]] = coupler.function(independent)",
             "values[:, index[coupler.dependent]] = independent"),
    Mutation("conditional_points_always_active", "muscleopt/paths/length.py",
             "active[:, k] = (value >= low - _CONDITIONAL_TOLERANCE) & (value <= high + _CONDITIONAL_TOLERANCE)",
             "active[:, k] = True"),
    Mutation("moving_point_not_clamped", "muscleopt/paths/length.py",
             "value = np.clip(coordinates[:, index[coordinate]], low, high)",
             "value = coordinates[:, index[coordinate]]"),
    Mutation("skipped_muscle_loses_its_fit", "muscleopt/mapping/scale.py",
             'reason=f"no positive solution ({fit.reason})", fit=fit,',
             'reason=f"no positive solution ({fit.reason})", fit=None,'),
    Mutation("report_values_rounded", "muscleopt/report.py",
             "def report_records(result) -> list[dict]:\n    return [{k: _plain(v) for k, v",
             "def report_records(result) -> list[dict]:\n    return [{k: round(v, 9) if "
             "isinstance(v, float) else _plain(v) for k, v"),
    Mutation("pennation_left_out_of_the_fit", "muscleopt/mapping/sampling.py",
             "fiber_on_tendon[start:stop] = fiber * np.cos(equilibrium.pennation_angle)",
             "fiber_on_tendon[start:stop] = fiber"),
    Mutation("unconverged_poses_kept", "muscleopt/mapping/sampling.py",
             "keep = converged & (fiber > lowest)", "keep = fiber > lowest"),
    Mutation("vanishing_coordinate_not_probed_again", "muscleopt/mapping/coordinates.py",
             "    if doubtful:\n", "    if False:\n"),
    Mutation("couplers_in_file_order", "muscleopt/model/description.py",
             "return tuple(dependents[name] for name in order)", "return tuple(couplers)"),
    Mutation("offset_frame_parent_offset_ignored", "muscleopt/io/osim.py",
             "frame = Frame(parent.body, parent.offset.compose(transform))",
             "frame = Frame(parent.body, transform)"),
    Mutation("pennation_angle_zero", "muscleopt/mechanics/pennation.py",
             "pennation = (np.arctan2(width, np.asarray(along_tendon, dtype=float)) if width > 0",
             "pennation = (0 * np.arctan2(width, np.asarray(along_tendon, dtype=float)) if width > 0"),
    Mutation("wrap_objects_ignored", "muscleopt/paths/length.py",
             "wraps = [(wrap, path_wrap) for wrap, path_wrap in wraps if wrap.active]", "wraps = []"),
    Mutation("urdf_not_written", "muscleopt/io/formats.py",
             "    return write_urdf_parameters(model, values)",
             "    return Path(model.file).read_bytes()"),
    Mutation("mjcf_coupler_reference_ignored", "muscleopt/io/mjcf.py",
             "difference = np.asarray(x, dtype=float) - self.independent_reference",
             "difference = np.asarray(x, dtype=float)"),
    Mutation("mjcf_joint_ref_ignored", "muscleopt/io/mjcf.py",
             "return np.asarray(x, dtype=float) - self.reference", "return np.asarray(x, dtype=float)"),
    Mutation("mjcf_tendon_not_computed", "muscleopt/io/mjcf.py",
             "            mujoco.mj_tendon(model, data)\n", ""),
    Mutation("mujoco_active_curve_off", "muscleopt/mechanics/mujoco_muscle.py",
             "a, b = 0.5 * (low + 1.0), 0.5 * (1.0 + high)",
             "a, b = 0.5 * (low + 1.01), 0.5 * (1.0 + high)"),
    Mutation("skip_reason_without_the_fiber_range", "muscleopt/mapping/scale.py",
             "kept_poses_rule(sample, fiber_range)", "kept_poses_rule(sample, None)"),
    Mutation("skip_reason_range_blamed_too",
             "muscleopt/mapping/sampling.py", "if np.any(above & ~within):",
             "if np.any(finite & ~within):"),
    Mutation("signed_tendon_ignored", "muscleopt/mapping/scale.py",
             "    signed = signed_tendon_length(muscle.type)", "    signed = False"),
    Mutation("mjcf_lengthrange_off", "muscleopt/io/mjcf_write.py",
             "format_value(tendon_length + high * optimal_length)}",
             "format_value(tendon_length + high * optimal_length * 1.0000001)}"),
    Mutation("attribute_inserted_after_white_space", "muscleopt/io/xml_edit.py",
             "    while end > span.start and data[end - 1] in _WHITESPACE:\n        end -= 1\n"
             "    return (end, end, b\" \"", "    return (end, end, b\" \""),
    Mutation("mjcf_meshes_required", "muscleopt/io/mjcf.py",
             "        if not _mesh_problem(str(error)):", "        if True:"),
    Mutation("mjcf_moment_arms_without_couplers", "muscleopt/paths/moment_arms.py",
             "musculotendon_lengths(skeleton, apply_couplers(skeleton, np.concatenate([plus, minus])),",
             "musculotendon_lengths(skeleton, np.concatenate([plus, minus]),"),
    Mutation("force_plot_lines_shifted", "muscleopt/forces/plots.py",
             "axes.plot(sharing.time, values[:, index[name]], gid=name",
             "axes.plot(sharing.time, values[:, index[name] - 1], gid=name"),
    Mutation("force_plot_groups_by_lever_only", "muscleopt/forces/plots.py",
             "weight = np.where(moment.max(axis=1, keepdims=True) > 0, moment, lever)",
             "weight = -lever"),
    Mutation("force_plot_infeasible_band_on_the_frame", "muscleopt/forces/plots.py",
             "return [(edges[s], edges[e]) for s, e in zip(starts, ends)]",
             "return [(time[s], time[e - 1]) for s, e in zip(starts, ends)]"),
    Mutation("force_missing_moment_round_off_shown", "muscleopt/forces/sharing.py",
             "> FEASIBILITY_TOLERANCE * scale)", "> 0 * scale)"),
    Mutation("forces_non_finite_result_written", "muscleopt/forces/storage.py",
             "    if not finite.all():\n", "    if False:\n"),
    Mutation("forces_window_outside_the_motion", "muscleopt/kinematics/motion.py",
             "    if start > last + WINDOW_MATCH or end < first - WINDOW_MATCH:", "    if False:"),
    Mutation("forces_window_not_clipped", "muscleopt/kinematics/motion.py",
             "    return max(start, first), min(end, last), warnings\n",
             "    return start, end, warnings\n"),
    # The objective sum |x|^p over every unknown and its certificate (issue 23).
    Mutation("force_feasibility_tolerance_loose", "muscleopt/forces/sharing.py",
             "FEASIBILITY_TOLERANCE = 1e-6", "FEASIBILITY_TOLERANCE = 1e-2"),
    Mutation("force_feasibility_absolute", "muscleopt/forces/sharing.py",
             "        scale = max(1.0, np.abs(tau).max(initial=0.0))", "        scale = 1.0"),
    Mutation("force_lp_minimizes_signed_sum", "muscleopt/forces/sharing.py",
             "    result = linprog(np.ones(2 * muscles * frames), A_eq=system,",
             "    result = linprog(np.tile(np.r_[np.ones(muscles), -np.ones(muscles)], frames), "
             "A_eq=system,"),
    Mutation("force_lp_no_negative_controls", "muscleopt/forces/sharing.py",
             "    upper = np.concatenate([np.maximum(high, 0.0), np.maximum(-low, 0.0)])\n"
             "    bounds = np.column_stack",
             "    upper = np.concatenate([np.maximum(high, 0.0), 0.0 * low])\n"
             "    bounds = np.column_stack"),
    Mutation("force_dual_bound_unclipped", "muscleopt/forces/sharing.py",
             "            x = np.clip(np.sign(c) * (np.abs(c) / exponent) ** (1.0 / (exponent - 1.0)),\n"
             "                        low, high)",
             "            x = np.sign(c) * (np.abs(c) / exponent) ** (1.0 / (exponent - 1.0))"),
    Mutation("force_exponent_nan_accepted", "muscleopt/forces/sharing.py",
             "    if not (math.isfinite(value) and value > 0):", "    if value <= 0:"),
    Mutation("motion_rows_unlimited", "muscleopt/io/limits.py",
             "    if rows > MAX_MOTION_ROWS:", "    if rows > 2 * MAX_MOTION_ROWS:"),
)


def _copy_tree(destination: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache", ".hypothesis")
    for folder in ("muscleopt", "tests", "sample_models"):
        shutil.copytree(REPO / folder, destination / folder, ignore=ignore)
    for name in ("pyproject.toml", "pytest.ini", "setup.cfg"):
        if (REPO / name).exists():
            shutil.copy2(REPO / name, destination / name)


def _run_tests(root: Path, tests, timeout: float, shared: bool) -> tuple[str, float, str]:
    """('passed' | 'failed' | 'timeout', seconds, last lines of output)."""
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE="1")
    # The copy's conftest would look for ../shared next to the copy: say where.
    env["MUSCLEOPT_SHARED_MODELS"] = str(SHARED_MODELS if shared else root / "no-shared-models")
    command = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests]
    started = time.perf_counter()
    try:
        done = subprocess.run(command, cwd=root, env=env, capture_output=True, text=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.perf_counter() - started, ""
    seconds = time.perf_counter() - started
    tail = "\n".join((done.stdout + done.stderr).strip().splitlines()[-3:])
    return ("passed" if done.returncode == 0 else "failed"), seconds, tail


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="comma-separated mutation names")
    parser.add_argument("--tests", nargs="*", default=list(FAST_TESTS),
                        help="test files to run (default: the fast subset)")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds per test run")
    parser.add_argument("--with-shared", action="store_true",
                        help="let the tests see ../shared/models (hidden by default)")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    args = parser.parse_args(argv)
    chosen = list(MUTATIONS)
    if args.only:
        wanted = set(args.only.split(","))
        unknown = wanted - {m.name for m in MUTATIONS}
        if unknown:
            parser.error(f"unknown mutations: {', '.join(sorted(unknown))}")
        chosen = [m for m in MUTATIONS if m.name in wanted]
    if args.list:
        for mutation in chosen:
            print(f"{mutation.name:<36} {mutation.file}")
        return 0

    with tempfile.TemporaryDirectory(prefix="muscleopt-mutate-") as folder:
        root = Path(folder)
        _copy_tree(root)
        status, seconds, tail = _run_tests(root, args.tests, args.timeout, args.with_shared)
        print(f"unmutated: {status} in {seconds:.1f} s", flush=True)
        if status != "passed":
            print(tail)
            print("the unmutated tests must pass first")
            return 1
        outcomes = {}
        for mutation in chosen:
            path = root / mutation.file
            original = path.read_text() if path.exists() else ""
            count = original.count(mutation.snippet)
            if count != 1:
                outcomes[mutation.name] = "stale"
                print(f"{mutation.name:<36} stale (snippet found {count} times in {mutation.file})",
                      flush=True)
                continue
            path.write_text(original.replace(mutation.snippet, mutation.replacement))
            try:
                status, seconds, tail = _run_tests(root, args.tests, args.timeout, args.with_shared)
            finally:
                path.write_text(original)
            outcome = {"failed": "killed", "passed": "survived", "timeout": "killed (timeout)"}[status]
            outcomes[mutation.name] = outcome
            print(f"{mutation.name:<36} {outcome:<17} {seconds:6.1f} s", flush=True)
    applied = [o for o in outcomes.values() if o != "stale"]
    killed = sum(o.startswith("killed") for o in applied)
    survived = [n for n, o in outcomes.items() if o == "survived"]
    stale = [n for n, o in outcomes.items() if o == "stale"]
    rate = 100.0 * killed / len(applied) if applied else 0.0
    print(f"killed {killed} of {len(applied)} mutations ({rate:.0f} %), "
          f"shared models {'visible' if args.with_shared else 'hidden'}")
    if survived:
        print("survived: " + ", ".join(survived))
    if stale:
        print("stale: " + ", ".join(stale))
    return 0 if not survived and not stale else 1


if __name__ == "__main__":
    sys.exit(main())
