"""Read a model of any supported format by its file name."""
from __future__ import annotations

from pathlib import Path

from muscleopt.errors import UserError
from muscleopt.model.description import Model


def read_model(path, muscles=None) -> Model:
    """Read a .osim model (or a URDF with muscles, where supported)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".osim" or suffix == ".xml":
        from muscleopt.io.osim import read_osim
        if muscles is not None:
            raise UserError(f"{path}: --muscles-file applies to URDF models only")
        return read_osim(path)
    if suffix == ".urdf":
        from muscleopt.io import urdf
        return urdf.read_urdf(path, muscles)
    raise UserError(f"{path}: unknown model format (expected .osim or .urdf)")
