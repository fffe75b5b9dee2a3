"""Passive joint moments against OpenSim 4.6 (in a subprocess) at Silder et
al.'s poses, on the two models of Uhlrich et al.'s calibration."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import SHARED_MODELS, opensim_or_skip
from opensim_passive import opensim_passive

from muscleopt.calibrate.passive import (passive_fiber_forces, passive_geometry,
                                         passive_moments)
from muscleopt.io.models import read_model

PASSIVE_DATA = SHARED_MODELS.parent / "data" / "passive-moments"
COORDINATES = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
MODELS = ("Rajagopal_modifiedAbductors.osim", "LaiUhlrich2022.osim")


def shared_passive(name: str):
    path = PASSIVE_DATA / name
    if not path.exists():
        pytest.skip(f"{path} is not here (the passive-moment data live in ../shared/data)")
    return path


def silder_poses(step: int) -> dict[str, np.ndarray]:
    """Every ``step``-th pose of the .mat (JAngles columns 1, 3, 4, degrees), radians."""
    import scipy.io

    data = scipy.io.loadmat(shared_passive("DigitizedPassiveMoments_Silder2007.mat"))
    angles = np.vstack([block[:, [0, 2, 3]] for block in data["JAngles"].ravel()])[::step]
    return {name: np.deg2rad(angles[:, k]) for k, name in enumerate(COORDINATES)}


def _compare(path, poses, folder, rigid_tendon):
    opensim_or_skip()
    model = read_model(path)
    found = opensim_passive(path, poses, COORDINATES, folder, rigid_tendon=rigid_tendon)
    # OpenSim's assembler moves coordinates at a range limit (knee 0) inwards:
    # compare at the coordinates it read back.
    dependents = {c.dependent for c in model.couplers}
    read_back = {name: found["read_back"][:, i] for i, name in enumerate(found["coordinates"])
                 if name not in dependents and not model.coordinates[name].locked}
    geometry = passive_geometry(model, read_back, COORDINATES)
    forces = passive_fiber_forces(model, geometry, rigid_tendon=rigid_tendon)
    moments = passive_moments(geometry, forces)
    # Muscles left out (they span none of the three coordinates) add nothing in OpenSim.
    others = [m for m, name in enumerate(found["muscles"]) if name not in geometry.muscles]
    assert np.all(np.einsum("pm,pmc->pc", found["forces"][:, others],
                            found["moment_arms"][:, others]) == 0.0)
    error = np.abs(moments - found["moments"])
    scale = np.abs(found["moments"]).max()
    print(f"{path.name} rigid={rigid_tendon}: {len(error)} poses, max |M| {scale:.1f} N m, "
          f"max error {error.max():.2e} N m")
    assert scale > 10.0  # the poses do stretch the muscles
    return error


@pytest.mark.parametrize("name", MODELS)
def test_passive_moments_equal_opensim(name, tmp_path):
    """Compliant tendons as the models have them, every 12th data pose (90): within
    1e-6 N m (measured 1.8e-8)."""
    error = _compare(shared_passive(name), silder_poses(12), tmp_path, rigid_tendon=False)
    assert error.max() < 1e-6


def test_rigid_tendon_passive_moments_equal_opensim(tmp_path):
    """--rigid-tendon is OpenSim with ignore_tendon_compliance set on every muscle."""
    error = _compare(shared_passive("LaiUhlrich2022.osim"), silder_poses(40), tmp_path,
                     rigid_tendon=True)
    assert error.max() < 1e-6


def test_thelen_and_millard_passive_moments_equal_opensim(tmp_path, rng):
    """The sample leg (Thelen2003 and Millard2012 muscles, no ../shared needed) at
    random poses of hip, knee and ankle."""
    from conftest import SAMPLE_MODELS

    path = SAMPLE_MODELS / "leg_reference.osim"
    model = read_model(path)
    poses = {name: rng.uniform(*model.coordinates[name].range, size=40) for name in COORDINATES}
    error = _compare(path, poses, tmp_path, rigid_tendon=False)
    assert error.max() < 1e-6


def test_opensim_loads_the_calibrated_model_and_agrees(tmp_path):
    """The written model in OpenSim 4.6: its passive moments at the data's poses
    are muscleopt's after the fit (compliant tendons; a muscle whose
    FiberForceLengthCurve was missing gets one OpenSim reads)."""
    import sys

    from conftest import SAMPLE_MODELS
    from muscleopt.calibrate.fit import CalibrationSettings, calibrate
    from muscleopt.calibrate.write import calibrated_osim

    sys.path.insert(0, str(SAMPLE_MODELS.parent / "tests"))
    from test_calibrate import leg_data

    opensim_or_skip()
    text = (SAMPLE_MODELS / "leg_reference.osim").read_text()
    start = text.index("<FiberForceLengthCurve", text.index('name="tib_ant_r"'))
    end = text.index("</FiberForceLengthCurve>", start) + len("</FiberForceLengthCurve>")
    (tmp_path / "leg.osim").write_text(text[:start] + text[end:])
    model = read_model(tmp_path / "leg.osim")
    _, data = leg_data(count=30, rigid_tendon=False)
    result = calibrate(model, data, CalibrationSettings(max_evaluations=15))
    assert result.final["tib_ant_r"]["strain_at_zero_force"] != 0.0
    out = tmp_path / "leg_calibrated.osim"
    out.write_bytes(calibrated_osim(result))
    found = opensim_passive(out, data.poses, COORDINATES, tmp_path)
    error = np.abs(found["moments"] - result.after)
    print(f"calibrated leg in OpenSim: max error {error.max():.2e} N m over {len(error)} poses")
    assert np.abs(found["moments"] - result.before).max() > 1.0  # the fit changed something
    assert error.max() < 1e-6
