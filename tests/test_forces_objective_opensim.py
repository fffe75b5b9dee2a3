"""OpenSim 4.6's static optimization objective, sum |x|^p over muscles and
reserve actuators alike, against muscleopt on the shared arm26 setup with a
reserve CoordinateActuator of 10 N m on each coordinate (the elbow's control
changes sign over the motion), for p = 1, 2 and 3 (issue 23). OpenSim's
AnalyzeTool runs in a subprocess with IPOPT converged to 1e-10; muscleopt
reads the very same setup."""
from __future__ import annotations

import re

import numpy as np
import pytest

from conftest import opensim_or_skip, run_cli, shared_model
from muscleopt.forces.setup import read_static_optimization_setup, static_optimization
from muscleopt.io.motion import read_motion
from opensim_static_optimization import _RUN, _python

FOLDER = "opensim-static-optimization/"
RESERVE = 10.0  # N m per unit control
RESERVES = """<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="40000"><ForceSet name="reserves"><objects>
<CoordinateActuator name="r_shoulder_elev_reserve"><coordinate>r_shoulder_elev</coordinate>
<optimal_force>{force}</optimal_force></CoordinateActuator>
<CoordinateActuator name="r_elbow_flex_reserve"><coordinate>r_elbow_flex</coordinate>
<optimal_force>{force}</optimal_force></CoordinateActuator>
</objects></ForceSet></OpenSimDocument>
"""


def arm26_setup(folder, exponent, reserves_file=True, name=None):
    """The shared arm26 setup copied into ``folder`` with absolute paths, the
    exponent, IPOPT's tolerance 1e-10 and (``reserves_file``) the reserves as
    a force set file."""
    text = shared_model(FOLDER + "arm26_Setup_StaticOptimization.xml").read_text()
    name = name or f"arm26_p{exponent:g}"
    text = text.replace("../opensim-models/arm26.osim",
                        str(shared_model("opensim-models/arm26.osim")))
    text = text.replace("arm26_InverseKinematics.mot",
                        str(shared_model(FOLDER + "arm26_InverseKinematics.mot")))
    text = text.replace('<AnalyzeTool name="arm26">', f'<AnalyzeTool name="{name}">')
    text = re.sub(r"<activation_exponent>[^<]*</activation_exponent>",
                  f"<activation_exponent>{exponent:g}</activation_exponent>"
                  "<optimizer_convergence_criterion>1e-10</optimizer_convergence_criterion>"
                  "<optimizer_max_iterations>3000</optimizer_max_iterations>", text)
    if reserves_file:
        (folder / "reserves.xml").write_text(RESERVES.format(force=RESERVE))
        text = text.replace("<force_set_files> </force_set_files>",
                            "<force_set_files>reserves.xml</force_set_files>")
        assert "reserves.xml" in text
    assert f"<activation_exponent>{exponent:g}<" in text and f'name="{name}"' in text
    path = folder / f"{name}_Setup.xml"
    path.write_text(text)
    return path


def optimal_face_width(A, tau, low, high, objective):
    """(M,): how far each unknown can move over the LP's optimal face
    (sum |x| <= optimum + 1e-9): 0 where the p = 1 optimum is unique."""
    from scipy.optimize import linprog

    m = A.shape[1]
    lower = np.concatenate([np.maximum(low, 0), np.maximum(-high, 0)])
    upper = np.concatenate([np.maximum(high, 0), np.maximum(-low, 0)])
    bounds = [(lo, None if np.isinf(hi) else hi) for lo, hi in zip(lower, upper)]
    widths = np.zeros(m)
    for i in range(m):
        ends = []
        for sign in (1.0, -1.0):
            cost = np.zeros(2 * m)
            cost[i], cost[m + i] = sign, -sign
            result = linprog(cost, A_ub=np.ones((1, 2 * m)), b_ub=[objective + 1e-9],
                             A_eq=np.hstack([A, -A]), b_eq=tau, bounds=bounds, method="highs")
            assert result.status == 0
            ends.append(sign * result.fun)  # min x_i, then max x_i
        widths[i] = ends[1] - ends[0]
    return widths


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    opensim_or_skip()
    shared_model(FOLDER + "arm26_Setup_StaticOptimization.xml")
    return tmp_path_factory.mktemp("objective")


@pytest.mark.parametrize("exponent", [1.0, 2.0, 3.0])
def test_objective_with_reserves_is_no_greater_than_opensims(folder, exponent):
    work = folder / f"p{exponent:g}"
    work.mkdir()
    setup_path = arm26_setup(work, exponent)
    _python(_RUN, setup_path, cwd=work)
    theirs = read_motion(work / f"arm26_p{exponent:g}_StaticOptimization_activation.sto")
    ours = static_optimization(read_static_optimization_setup(setup_path))
    assert ours.muscles == theirs.labels and ours.muscles[-2:] == (
        "r_shoulder_elev_reserve", "r_elbow_flex_reserve")
    np.testing.assert_allclose(ours.time, theirs.time, rtol=0, atol=1e-12)
    assert ours.feasible.all() and set(ours.status) == {"optimal"}, ours.status
    theirs_objective = np.sum(np.abs(theirs.values) ** exponent, axis=1)
    excess = ours.objective - theirs_objective
    matrix = np.einsum("fmc,fm->fcm", ours.moment_arms, ours.forces / np.where(
        ours.activations == 0, 1.0, ours.activations))
    # Where OpenSim's answer meets our moments (inverse dynamics, moment arms,
    # F1), it is a feasible point of the same problem: ours is no worse. IPOPT
    # fails on a few frames of p = 1 (|x| is not smooth), leaving up to 2 N m.
    theirs_residual = np.abs(np.einsum("fcm,fm->fc", matrix, theirs.values)
                             - ours.moments).max(axis=1)
    met = theirs_residual < 1e-5
    error = np.abs(ours.activations - theirs.values)
    print(f"arm26 + reserves, p = {exponent:g}: OpenSim meets the moments at {met.sum()} of "
          f"{met.size} frames; there max (objective - OpenSim's) = {excess[met].max():.1e}, "
          f"max |x - x_OpenSim| = {error[met].max():.1e}; gap <= "
          f"{np.abs(ours.duality_gap).max():.1e}")
    assert met.sum() >= (55 if exponent == 1.0 else 61)
    assert excess[met].max() <= 1e-6
    assert np.abs(ours.duality_gap).max() <= 1e-8 * ours.objective.max()
    if exponent == 1.0:
        # The LP's optimum may be a face: compare where it is one point.
        low = np.array([0.01] * 6 + [-np.inf] * 2)
        high = np.array([1.0] * 6 + [np.inf] * 2)
        unique = np.array([optimal_face_width(matrix[f], ours.moments[f], low, high,
                                              ours.objective[f]).max() < 1e-6
                           for f in range(len(ours.time))])
        # IPOPT also stops short of the optimum on a few frames (frame 3: its
        # sum |x| 4e-3 above ours; our certificate puts its duality gap at
        # 0.2): compare activations where it reached the optimal objective.
        converged = met & unique & (np.abs(excess) <= 1e-6)
        print(f"p = 1: unique optimum at {unique.sum()} frames, OpenSim converged at "
              f"{converged.sum()} of them")
        assert unique.sum() >= 30 and converged.sum() >= 40
        met = converged
    else:
        # Strictly convex: the optimum is unique; the elbow's reserve changes sign.
        assert ours.activations[:, -1].min() < 0 < ours.activations[:, -1].max()
    assert error[met].max() < 1e-3


def test_reserves_option_gives_the_reserve_file_result(folder, capsys, tmp_path):
    """`forces --reserves 10 --criterion activation`, issue 23's command: the
    same as the reserves in a force set file, with no control at its bound
    for want of |x| (the old sum x drove BIC and BRA to 1 and the reserves
    negative)."""
    with_file = static_optimization(read_static_optimization_setup(
        arm26_setup(tmp_path, 1.0, name="file")))
    setup = arm26_setup(tmp_path, 2.0, reserves_file=False, name="option")
    results = tmp_path / "results"
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--criterion", "activation",
                             "--reserves", str(RESERVE), "--results-dir", results)
    assert code == 0, err
    assert "61 frames, 0 infeasible" in out and "not proven" not in out
    written = read_motion(results / "option_StaticOptimization_activation.sto")
    assert written.labels == with_file.muscles
    np.testing.assert_allclose(written.values, with_file.activations, rtol=0, atol=1e-7)
    assert written.values[:, :6].max() < 0.5 and written.values[:, 6:].min() > -1e-9
