"""Reading and writing model files (.osim 3.x/4.x, URDF) and tables."""
from __future__ import annotations

__all__ = ["read_osim", "read_model"]


def __getattr__(name: str):
    # Imported on first use: `muscleopt --help` and a refused output need neither
    # numpy nor Pinocchio.
    if name == "read_osim":
        from muscleopt.io.formats.osim import read_osim
        return read_osim
    if name == "read_model":
        from muscleopt.io.models import read_model
        return read_model
    raise AttributeError(f"module 'muscleopt.io' has no attribute {name!r}")
