"""Write a model's new muscle parameters in the format it was read from."""
from __future__ import annotations

from typing import Mapping

from muscleopt.io.formats import format_of_model
from muscleopt.model.description import Model


def write_parameters(model: Model, values: Mapping[str, Mapping[str, float]]) -> bytes:
    """The bytes of ``model``'s file with the given muscle properties replaced
    (muscleopt.io.formats says which writer)."""
    return format_of_model(model).write(model, values)


def included_outputs(model: Model, output) -> dict:
    """{included file: its copy} that ``write_parameter_files`` writes besides
    ``output`` (MJCF models whose muscles live in included files); refuses in
    one line an output those copies cannot be written for."""
    if model.format == "mjcf":
        from muscleopt.io.formats.mjcf_write import mjcf_included_outputs
        return mjcf_included_outputs(model, output)
    return {}


def written_beside_target(model: Model) -> bool:
    """Whether the output must sit next to the target: an MJCF model whose
    muscles live in included files (their copies' includes resolve from the
    output's folder)."""
    if model.format == "mjcf":
        from muscleopt.io.formats.mjcf_write import muscles_in_included_files
        return muscles_in_included_files(model)
    return False


def write_parameter_files(model: Model, values: Mapping[str, Mapping[str, float]],
                          output) -> list:
    """(path, bytes) of every file of the output model: ``output`` first,
    then the copies of included files (``included_outputs``)."""
    if model.format == "mjcf":
        from muscleopt.io.formats.mjcf_write import write_mjcf_files
        return write_mjcf_files(model, values, output)
    return [(output, write_parameters(model, values))]
