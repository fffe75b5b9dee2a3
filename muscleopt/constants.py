"""Numerical constants shared by several layers, each defined once (OpenSim's
and Simbody's names where they come from there)."""
from __future__ import annotations

import numpy as np

# SimTK::Eps: machine epsilon of a double.
EPS = float(np.finfo(float).eps)
# SimmMacros.h ROUNDOFF_ERROR (EQUAL_WITHIN_ERROR; a tendon shorter than this is no tendon).
ROUNDOFF_ERROR = 2e-13
# No value in a model (metres, radians, newtons) is this large; larger ones are
# mistakes, and would overflow the geometry into inf and NaN.
MAX_MAGNITUDE = 1e10
# Poses per block of kinematics (paths, sampling, moment arms): bounds the
# (joints x poses x 3 x 3) arrays.
CHUNK = 4096
