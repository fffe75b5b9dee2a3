"""OpenSim 4.6's passive joint moments at given poses (tests only), in a
subprocess: the models' <defaults> are process-wide in OpenSim.

Per pose: the coordinates set (couplers assembled), every muscle's activation
set to 0 (each type clamps it as it does), ``equilibrateMuscles``, then per
muscle ``getPassiveFiberForceAlongTendon`` (realized to Dynamics) and
``computeMomentArm`` about each coordinate."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

_SCRIPT = r"""
import sys
import numpy as np
import opensim
opensim.Logger.setLevelString("error")
path, poses_file, out_file, rigid = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4] == "1"
data = np.load(poses_file)
names = [str(n) for n in data["names"]]
values = data["values"]
about = [str(n) for n in data["about"]]
model = opensim.Model(path)
if rigid:
    for i in range(model.getMuscles().getSize()):
        model.getMuscles().get(i).set_ignore_tendon_compliance(True)
state = model.initSystem()
coordinates = model.getCoordinateSet()
muscles = model.getMuscles()
muscle_names = [muscles.get(i).getName() for i in range(muscles.getSize())]
all_coordinates = [coordinates.get(i).getName() for i in range(coordinates.getSize())]
count = values.shape[0]
read_back = np.empty((count, len(all_coordinates)))
forces = np.empty((count, len(muscle_names)))
fibers = np.empty((count, len(muscle_names)))
with_damping = np.empty((count, len(muscle_names)))
arms = np.empty((count, len(muscle_names), len(about)))
for p in range(count):
    for c, name in enumerate(names):
        coordinates.get(name).setValue(state, float(values[p, c]), False)
    if model.getConstraintSet().getSize() > 0:
        model.assemble(state)
    for m in range(muscles.getSize()):
        muscles.get(m).setActivation(state, 0.0)
    model.equilibrateMuscles(state)
    model.realizeDynamics(state)
    for c, name in enumerate(all_coordinates):
        read_back[p, c] = coordinates.get(name).getValue(state)
    for m in range(muscles.getSize()):
        muscle = muscles.get(m)
        # The elastic part: getPassiveFiberForceAlongTendon adds Millard's
        # fiber damping at the velocity the equilibrium's residual leaves.
        forces[p, m] = (muscle.getPassiveForceMultiplier(state) * muscle.getMaxIsometricForce()
                        * muscle.getCosPennationAngle(state))
        with_damping[p, m] = muscle.getPassiveFiberForceAlongTendon(state)
        fibers[p, m] = muscle.getNormalizedFiberLength(state)
        for c, name in enumerate(about):
            arms[p, m, c] = muscle.computeMomentArm(state, coordinates.get(name))
np.savez(out_file, coordinates=np.array(all_coordinates), read_back=read_back,
         muscles=np.array(muscle_names), forces=forces, normalized_fiber_lengths=fibers,
         with_damping=with_damping, moment_arms=arms)
"""


def opensim_passive(path, poses: dict, about, folder: Path, rigid_tendon: bool = False,
                    timeout: float = 600.0) -> dict:
    """{'coordinates', 'read_back' (P, n), 'muscles', 'forces' (P, M),
    'normalized_fiber_lengths' (P, M),
    'moment_arms' (P, M, C), 'moments' (P, C)} from OpenSim 4.6."""
    names = list(poses)
    poses_file, out_file = folder / "poses.npz", folder / "opensim_passive.npz"
    np.savez(poses_file, names=np.array(names), about=np.array(list(about)),
             values=np.column_stack([np.asarray(poses[n], dtype=float) for n in names]))
    done = subprocess.run([sys.executable, "-c", _SCRIPT, str(Path(path).resolve()), str(poses_file),
                           str(out_file), "1" if rigid_tendon else "0"],
                          cwd=folder, capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        raise RuntimeError(f"OpenSim subprocess failed ({done.returncode}): {done.stderr[-2000:]}")
    with np.load(out_file) as result:
        found = {key: result[key] for key in result.files}
    found["coordinates"] = [str(n) for n in found["coordinates"]]
    found["muscles"] = [str(n) for n in found["muscles"]]
    found["moments"] = np.einsum("pm,pmc->pc", found["forces"], found["moment_arms"])
    return found
