"""MyoLeg from Rajagopal2016 against the simulators themselves (issue 22):
MuJoCo's own normalized muscle length of muscleopt's output against OpenSim
4.6's normalized fiber length at full activation (in a subprocess), at random
poses, for a subset of muscles (benchmarks/bench_transfer.py does all 80)."""
from __future__ import annotations

import numpy as np

from conftest import mujoco_or_skip, opensim_or_skip, shared_model
from test_transfer import bench_transfer

MUSCLES = ["fdl_r", "soleus_r", "gasmed_r", "vaslat_r", "recfem_r", "semimem_r", "glmax3_r",
           "tibant_l", "psoas_l", "addlong_l"]


def test_myoleg_from_rajagopal_reaches_the_floor_in_mujoco_and_opensim(myosuite_models,
                                                                       tmp_path):
    opensim_or_skip()
    mujoco = mujoco_or_skip()
    bench = bench_transfer()
    reference_path = shared_model("opensim-models/Rajagopal2016.osim")
    shipped = myosuite_models["myolegs"]
    from muscleopt.io.models import read_model
    from muscleopt.mapping.scale import scale

    result = scale(reference_path, shipped, n_eval=6, muscles=MUSCLES)
    assert sorted(m.muscle for m in result.optimized) == sorted(MUSCLES)
    output = shipped.parent / "transfer_opt.xml"
    for path, data in result.model_files(output):
        path.write_bytes(data)
    reference = read_model(reference_path)
    poses = bench.random_poses(reference, bench.shared_coordinates(
        reference, mujoco.MjModel.from_xml_path(str(shipped))), 80, seed=7)
    results, used = bench.compare(reference_path, {"shipped": shipped, "output": output}, poses,
                                  MUSCLES)
    assert min(used.values()) >= 30
    for name in MUSCLES:
        floor, ours, before = (results[k][name] for k in ("floor", "output", "shipped"))
        # Not fitted on these poses (a grid of 6 a coordinate): within 0.01 of the
        # best any (L0, LT) reaches on them, and far better than MyoLeg as shipped.
        assert floor <= ours <= floor + 0.01, (name, ours, floor)
    assert np.median([results["output"][n] for n in MUSCLES]) < 0.015
    assert np.median([results["shipped"][n] for n in MUSCLES]) > 0.05
    assert results["output"]["fdl_r"] < 0.01 < 0.2 < results["shipped"]["fdl_r"]
