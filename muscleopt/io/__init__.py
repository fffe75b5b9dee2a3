"""Reading and writing model files (.osim 3.x/4.x, URDF) and tables."""
from muscleopt.io.osim import read_osim
from muscleopt.io.models import read_model

__all__ = ["read_osim", "read_model"]
