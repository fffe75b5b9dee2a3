"""Inverse dynamics with external loads equal OpenSim 4.6's InverseDynamicsTool
(issue 13, item 3): forces, points and torques expressed in ground or in a
body, on a synthetic motion of a gait model."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import opensim_or_skip, shared_model
from muscleopt.errors import UserError
from muscleopt.io import read_osim
from muscleopt.io.external_loads import read_external_loads
from muscleopt.model.external_loads import interpolate
from muscleopt.io.motion import Motion, read_motion
from muscleopt.kinematics.dynamics import build_dynamics, external_wrenches, inverse_dynamics
from muscleopt.kinematics.motion import coordinate_trajectories
from muscleopt.kinematics.skeleton import build_skeleton

GAIT = "opensim-models/gait10dof18musc.osim"
LOADS = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <ExternalLoads name="loads">
    <objects>
      <ExternalForce name="right">
        <applied_to_body>calcn_r</applied_to_body>
        <force_expressed_in_body>ground</force_expressed_in_body>
        <point_expressed_in_body>ground</point_expressed_in_body>
        <force_identifier>r_v</force_identifier>
        <point_identifier>r_p</point_identifier>
        <torque_identifier>r_t</torque_identifier>
      </ExternalForce>
      <ExternalForce name="left">
        <applied_to_body>calcn_l</applied_to_body>
        <force_expressed_in_body>tibia_l</force_expressed_in_body>
        <point_expressed_in_body>calcn_l</point_expressed_in_body>
        <force_identifier>l_v</force_identifier>
        <point_identifier>l_p</point_identifier>
      </ExternalForce>
      <ExternalForce name="pelvis">
        <applied_to_body>pelvis</applied_to_body>
        <force_expressed_in_body>pelvis</force_expressed_in_body>
        <point_expressed_in_body>pelvis</point_expressed_in_body>
        <torque_identifier>p_t</torque_identifier>
      </ExternalForce>
    </objects>
    <datafile>loads.mot</datafile>
  </ExternalLoads>
</OpenSimDocument>
"""


def write_table(path, time, labels, values):
    lines = [path.stem, "version=1", f"nRows={time.size}", f"nColumns={len(labels) + 1}",
             "inDegrees=no", "endheader", "\t".join(["time", *labels])]
    lines += ["\t".join(f"{v:.17g}" for v in row) for row in np.column_stack([time, values])]
    path.write_text("\n".join(lines) + "\n")


def test_external_loads_equal_opensim_tool(tmp_path, rng):
    opensim = opensim_or_skip()
    path = shared_model(GAIT)
    model = read_osim(path)
    names = [n for n, c in model.coordinates.items() if not c.locked]
    time = np.arange(60) * 0.01
    phase = rng.uniform(0, 2 * np.pi, len(names))
    frequency = rng.uniform(0.5, 2.0, len(names))
    values = np.array([model.coordinates[n].default_value for n in names]) + \
        0.3 * np.sin(2 * np.pi * frequency * time[:, None] + phase)
    write_table(tmp_path / "motion.mot", time, names, values)
    labels = [f"{side}_{kind}{axis}" for side, kinds in (("r", "vpt"), ("l", "vp"), ("p", "t"))
              for kind in kinds for axis in "xyz"]
    loads = rng.uniform(-1, 1, len(labels)) * 100 + \
        50 * np.sin(2 * np.pi * 1.3 * time[:, None] + rng.uniform(0, 6, len(labels)))
    point = [i for i, label in enumerate(labels) if label[2] == "p"]
    loads[:, point] *= 0.002  # points within a few decimetres
    write_table(tmp_path / "loads.mot", time, labels, loads)
    (tmp_path / "loads.xml").write_text(LOADS)
    (tmp_path / "setup.xml").write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><InverseDynamicsTool name="id">
<results_directory>{tmp_path}</results_directory><model_file>{path}</model_file>
<time_range>0 0.59</time_range><forces_to_exclude>Muscles</forces_to_exclude>
<external_loads_file>loads.xml</external_loads_file>
<coordinates_file>motion.mot</coordinates_file>
<lowpass_cutoff_frequency_for_coordinates>-1</lowpass_cutoff_frequency_for_coordinates>
<output_gen_force_file>id.sto</output_gen_force_file>
</InverseDynamicsTool></OpenSimDocument>""")
    opensim.Logger.removeFileSink()  # the tool logs at info level: keep opensim.log out
    assert opensim.InverseDynamicsTool(str(tmp_path / "setup.xml")).run()
    expected = read_motion(tmp_path / "id.sto")

    trajectories = coordinate_trajectories(model, read_motion(tmp_path / "motion.mot"),
                                           -1.0, 0.0, 0.59)
    np.testing.assert_allclose(trajectories.time, expected.time, atol=1e-12)
    skeleton = build_skeleton(model)
    dynamics = build_dynamics(skeleton)
    external = external_wrenches(dynamics, read_external_loads(tmp_path / "loads.xml"),
                                 trajectories.time, trajectories.values)
    assert np.abs(external).max() > 10.0
    forces = inverse_dynamics(dynamics, trajectories.values, trajectories.speeds,
                              trajectories.accelerations, external)
    without = inverse_dynamics(dynamics, trajectories.values, trajectories.speeds,
                               trajectories.accelerations)
    worst = 0.0
    for name in skeleton.coordinate_names:
        suffix = "_moment" if model.coordinates[name].motion_type == "rotational" else "_force"
        column = expected.column(name + suffix)
        worst = max(worst, np.abs(forces.of(name) - column).max())
    effect = np.abs(forces.values - without.values).max()
    print(f"external loads: {time.size} frames, max |ours - OpenSim| = {worst:.2e}, "
          f"loads change the forces by up to {effect:.0f}")
    assert effect > 10.0
    assert worst < 1e-6


def test_external_loads_identifier_must_match_three_columns(tmp_path):
    (tmp_path / "loads.mot").write_text("x\nversion=1\nendheader\ntime\tr_vx\tr_vy\n0\t1\t2\n")
    (tmp_path / "loads.xml").write_text(LOADS)
    with pytest.raises(UserError, match=r"loads.xml:\d+: ExternalForce 'right': force_identifier "
                                         r"'r_v' matches 2 columns"):
        read_external_loads(tmp_path / "loads.xml")


def test_loads_between_their_rows_are_opensims_natural_cubics():
    """ExternalForce's GCVSplineSet(3, data) without smoothing: at times
    between the data's own (non-uniform) rows and beyond its last one, every
    column as OpenSim's GCVSpline of degree 3."""
    opensim = opensim_or_skip()
    rng = np.random.default_rng(13)
    time = np.cumsum(rng.uniform(0.002, 0.006, 40))
    values = 100 * np.sin(2 * np.pi * 3.0 * time[:, None] + rng.uniform(0, 6, 3))
    data = Motion("loads", time, ("fx", "fy", "fz"), values)
    between = np.concatenate([0.5 * (time[1:] + time[:-1]), [time[-1] + 0.001]])
    ours = interpolate(data, (0, 1, 2), between)
    for column in range(3):
        spline = opensim.GCVSpline()
        spline.setDegree(3)
        for t, value in zip(time, values[:, column]):
            spline.addPoint(float(t), float(value))
        theirs = np.array([spline.calcValue(opensim.Vector(1, float(t))) for t in between])
        np.testing.assert_allclose(ours[:, column], theirs, rtol=0, atol=1e-9)


def test_external_loads_with_repeated_times_are_refused(tmp_path):
    (tmp_path / "loads.mot").write_text(
        "x\nversion=1\nendheader\ntime\tr_vx\tr_vy\tr_vz\tr_px\tr_py\tr_pz\tr_tx\tr_ty\tr_tz\t"
        "l_vx\tl_vy\tl_vz\tl_px\tl_py\tl_pz\tp_tx\tp_ty\tp_tz\n"
        + "".join(f"{t}" + "\t1" * 18 + "\n" for t in (0.0, 0.01, 0.01, 0.02)))
    (tmp_path / "loads.xml").write_text(LOADS)
    with pytest.raises(UserError, match=r"loads.mot: row 3 repeats the time 0.01 of the row "
                                         r"before"):
        read_external_loads(tmp_path / "loads.xml")
