"""Write muscleopt/calibrate/data/silder2007.csv from the digitized .mat of
stanfordnmbl/PassiveMuscleForceCalibration (../shared/data/passive-moments).

    python benchmarks/make_silder2007.py [MAT] [OUT]

PassiveM{1..3} are the hip, knee and ankle passive moments (N m) and
JAngles{1..3} the joint angles of each sample (degrees); columns 1, 3 and 4
are hip flexion, knee angle and ankle angle. As Uhlrich et al.'s
loadSilderPassiveMoments, they map unchanged (same signs) onto the right
leg's hip_flexion_r, knee_angle_r and ankle_angle_r, and each sample gives
the moment of the joint that was moved (the others are left empty)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import scipy.io

REPO = Path(__file__).resolve().parents[1]
MAT = REPO.parent / "shared" / "data" / "passive-moments" / "DigitizedPassiveMoments_Silder2007.mat"
OUT = REPO / "muscleopt" / "calibrate" / "data" / "silder2007.csv"
COORDINATES = ("hip_flexion_r", "knee_angle_r", "ankle_angle_r")
HEADER = """\
# Passive sagittal joint moments of healthy adults, digitized from Silder, Whittington,
# Heiderscheit & Thelen 2007, J Biomech 40:2628-2635, as distributed with
# stanfordnmbl/PassiveMuscleForceCalibration (Apache-2.0; Uhlrich, Jackson, Seth,
# Kolesar & Delp 2022, Sci Rep 12:9842). Angles in degrees, moments in N m; signs as
# OpenSim's hip_flexion_r, knee_angle_r (flexion positive) and ankle_angle_r
# (dorsiflexion positive). Each row moves one joint and gives its moment only.
"""


def rows(mat: Path):
    data = scipy.io.loadmat(str(mat))
    for joint, (moments, angles) in enumerate(zip(data["PassiveM"].ravel(), data["JAngles"].ravel())):
        for moment, pose in zip(np.ravel(moments), angles[:, [0, 2, 3]]):
            cells = [repr(float(a)) for a in pose] + [""] * 3
            cells[3 + joint] = repr(float(moment))
            yield cells


def main(argv) -> None:
    mat = Path(argv[1]) if len(argv) > 1 else MAT
    out = Path(argv[2]) if len(argv) > 2 else OUT
    header = ",".join(COORDINATES + tuple(f"moment_{c}" for c in COORDINATES))
    text = HEADER + header + "\n" + "".join(",".join(r) + "\n" for r in rows(mat))
    out.write_text(text)
    print(f"wrote {out} ({text.count(chr(10)) - HEADER.count(chr(10)) - 1} samples)")


if __name__ == "__main__":
    main(sys.argv)
