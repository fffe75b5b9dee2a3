"""Write a model's new muscle parameters in the format it was read from."""
from __future__ import annotations

from typing import Mapping

from muscleopt.errors import UserError
from muscleopt.model.description import Model


def write_parameters(model: Model, values: Mapping[str, Mapping[str, float]]) -> bytes:
    """The bytes of ``model``'s file with the given muscle properties replaced."""
    if model.format.startswith("osim"):
        from muscleopt.io.osim_write import write_osim_parameters
        return write_osim_parameters(model.file, values)
    if model.format == "urdf":
        from muscleopt.io.urdf import write_urdf_parameters
        return write_urdf_parameters(model, values)
    raise UserError(f"{model.file}: cannot write models of format {model.format}")
