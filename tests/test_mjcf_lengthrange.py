"""muscleopt.io.formats.mjcf_lengthrange: MuJoCo's own mj_setLengthRange, recomputed (issue 16's
baseline), on MyoSuite's models."""
from __future__ import annotations

import builtins

import numpy as np
import pytest

from conftest import mujoco_or_skip, myosim_model
from muscleopt.errors import ModelError, UserError
from muscleopt.io.formats.mjcf_lengthrange import compute_length_ranges, muscle_actuators

ELBOW = "legacy/elbow/myoelbow_2dof6muscles.xml"


def test_the_recomputation_is_mujocos_compiler_result_not_the_files():
    mujoco = mujoco_or_skip()
    path = myosim_model(ELBOW)
    model = mujoco.MjModel.from_xml_path(str(path))
    kept = model.actuator_lengthrange.copy()
    ranges = compute_length_ranges(model)
    np.testing.assert_array_equal(model.actuator_lengthrange, kept)  # the input is not changed
    # what MuJoCo's compiler computes when the file leaves lengthrange unset
    spec = mujoco.MjSpec.from_file(str(path))
    for actuator in spec.actuators:
        actuator.lengthrange = [0, 0]
    compiled = spec.compile()
    assert list(muscle_actuators(compiled)) == list(range(6))
    np.testing.assert_allclose(ranges, compiled.actuator_lengthrange, rtol=0, atol=1e-8)
    np.testing.assert_allclose(compute_length_ranges(path), compiled.actuator_lengthrange,
                               rtol=0, atol=1e-12)
    # The file's lengthranges (MyoConverter's, from OpenSim) are not MuJoCo's: BICshort's
    # upper end is 3.49 cm longer in the file, TRIlong's 1.51 cm shorter.
    difference = ranges - kept
    np.testing.assert_allclose(difference[[0, 4], 1], [0.015072, -0.034911], atol=2e-6)
    assert np.abs(difference[[1, 2, 5]]).max() < 2e-4


def test_actuators_threads_and_options():
    mujoco = mujoco_or_skip()
    model = mujoco.MjModel.from_xml_path(str(myosim_model(ELBOW)))
    both = compute_length_ranges(model, actuators=[1, 5])
    np.testing.assert_array_equal(compute_length_ranges(model, actuators=[1, 5], threads=2), both)
    options = mujoco.MjSpec().compiler.LRopt
    options.inttotal, options.interval = 2.0, 0.5  # a shorter push reaches less far
    short = compute_length_ranges(model, actuators=[1, 5], options=options)
    assert np.all(short[:, 0] > both[:, 0]) and np.all(short[:, 1] < both[:, 1])


def test_an_unconverged_muscle(myosuite_models):
    # MyoLeg's quadriceps do not converge in MuJoCo 3.17's run (its compiler refuses the
    # model when their lengthrange is unset): a clear error, or NaN when asked.
    mujoco = mujoco_or_skip()
    model = mujoco.MjModel.from_xml_path(str(myosuite_models["myolegs"]))
    recfem = model.actuator("recfem_r").id
    with pytest.raises(ModelError, match="actuator recfem_r: mj_setLengthRange failed: "
                                         "Lengthrange computation did not converge"):
        compute_length_ranges(model, actuators=[recfem])
    assert np.isnan(compute_length_ranges(model, actuators=[recfem], on_failure="nan")).all()
    reached = compute_length_ranges(model, actuators=[recfem], on_failure="unconverged")
    assert np.all(np.isfinite(reached)) and reached[0, 0] < reached[0, 1]


def test_without_mujoco_one_line(monkeypatch):
    real_import = builtins.__import__

    def no_mujoco(name, *args, **kwargs):
        if name == "mujoco":
            raise ImportError("no mujoco")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_mujoco)
    with pytest.raises(UserError, match=r"model.xml: .*need the mujoco package "
                                        r"\(pip install 'muscleopt\[mujoco\]'\)"):
        compute_length_ranges("model.xml")


def test_a_missing_or_broken_file(tmp_path):
    mujoco_or_skip()
    with pytest.raises(UserError, match="no such file"):
        compute_length_ranges(tmp_path / "missing.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body><joint type='hinge'/></body></worldbody>"
                      "<actuator><muscle joint='nothing'/></actuator></mujoco>")
    with pytest.raises(ModelError, match=r"broken.xml: .*nothing"):
        compute_length_ranges(broken)
