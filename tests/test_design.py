"""Pose designs (issue 17): the grid or a Sobol sequence within a pose budget,
computed block by block so that memory stays bounded."""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import REPO, SAMPLE_MODELS
from muscleopt.cli import entry
from muscleopt.errors import UserError
from muscleopt.io import read_osim
from muscleopt.kinematics.skeleton import build_skeleton
from muscleopt.mapping import sampling as sampling_module
from muscleopt.mapping.design import (GRID, SOBOL, grid_size, pose_design, pose_grid,
                                      sobol_design, sobol_size)
from muscleopt.mapping.sampling import design_lengths, sample_reference
from muscleopt.mapping.scale import plan_reference, scale
from muscleopt.mapping.settings import PoseBudgetError, ScaleSettings

REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
TARGET = SAMPLE_MODELS / "leg_target.osim"
HIP = ("hip_flexion_r", "hip_adduction_r", "hip_rotation_r")
# soleus_r with its origin moved to the ground crosses pelvis, hip, knee and
# ankle: 8 coordinates, 10^8 grid poses at n_eval 10.
SPAN8 = ("ankle_angle_r", "knee_angle_r", "hip_flexion_r", "hip_adduction_r", "hip_rotation_r",
         "pelvis_tilt", "pelvis_list", "pelvis_rotation")


@pytest.fixture(scope="module")
def leg():
    return read_osim(REFERENCE)


@pytest.fixture(scope="module")
def span8(tmp_path_factory):
    text = REFERENCE.read_text()
    origin = ('<PathPoint name="soleus_r-P1">\n\t\t\t\t\t\t\t\t\t'
              '<socket_parent_frame>/bodyset/tibia_r</socket_parent_frame>')
    assert text.count(origin) == 1
    path = tmp_path_factory.mktemp("span8") / "span8.osim"
    path.write_text(text.replace(origin, origin.replace("/bodyset/tibia_r", "/ground")))
    return path


def test_grid_rows_by_index_are_the_meshgrid_rows_first_coordinate_slowest(leg):
    design = pose_grid(leg, ("hip_flexion_r", "knee_angle_r", "ankle_angle_r"), 4)
    mesh = np.meshgrid(*design.values, indexing="ij")
    expected = np.stack([m.ravel() for m in mesh], axis=1)
    assert design.kind == GRID and design.size == 64 == expected.shape[0]
    np.testing.assert_array_equal(design.poses(), expected)
    # The first coordinate slowest: row 1 moves only the last coordinate.
    assert design.poses(0, 2)[1, 0] == design.values[0][0]
    assert design.poses(0, 2)[1, 2] == design.values[2][1]
    for start, stop in [(0, 1), (5, 17), (60, 64), (63, 99)]:
        np.testing.assert_array_equal(design.poses(start, stop), expected[start:stop])


def test_sobol_design_is_scipys_scrambled_sobol_at_the_documented_seed(leg):
    """The design is scipy's Owen-scrambled Sobol' sequence at seed 20161 (the
    documented one), mapped onto each coordinate's range."""
    from scipy.stats import qmc

    try:
        engine = qmc.Sobol(3, scramble=True, rng=20161)
    except TypeError:  # scipy < 1.15
        engine = qmc.Sobol(3, scramble=True, seed=20161)
    unit = engine.random(256)
    low, high = np.array([leg.coordinates[name].range for name in HIP]).T
    design = sobol_design(leg, HIP, 256)
    assert design.seed == 20161
    np.testing.assert_allclose(design.poses(), low + unit * (high - low), rtol=0, atol=1e-15)
    # Unscrambled, the first point would be the corner (0, 0, 0).
    assert np.all(unit[0] > 0)


def test_sobol_design_is_deterministic_in_its_ranges_and_the_same_in_blocks(leg):
    design = sobol_design(leg, HIP, 1024)
    again = sobol_design(read_osim(REFERENCE), HIP, 1024)
    whole = design.poses()
    assert design.kind == SOBOL and whole.shape == (1024, 3)
    np.testing.assert_array_equal(whole, again.poses())
    blocks = np.concatenate([design.poses(a, b) for a, b in design.blocks(100)])
    np.testing.assert_array_equal(blocks, whole)
    for j, name in enumerate(HIP):
        low, high = leg.coordinates[name].range
        assert low <= whole[:, j].min() < low + 0.01 * (high - low)
        assert high - 0.01 * (high - low) < whole[:, j].max() <= high
        # Low discrepancy: each tenth of the range holds close to a tenth of the poses.
        counts, _ = np.histogram(whole[:, j], bins=10, range=(low, high))
        assert counts.min() >= 95 and counts.max() <= 110, counts
    # The first rows of a larger design are the smaller design (one sequence).
    np.testing.assert_array_equal(sobol_design(leg, HIP, 4096).poses(0, 1024), whole)
    with pytest.raises(ValueError, match="power of two"):
        sobol_design(leg, HIP, 1000)


def test_design_sizes_follow_the_budget(leg):
    assert [sobol_size(b) for b in (2, 3, 1000, 1024, 65536, 10 ** 6)] == [
        2, 2, 512, 1024, 65536, 524288]
    # auto: the paper's grid when it fits, else the largest power of two within the budget.
    fits = pose_design(leg, HIP, 10, None, "auto", 1000)
    assert (fits.kind, fits.size) == (GRID, 1000)
    over = pose_design(leg, HIP, 11, None, "auto", 1000)
    assert (over.kind, over.size) == (SOBOL, 512)
    assert pose_design(leg, HIP, 4, None, "sobol", 5000).size == 4096
    # Counts are Python integers: no overflow, nothing allocated.
    assert grid_size(leg, HIP, 10 ** 20) == 10 ** 60
    huge = pose_design(leg, HIP, 10 ** 20, None, "auto", 65536)
    assert (huge.kind, huge.size) == (SOBOL, 65536)


def test_lengths_and_samples_in_blocks_equal_one_block(leg):
    skeleton = build_skeleton(leg)
    muscles = ["rect_fem_r", "semimem_r", "glut_med_r"]
    for design in (pose_grid(leg, HIP, 6), sobol_design(leg, HIP, 512)):
        whole = design_lengths(skeleton, design, muscles, chunk=design.size)
        blocks = design_lengths(skeleton, design, muscles, chunk=37)
        for name in muscles:
            np.testing.assert_array_equal(blocks[name], whole[name])
            assert np.ptp(whole[name]) > 0.005  # the hip changes them
        one = sample_reference(skeleton, design, muscles, lengths=whole)
        other = sample_reference(skeleton, design, muscles, lengths=blocks)
        for name in muscles:
            for field in ("fiber_on_tendon", "normalized_tendon_length", "tendon_length", "used"):
                np.testing.assert_array_equal(getattr(one[name], field), getattr(other[name], field))


def test_equilibria_in_blocks_agree_with_one_solve(leg, monkeypatch):
    """Blocks only bound memory: the solver's warm start changes, the equilibrium does not."""
    skeleton = build_skeleton(leg)
    design = pose_grid(leg, HIP, 12)
    muscles = ["rect_fem_r", "semimem_r"]
    lengths = design_lengths(skeleton, design, muscles)
    one = sample_reference(skeleton, design, muscles, lengths=lengths)
    monkeypatch.setattr(sampling_module, "EQUILIBRIUM_CHUNK", 100)
    blocks = sample_reference(skeleton, design, muscles, lengths=lengths)
    for name in muscles:
        np.testing.assert_array_equal(one[name].used, blocks[name].used)
        np.testing.assert_allclose(blocks[name].fiber_on_tendon, one[name].fiber_on_tendon,
                                   rtol=1e-9, atol=0)
        np.testing.assert_allclose(blocks[name].tendon_length, one[name].tendon_length,
                                   rtol=1e-9, atol=0)


def test_sobol_reproduces_the_grids_parameters_where_the_grid_fits():
    """Sobol 4096 against the grid of 4096 poses (n_eval 4096^(1/k)), muscle by
    muscle. (At n_eval 10 a one-coordinate grid has 10 poses: vas_int_r's l_o is
    then 3 % off its converged value.)"""
    sobol = scale(REFERENCE, TARGET, sampling="sobol", max_poses=4096)
    assert len(sobol.optimized) == 13
    by_count: dict[int, list[str]] = {}
    for muscle in sobol.optimized:
        assert (muscle.sampling, muscle.poses_sampled) == ("sobol", 4096)
        by_count.setdefault(len(muscle.coordinates), []).append(muscle.muscle)
    assert sorted(by_count) == [1, 2, 3, 4]
    grid = {}
    for count, names in by_count.items():
        n_eval = round(4096 ** (1 / count))
        for muscle in scale(REFERENCE, TARGET, muscles=names, n_eval=n_eval).optimized:
            assert (muscle.sampling, muscle.poses_sampled) == ("grid", 4096)
            grid[muscle.muscle] = muscle
    worst = 0.0
    for ours in sobol.optimized:
        theirs = grid[ours.muscle]
        for value in ("optimal_fiber_length", "tendon_slack_length"):
            relative = abs(getattr(ours, value) / getattr(theirs, value) - 1)
            worst = max(worst, relative)
            assert relative < 0.005, (ours.muscle, value, relative)
    assert worst > 1e-6  # different poses: not the same numbers
    print(f"sample models, Sobol 4096 against grids of 4096: max relative difference {worst:.2e}")


def test_an_explicit_grid_over_the_budget_is_refused_before_sampling(span8, monkeypatch):
    def no_sampling(*args, **kwargs):
        raise AssertionError("sampled before refusing")

    monkeypatch.setattr("muscleopt.mapping.scale.sample_reference", no_sampling)
    with pytest.raises(PoseBudgetError) as raised:
        plan_reference(span8, n_eval=10, sampling="grid")
    message = str(raised.value)
    assert message.startswith("soleus_r over 8 coordinates (" + ", ".join(SPAN8) + "): the full "
                              "grid has 100,000,000 poses, over the pose budget of 65,536 per "
                              "muscle group; n_eval 4 fits;"), message
    assert raised.value.fitting_n_eval == 4 and raised.value.poses == 10 ** 8
    assert isinstance(raised.value, UserError)
    # Not even two points per coordinate fit: no n_eval is offered.
    with pytest.raises(PoseBudgetError, match="no n_eval fits"):
        plan_reference(span8, n_eval=10, sampling="grid", max_poses=255, muscles="soleus_r")
    with pytest.raises(PoseBudgetError, match=r"the full grid has 1\.00e\+160 poses"):
        plan_reference(span8, n_eval=10 ** 20, sampling="grid", muscles="soleus_r")


def test_the_suggested_n_eval_then_works(span8):
    plan = plan_reference(span8, n_eval=4, sampling="grid", muscles="soleus_r")
    design = plan.designs[SPAN8]
    assert (design.kind, design.size) == (GRID, 4 ** 8)


def test_cli_refuses_an_over_budget_grid_in_one_line(span8, tmp_path, capsys):
    output = tmp_path / "out.osim"
    code = entry(["scale", str(span8), str(span8), "-o", str(output), "--sampling", "grid",
                  "--muscles", "soleus_r", "--n-eval", "99999999999999999999"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "soleus_r over 8 coordinates" in err and "n_eval 4 fits" in err
    assert not output.exists()


def test_huge_n_eval_falls_back_to_sobol(span8, tmp_path, capsys):
    report = tmp_path / "report.csv"
    code = entry(["scale", str(span8), str(span8), "-o", str(tmp_path / "out.osim"),
                  "--muscles", "soleus_r,tib_ant_r", "--n-eval", "99999999999999999999",
                  "--max-poses", "1000", "--report", str(report)])
    assert code == 0, capsys.readouterr().err
    import pandas as pd
    frame = pd.read_csv(report)
    assert list(frame.sampling) == ["sobol", "sobol"] and list(frame.poses_sampled) == [512, 512]
    assert list(frame.status) == ["optimized", "optimized"]


def test_setup_file_with_a_huge_grid_runs_on_sobol(span8, tmp_path, capsys):
    setup = tmp_path / "setup.xml"
    setup.write_text(
        "<OpenSimDocument Version=\"30000\">\n<MuscleOptimizeTool>\n"
        f"<model>{span8}</model>\n<reference_model>{span8}</reference_model>\n"
        "<MuscleOptimizer>\n<muscles>soleus_r</muscles>\n"
        "<n_evaluation_points>10000</n_evaluation_points>\n"
        f"<output_model_file>{tmp_path / 'out.osim'}</output_model_file>\n"
        "</MuscleOptimizer>\n</MuscleOptimizeTool>\n</OpenSimDocument>\n")
    report = tmp_path / "report.csv"
    code = entry(["run", str(setup), "--report", str(report)])
    assert code == 0, capsys.readouterr().err
    assert "soleus_r,Thelen2003Muscle,optimized," in report.read_text()
    assert ",sobol,65536," in report.read_text()


def test_span8_runs_on_sobol_within_a_2_gb_address_space(span8, tmp_path):
    """The grid of 10^8 poses needed over 6 GB; the default design stays small."""
    report = tmp_path / "report.csv"
    script = textwrap.dedent(f"""
        import resource, sys
        limit = 2 * 1024 ** 3
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        from muscleopt.cli import entry
        sys.exit(entry(["scale", {str(span8)!r}, {str(span8)!r}, "--muscles", "soleus_r",
                        "--n-eval", "10", "-o", {str(tmp_path / 'out.osim')!r},
                        "--report", {str(report)!r}]))
    """)
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    import csv

    (row,) = csv.DictReader(report.read_text().splitlines())
    assert (row["muscle"], row["type"], row["status"], row["coordinates"], row["sampling"],
            row["poses_sampled"]) == ("soleus_r", "Thelen2003Muscle", "optimized",
                                      " ".join(SPAN8), "sobol", "65536")


def test_the_budget_is_a_setting():
    assert ScaleSettings().sampling == "auto" and ScaleSettings().max_poses == 65536
    assert ScaleSettings(max_poses=10 ** 30).max_poses == 10 ** 30


def test_the_former_names_are_gone():
    """One name for one thing: the designs are ``ReferencePlan.designs`` and
    live in ``mapping.design`` (no ``grids`` alias, no ``mapping.grid`` shim)."""
    import importlib.util

    from muscleopt.mapping.scale import ReferencePlan

    assert importlib.util.find_spec("muscleopt.mapping.grid") is None
    assert not hasattr(ReferencePlan, "grids")
    assert "designs" in ReferencePlan.__dataclass_fields__


def test_design_label_names_the_designs_used():
    from muscleopt.io import read_osim
    from muscleopt.mapping.design import design_label

    model = read_osim(REFERENCE)
    grid, sobol = pose_grid(model, HIP, 3), sobol_design(model, HIP, 16)
    assert design_label([grid, grid], 3) == "N3"
    assert design_label([sobol, sobol], 3) == "S16"
    assert design_label([grid, sobol], 10) == "N10_S16"
    assert design_label([], 10) == "N10"


@pytest.mark.parametrize("options, name", [
    ((), "leg_opt_N3.osim"),  # the grid default: unchanged
    (("--sampling", "grid"), "leg_opt_N3.osim"),
    (("--sampling", "sobol", "--max-poses", "64"), "leg_opt_S64.osim"),
    # auto: the hip groups (27 and 81 grid poses) over the budget take 16 Sobol poses,
    # the knee and ankle groups (3 and 9) keep their grids.
    (("--max-poses", "26"), "leg_opt_N3_S16.osim"),
])
def test_the_default_output_is_named_by_the_designs_used(tmp_path, capsys, monkeypatch, options,
                                                         name):
    target = tmp_path / "leg.osim"
    target.write_bytes(TARGET.read_bytes())
    report = tmp_path / "report.csv"
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)  # the default output goes into the current folder
    code = entry(["-q", "scale", str(REFERENCE), str(target), "--n-eval", "3",
                  "--report", str(report), *options])
    assert code == 0, capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["leg.osim", "report.csv", "work"]
    assert [p.name for p in work.iterdir()] == [name]
    kinds = set(pd.read_csv(report).sampling)
    assert ("N3" in name) == ("grid" in kinds) and ("_S" in name) == ("sobol" in kinds)


@pytest.mark.parametrize("cached", [False, True])
def test_an_existing_default_output_is_refused_before_any_sampling(tmp_path, capsys,
                                                                   monkeypatch, cached):
    """Named by its designs, the default output is still checked before the
    reference is sampled (and before the target is fitted when the plan is cached)."""
    target = tmp_path / "leg.osim"
    target.write_bytes(TARGET.read_bytes())
    options = ["scale", str(REFERENCE), str(target), "--n-eval", "3", "--sampling", "sobol",
               "--max-poses", "64"]
    monkeypatch.chdir(tmp_path)
    if cached:
        assert entry(["-q", *options, "-o", str(tmp_path / "first.osim")]) == 0
    existing = Path("leg_opt_S64.osim")
    existing.write_text("mine")

    def refused(*args, **kwargs):
        raise AssertionError("worked before refusing")

    monkeypatch.setattr("muscleopt.mapping.scale.sample_reference", refused)
    monkeypatch.setattr("muscleopt.mapping.scale.map_onto", refused)
    capsys.readouterr()
    assert entry(options) == 2
    assert capsys.readouterr().err == (f"muscleopt: error: {existing}: exists (use --force to "
                                       "overwrite)\n")
    assert existing.read_text() == "mine"
