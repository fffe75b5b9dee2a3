"""Mutation testing: break one behaviour at a time on purpose and check that a
fast test subset goes red.

Each mutation names a file of the package, an exact source snippet (it must
occur exactly once) and its replacement. The package, tests and sample models
are copied once into a temporary folder; each mutation is applied to that copy
(never to the working tree), the chosen tests run there with PYTHONPATH
pointing at the copy and a timeout, and the file is restored. A mutation is
*killed* when the tests fail, *survived* when they pass; a snippet that is no
longer in the source is reported as *stale* (update the list). A mutation may
name its own covering tests (files or node ids: the forces, cohort, cache,
assess and MJCF ones of issue 28, some with OpenSim on synthetic models); the
others run the fast subset.

    .venv/bin/python benchmarks/mutate.py                # all, ../shared hidden
    .venv/bin/python benchmarks/mutate.py --with-shared  # let the tests see ../shared
    .venv/bin/python benchmarks/mutate.py --only fiber_range_ignored,activation_ignored
    .venv/bin/python benchmarks/mutate.py --list
    .venv/bin/python benchmarks/mutate.py --files muscleopt/cohort/,muscleopt/forces/
    .venv/bin/python benchmarks/mutate.py --own-tests-off --tests tests/test_batch.py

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
    # The tests that cover it (files or node ids), when not the fast subset: the
    # subsystems of issue 28 have their own, so each run stays short.
    tests: tuple[str, ...] = ()


_KERNELS = "tests/test_wrap_kernels.py::"
_KERNEL_JOBS = (f"{_KERNELS}test_a_job_loads_the_kernels_when_its_wraps_pay_their_start_up",
                f"{_KERNELS}test_scale_and_assess_count_their_targets_and_map_onto_a_cached_plans")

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
    Mutation("model_bytes_without_new_values", "muscleopt/mapping/result.py",
             "return write_parameters(self.target, self.parameters())",
             "return write_parameters(self.target, {})"),
    Mutation("optimized_model_keeps_old_values", "muscleopt/mapping/result.py",
             "muscles[name] = replace(muscles[name], **values)",
             "muscles[name] = replace(muscles[name])"),
    Mutation("verbose_warnings_suppressed", "muscleopt/cli/scale.py",
             "if obj.verbose:", "if False:"),
    Mutation("nnls_fallback_skipped", "muscleopt/mapping/fit.py",
             "    if invalid(solution):\n        reason = f\"least squares gave",
             "    if False:\n        reason = f\"least squares gave"),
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
             'warnings.append(f"the target\'s muscle type {target_muscle.type} differs from the "',
             'str(f"the target\'s muscle type {target_muscle.type} differs from the "'),
    Mutation("no_positive_solution_optimized", "muscleopt/mapping/scale.py",
             "if fit.optimal_fiber_length <= 0 or (fit.tendon_slack_length <= 0 and not signed):",
             "if False:"),
    Mutation("glob_patterns_taken_literally", "muscleopt/mapping/selection.py",
             "fnmatch.fnmatchcase(name, pattern)", "name == pattern"),
    Mutation("length_change_check_too_coarse", "muscleopt/mapping/coordinates.py",
             "LENGTH_CHANGE_TOLERANCE = 1e-9", "LENGTH_CHANGE_TOLERANCE = 1e-2"),
    # Writers, report, mechanics, kinematics, paths.
    Mutation("written_values_rounded", "muscleopt/io/xml_edit.py",
             "return repr(float(value))", 'return f"{float(value):.6g}"'),
    Mutation("report_rmse_in_metres", "muscleopt/mapping/report.py",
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
    Mutation("report_values_rounded", "muscleopt/mapping/report.py",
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
    Mutation("offset_frame_parent_offset_ignored", "muscleopt/io/formats/osim.py",
             "frame = Frame(parent.body, parent.offset.compose(transform))",
             "frame = Frame(parent.body, transform)"),
    Mutation("pennation_angle_zero", "muscleopt/mechanics/pennation.py",
             "pennation = (np.arctan2(width, np.asarray(along_tendon, dtype=float)) if width > 0",
             "pennation = (0 * np.arctan2(width, np.asarray(along_tendon, dtype=float)) if width > 0"),
    Mutation("wrap_objects_ignored", "muscleopt/paths/length.py",
             "wraps = [(wrap, path_wrap) for wrap, path_wrap in wraps if wrap.active]", "wraps = []"),
    Mutation("urdf_not_written", "muscleopt/io/formats/__init__.py",
             "    return write_urdf_parameters(model, values)",
             "    return Path(model.file).read_bytes()"),
    Mutation("mjcf_coupler_reference_ignored", "muscleopt/io/formats/mjcf.py",
             "difference = np.asarray(x, dtype=float) - self.independent_reference",
             "difference = np.asarray(x, dtype=float)"),
    Mutation("mjcf_joint_ref_ignored", "muscleopt/io/formats/mjcf.py",
             "return np.asarray(x, dtype=float) - self.reference", "return np.asarray(x, dtype=float)"),
    Mutation("mjcf_tendon_not_computed", "muscleopt/io/formats/mjcf.py",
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
             "    signed = signed_tendon_length(target_muscle.type)", "    signed = False"),
    Mutation("mjcf_lengthrange_off", "muscleopt/io/formats/mjcf_write.py",
             "format_value(tendon_length + high * optimal_length)}",
             "format_value(tendon_length + high * optimal_length * 1.0000001)}"),
    Mutation("attribute_inserted_after_white_space", "muscleopt/io/xml_edit.py",
             "    while end > span.start and data[end - 1] in _WHITESPACE:\n        end -= 1\n"
             "    return (end, end, b\" \"", "    return (end, end, b\" \""),
    Mutation("mjcf_meshes_required", "muscleopt/io/formats/mjcf.py",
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
    # The compiled kernels' choice for single jobs and their start-up (issue 29, session 7);
    # the tests need numba (the test extra).
    Mutation("kernels_pay_at_their_start_up", "muscleopt/paths/wrapping/_compiled.py",
             "    return numpy_seconds_saved > 2.0 * cost", "    return numpy_seconds_saved > cost",
             (f"{_KERNELS}test_the_kernels_pay_at_twice_their_start_up_and_a_first_compile_too",)),
    Mutation("kernels_cache_ignores_the_surfaces", "muscleopt/paths/wrapping/_compiled.py",
             '            needed = [source] + (surfaces if name == "_path_kernel" else [])',
             "            needed = [source]",
             (f"{_KERNELS}test_the_cache_is_predicted_warm_only_when_every_index_is_newer_than_"
              "its_sources",)),
    Mutation("kernels_load_with_scipy_linalg", "muscleopt/paths/wrapping/_compiled.py",
             "    if (threading.active_count() > 1\n",
             "    if (True or threading.active_count() > 1\n",
             (f"{_KERNELS}test_loading_the_kernels_leaves_scipy_linalg_out_and_numbas_dot_on_blas",)),
    Mutation("kernels_never_asked_by_a_plan", "muscleopt/mapping/scale.py",
             "    load_compiled_kernels_if_they_pay(compiled_wrap_savings(model, poses) * (1 + targets))",
             "    compiled_wrap_savings(model, poses) * (1 + targets)", _KERNEL_JOBS),
    Mutation("kernels_target_uncounted_by_the_cli", "muscleopt/cli/scale.py",
             "                           targets=1)", "                           targets=0)",
             _KERNEL_JOBS),
    Mutation("kernels_never_asked_by_map_onto", "muscleopt/mapping/scale.py",
             "    load_compiled_kernels_if_they_pay(compiled_wrap_savings(\n        target_model,",
             "    (compiled_wrap_savings(\n        target_model,", _KERNEL_JOBS),
    Mutation("kernels_assessed_models_uncounted", "muscleopt/assess/metrics.py",
             "        counted = len(models) if isinstance(models, Sized) else 0",
             "        counted = 0", _KERNEL_JOBS),
    Mutation("kernels_broken_numba_raises", "muscleopt/paths/wrapping/_compiled.py",
             "    except Exception:\n        # numba not installed",
             "    except (ImportError, RuntimeError):\n        # numba not installed",
             (f"{_KERNELS}test_a_broken_numba_leaves_a_job_on_numpy",)),
)

# Issue 28: cohort gates, assess, force scaling, design, MJCF, dynamics, forces inputs.
BATCH_GATES = ("tests/test_batch.py::test_a_target_exactly_at_a_limit_is_ok_and_just_over_it_is_gate",
               "tests/test_batch.py::test_a_large_decrease_breaches_the_change_gate",
               "tests/test_batch.py::test_a_nan_assessment_never_passes_the_assessment_gates",
               "tests/test_batch.py::test_a_skipped_muscle_or_a_fallback_breaches_only_its_gate")
MUTATIONS += (
    Mutation("batch_rmse_gate_at_the_limit", "muscleopt/cohort/batch.py",
             "metrics.worst_rmse_mm > gates.max_rmse_mm:", "metrics.worst_rmse_mm >= gates.max_rmse_mm:",
             BATCH_GATES),
    Mutation("batch_change_gate_at_the_limit", "muscleopt/cohort/batch.py",
             "if value > gates.max_change_percent:", "if value >= gates.max_change_percent:",
             BATCH_GATES),
    Mutation("batch_change_without_abs", "muscleopt/cohort/batch.py",
             "finite = {name: abs(v) for name, v in values.items() if math.isfinite(v)}",
             "finite = {name: v for name, v in values.items() if math.isfinite(v)}", BATCH_GATES),
    Mutation("batch_nan_rmse_passes", "muscleopt/cohort/batch.py",
             "not metrics.worst_fiber_rmse <= gates.max_fiber_rmse:",
             "metrics.worst_fiber_rmse > gates.max_fiber_rmse:", BATCH_GATES),
    Mutation("batch_nan_mean_error_passes", "muscleopt/cohort/batch.py",
             "and not metrics.worst_mean_error_percent <= gates.max_mean_error_percent):",
             "and metrics.worst_mean_error_percent > gates.max_mean_error_percent):", BATCH_GATES),
    Mutation("batch_change_from_the_new_value", "muscleopt/cohort/batch.py",
             "change = lambda after, before: 100.0 * (after - before) / before if before else math.nan",
             "change = lambda after, before: 100.0 * (after - before) / after if before else math.nan",
             BATCH_GATES),
    Mutation("batch_rmse_in_metres", "muscleopt/cohort/batch.py",
             "rmse, rmse_muscle = _largest({m.muscle: 1000.0 * m.fit.rmse for m in optimized})",
             "rmse, rmse_muscle = _largest({m.muscle: m.fit.rmse for m in optimized})", BATCH_GATES),
)

ASSESS = ("tests/test_assess.py::test_parameter_changes_are_relative_to_the_reference",
          "tests/test_assess.py::test_metrics_are_the_toolbox_formulas_on_known_values")
FORCE = ("tests/test_force.py",)
SOBOL = ("tests/test_design.py::test_sobol_design_is_scipys_scrambled_sobol_at_the_documented_seed",
         "tests/test_design.py::test_sobol_design_is_deterministic_in_its_ranges_and_the_same_in_blocks")
MJCF = ("tests/test_mjcf.py",)
MUTATIONS += (
    Mutation("assess_change_over_the_model", "muscleopt/assess/metrics.py",
             "return 100.0 * (value - reference) / reference if reference else math.nan",
             "return 100.0 * (value - reference) / value if reference else math.nan", ASSESS),
    Mutation("assess_error_over_the_model", "muscleopt/assess/metrics.py",
             "error = 100.0 * np.abs(difference) / reference", "error = 100.0 * np.abs(difference) / model",
             ASSESS),
    Mutation("assess_error_signed", "muscleopt/assess/metrics.py",
             "error = 100.0 * np.abs(difference) / reference", "error = 100.0 * difference / reference",
             ASSESS),
    Mutation("assess_sd_population", "muscleopt/assess/metrics.py",
             "sd_error_percent=float(np.std(error, ddof=1))", "sd_error_percent=float(np.std(error))",
             ASSESS),
    Mutation("force_volume_from_the_targets_force", "muscleopt/mapping/force.py",
             "force = volume_scaled_force(reference.max_isometric_force,",
             "force = volume_scaled_force(before,", FORCE),
    Mutation("force_volume_from_the_targets_fiber", "muscleopt/mapping/force.py",
             "reference.optimal_fiber_length, length, ratio)", "length_before, length, ratio)", FORCE),
    Mutation("force_volume_ratio_inverted", "muscleopt/mapping/force.py",
             "return reference_force * volume_ratio * (reference_optimal_fiber_length / optimal_fiber_length)",
             "return reference_force / volume_ratio * (reference_optimal_fiber_length / optimal_fiber_length)",
             FORCE),
    Mutation("force_mass_from_the_targets_force", "muscleopt/mapping/force.py",
             "force = mass_scaled_force(reference.max_isometric_force, settings.mass,",
             "force = mass_scaled_force(before, settings.mass,", FORCE),
    Mutation("force_skipped_muscles_scaled", "muscleopt/mapping/force.py",
             "if not settings.enabled or not muscle.is_optimized:", "if not settings.enabled:", FORCE),
    Mutation("sobol_unscrambled", "muscleopt/mapping/design.py",
             "engine = qmc.Sobol(dimension, scramble=True, rng=seed)",
             "engine = qmc.Sobol(dimension, scramble=False, rng=seed)", SOBOL),
    Mutation("sobol_blocks_not_fast_forwarded", "muscleopt/mapping/design.py",
             "            engine.fast_forward(start)\n", "            pass\n", SOBOL),
    Mutation("mjcf_general_bias_force_kept", "muscleopt/io/formats/mjcf_write.py",
             'for attribute in ("gainprm", "biasprm"):', 'for attribute in ("gainprm",):',
             ("tests/test_transfer.py::test_force_scaling_writes_general_muscles_gainprm_and_biasprm",)),
    Mutation("mjcf_cylinder_height_halved", "muscleopt/io/formats/mjcf.py",
             "CylinderDimensions(float(size[0]), 2 * float(size[1]))",
             "CylinderDimensions(float(size[0]), float(size[1]))", MJCF),
    Mutation("mjcf_wrap_rotation_transposed", "muscleopt/io/formats/mjcf.py",
             "Transform(_rotation(mj, m.geom_quat[geom]),", "Transform(_rotation(mj, m.geom_quat[geom]).T,",
             MJCF),
)

SYNTHETIC = ("tests/test_synthetic_models_opensim.py",)
DEFAULTS = ("tests/test_defaults_opensim.py",)
MUTATIONS += (
    Mutation("dynamics_products_xy_xz_swapped", "muscleopt/kinematics/dynamics.py",
             "xx, yy, zz, xy, xz, yz = (float(v) for v in vec6)",
             "xx, yy, zz, xz, xy, yz = (float(v) for v in vec6)", SYNTHETIC),
    Mutation("dynamics_products_xz_yz_swapped", "muscleopt/kinematics/dynamics.py",
             "xx, yy, zz, xy, xz, yz = (float(v) for v in vec6)",
             "xx, yy, zz, xy, yz, xz = (float(v) for v in vec6)", SYNTHETIC),
    Mutation("dynamics_products_of_inertia_dropped", "muscleopt/kinematics/dynamics.py",
             "return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])",
             "return np.diag([xx, yy, zz])", SYNTHETIC),
    Mutation("dynamics_massless_body_keeps_its_inertia", "muscleopt/kinematics/dynamics.py",
             "if abs(body.mass) <= _SIGNIFICANT and np.linalg.norm(vec6) > _SIGNIFICANT:",
             "if False:", SYNTHETIC),
    Mutation("dynamics_body_offset_rotation_transposed", "muscleopt/kinematics/dynamics.py",
             "pin.SE3(offset.rotation, offset.translation))",
             "pin.SE3(offset.rotation.T, offset.translation))", SYNTHETIC),
    Mutation("dynamics_gravity_dropped", "muscleopt/kinematics/dynamics.py",
             "pin_model.gravity = pin.Motion(np.asarray(model.gravity, float), np.zeros(3))",
             "pin_model.gravity = pin.Motion(np.zeros(3), np.zeros(3))", SYNTHETIC),
    Mutation("moving_point_rotation_transposed", "muscleopt/paths/length.py",
             "in_body = local @ offset.rotation.T + offset.translation",
             "in_body = local @ offset.rotation + offset.translation", SYNTHETIC),
    Mutation("moving_point_offset_dropped", "muscleopt/paths/length.py",
             "in_body = local @ offset.rotation.T + offset.translation",
             "in_body = local + offset.translation", SYNTHETIC),
    Mutation("moving_point_velocity_rotation_transposed", "muscleopt/paths/moment_arms.py",
             "d_local @ point.frame.offset.rotation.T)", "d_local @ point.frame.offset.rotation)",
             SYNTHETIC),
    Mutation("moving_point_velocity_dropped", "muscleopt/paths/moment_arms.py",
             "return coupling[:, :, index[x_coordinate], None] * d_world[None]",
             "return 0 * coupling[:, :, index[x_coordinate], None] * d_world[None]", SYNTHETIC),
    Mutation("setup_physiology_default_false", "muscleopt/forces/setup.py",
             'use_muscle_physiology=physiology is None or physiology.lower() == "true",',
             'use_muscle_physiology=physiology is not None and physiology.lower() == "true",',
             DEFAULTS),
    Mutation("setup_results_directory_from_the_working_folder", "muscleopt/forces/setup.py",
             'results_directory=path.parent / (results or "."),',
             'results_directory=Path(results or "."),', DEFAULTS),
    Mutation("torque_is_global_default_false", "muscleopt/forces/actuators.py",
             '_flag(node, "torque_is_global", True, file)', '_flag(node, "torque_is_global", False, file)',
             DEFAULTS),
    Mutation("point_is_global_read_as_force_is_global", "muscleopt/forces/actuators.py",
             '_flag(node, "point_is_global", False, file), direction,',
             '_flag(node, "force_is_global", False, file), direction,', DEFAULTS),
    Mutation("force_is_global_default_true", "muscleopt/forces/actuators.py",
             '_flag(node, "force_is_global", False, file), force, low, high)',
             '_flag(node, "force_is_global", True, file), force, low, high)', DEFAULTS),
    Mutation("disabled_muscles_kept_as_unknowns", "muscleopt/forces/actuators.py",
             "            if _applies_force(node, file):\n                entries.append(MuscleSlot(",
             "            if True:\n                entries.append(MuscleSlot(", DEFAULTS),
    Mutation("disabled_actuators_kept", "muscleopt/forces/actuators.py",
             "        if not _applies_force(node, file):\n            continue  # removed",
             "        if False:\n            continue  # removed", DEFAULTS),
    Mutation("torque_reaction_sign", "muscleopt/forces/actuators.py",
             "(actuator.body_b, origin_b, zero, -torque)]", "(actuator.body_b, origin_b, zero, torque)]",
             DEFAULTS),
    Mutation("torque_reaction_dropped", "muscleopt/forces/actuators.py",
             "(actuator.body_b, origin_b, zero, -torque)]", "(actuator.body_b, origin_b, zero, 0 * torque)]",
             DEFAULTS),
    Mutation("torque_axis_not_normalized", "muscleopt/forces/actuators.py",
             "            axis = axis / np.linalg.norm(axis)\n", "", DEFAULTS),
    Mutation("point_direction_not_normalized", "muscleopt/forces/actuators.py",
             "            direction = direction / np.linalg.norm(direction)\n", "", DEFAULTS),
    Mutation("point_local_direction_transposed", "muscleopt/forces/actuators.py",
             "                     else rotation @ direction)",
             "                     else np.swapaxes(rotation, -1, -2) @ direction)", DEFAULTS),
    Mutation("point_global_point_taken_as_local", "muscleopt/forces/actuators.py",
             "point = (np.broadcast_to(point, (count, 3)) if actuator.point_is_global",
             "point = (np.broadcast_to(point, (count, 3)) if not actuator.point_is_global", DEFAULTS),
    Mutation("torque_local_axis_transposed", "muscleopt/forces/actuators.py",
             "                      else rotation @ axis)",
             "                      else np.swapaxes(rotation, -1, -2) @ axis)", DEFAULTS),
)

CACHE = ("tests/test_cache.py", "tests/test_cache_keys.py")
SPLINES = ("tests/test_splines.py",)
BATCH_ASSESS = ("tests/test_batch.py::test_assess_gates_fail_a_poor_mapping",)
BATCH_FAST = BATCH_GATES + (
    "tests/test_batch.py::test_a_target_over_a_gate_is_gate_and_the_others_ok",
    "tests/test_batch.py::test_a_target_nothing_could_be_optimized_in_fails_as_scale_refuses_it")
MUTATIONS += (
    Mutation("batch_fallbacks_not_gated", "muscleopt/cohort/batch.py",
             "            if count:\n", "            if False:\n", BATCH_FAST),
    Mutation("batch_skips_not_counted", "muscleopt/cohort/batch.py",
             "skipped=len(result.muscles) - len(optimized),", "skipped=0,", BATCH_FAST),
    Mutation("batch_skips_not_gated", "muscleopt/cohort/batch.py",
             "if gates.fail_on_skip and metrics.skipped:", "if False:", BATCH_FAST),
    Mutation("batch_assessment_best_not_worst", "muscleopt/cohort/batch.py",
             "rmse, rmse_muscle = _largest(dict(zip(assessed.muscle, assessed.rmse)))",
             "rmse, rmse_muscle = min((v, k) for k, v in zip(assessed.muscle, assessed.rmse))",
             BATCH_ASSESS),
    Mutation("cache_key_without_the_muscles_file", "muscleopt/cohort/cache.py",
             '"muscles_file": _file_digest(muscles_file) if muscles_file is not None else None,',
             '"muscles_file": None,', CACHE),
    Mutation("cache_key_without_fiber_range", "muscleopt/cohort/cache.py",
             '"settings": settings_data(settings),',
             '"settings": {k: v for k, v in settings_data(settings).items() if k != "fiber_range"},',
             CACHE),
    Mutation("cache_key_without_the_version", "muscleopt/cohort/cache.py",
             '"format": ENTRY_FORMAT, "muscleopt": __version__,', '"format": ENTRY_FORMAT,', CACHE),
    Mutation("cache_key_without_the_reference", "muscleopt/cohort/cache.py",
             '"reference": _file_digest(reference),', '"reference": str(reference),', CACHE),
    Mutation("cache_checksum_without_dtype_and_shape", "muscleopt/cohort/cache.py",
             'digest.update(f"\\0{name}\\0{array.dtype.str}\\0{array.shape}\\0".encode())',
             'digest.update(f"\\0{name}\\0".encode())', CACHE),
    Mutation("cache_checksum_not_checked", "muscleopt/cohort/cache.py",
             "if _checksum(key, meta_bytes, arrays) != checksum:", "if False:", CACHE),
    Mutation("cache_entry_of_another_key_trusted", "muscleopt/cohort/cache.py",
             'if meta.get("key") != key:', "if False:", CACHE),
    Mutation("spline_cubic_continues_its_end_pieces", "muscleopt/model/splines.py",
             "return BSpline(knots, coefficients.reshape((n + 2,) + y.shape[1:]), 3, 1)",
             "return BSpline(knots, coefficients.reshape((n + 2,) + y.shape[1:]), 3, None)", SPLINES),
    Mutation("spline_taylor_without_factorial", "muscleopt/model/splines.py",
             "term = term * distance / (power + 1)", "term = term * distance", SPLINES),
    Mutation("spline_wrong_end_derivatives", "muscleopt/model/splines.py",
             "orders = list(range(half, k))", "orders = list(range(half - 1, k - 1))", SPLINES),
    Mutation("spline_cubic_moments_pivots_unrefined", "muscleopt/model/splines.py",
             "        for _ in range(64):\n            updated = diagonal.copy()",
             "        for _ in range(1):\n            updated = diagonal.copy()", SPLINES),
)

MUTATIONS += (
    Mutation("setup_replace_force_set_default_true", "muscleopt/forces/setup.py",
             'replace_force_set=flag(tool, "replace_force_set", False),',
             'replace_force_set=flag(tool, "replace_force_set", True),', DEFAULTS),
    Mutation("setup_use_model_force_set_default_false", "muscleopt/forces/setup.py",
             'use_model_force_set=flag(analysis, "use_model_force_set", True),',
             'use_model_force_set=flag(analysis, "use_model_force_set", False),', DEFAULTS),
    Mutation("setup_force_set_files_from_the_working_folder", "muscleopt/forces/setup.py",
             'force_set_files=tuple(path.parent / f for f in (force_sets or "").split()),',
             'force_set_files=tuple(Path(f) for f in (force_sets or "").split()),', DEFAULTS),
    Mutation("inputs_force_set_file_first", "muscleopt/forces/inputs.py",
             "        entries += read_force_set_file(file, model.ground).entries\n",
             "        entries = read_force_set_file(file, model.ground).entries + entries\n", DEFAULTS),
    Mutation("inputs_model_force_set_replaced", "muscleopt/forces/inputs.py",
             "entries = () if replace_force_set else model_force_set(model).entries",
             "entries = ()", DEFAULTS),
)

MUTATIONS += (
    Mutation("mujoco_passive_tail_slope_halved", "muscleopt/mechanics/mujoco_muscle.py",
             "np.where(x <= b, 0.5 * t * t, 0.5 + (x - b) / width))",
             "np.where(x <= b, 0.5 * t * t, 0.5 + 0.5 * (x - b) / width))", MJCF),
    Mutation("mujoco_passive_width_off", "muscleopt/mechanics/mujoco_muscle.py",
             "width = max(MINIMUM_VALUE, b - 1.0)", "width = max(MINIMUM_VALUE, b - 0.9)", MJCF),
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
    parser.add_argument("--files", help="comma-separated path prefixes: the mutations of those "
                                        "files (e.g. muscleopt/forces/,muscleopt/cohort/batch.py)")
    parser.add_argument("--tests", nargs="*", default=list(FAST_TESTS),
                        help="test files to run for mutations that name no tests of their own "
                             "(default: the fast subset)")
    parser.add_argument("--own-tests-off", action="store_true",
                        help="run --tests for every mutation, also those that name their own")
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
    if args.files:
        prefixes = tuple(args.files.split(","))
        chosen = [m for m in chosen if m.file.startswith(prefixes)]
    if args.list:
        for mutation in chosen:
            print(f"{mutation.name:<36} {mutation.file}")
        return 0

    with tempfile.TemporaryDirectory(prefix="muscleopt-mutate-") as folder:
        root = Path(folder)
        _copy_tree(root)
        tests_of = lambda m: list(m.tests) if m.tests and not args.own_tests_off else args.tests
        unmutated = list(dict.fromkeys(t for m in chosen for t in tests_of(m)))
        status, seconds, tail = _run_tests(root, unmutated, args.timeout, args.with_shared)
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
                status, seconds, tail = _run_tests(root, tests_of(mutation), args.timeout,
                                                   args.with_shared)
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
