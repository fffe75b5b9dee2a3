"""Write new muscle parameter values into an existing .osim file, changing
nothing else: every other byte, comment and piece of formatting is kept.

The file is parsed (safely) only to find the muscles; the edit is made on the
original bytes by muscleopt.io.xml_edit, which locates each element by its
byte offsets. A value the muscle takes from the file's ``<defaults>`` (it has
no element of its own) is written as a new element of the muscle, which
OpenSim then reads instead of the default.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from muscleopt.errors import ModelError
from muscleopt.io.xml_edit import format_value, write_child_values

__all__ = ["format_value", "write_osim_parameters", "write_osim_model"]


def _muscles_of(path: str):
    def muscles(root) -> dict[str, object]:
        """The objects of <Model><ForceSet><objects> by name."""
        if not isinstance(root.tag, str) or root.tag != "OpenSimDocument":
            raise ModelError(f"not an OpenSim model (root element is <{root.tag}>, expected "
                             "<OpenSimDocument>)", path, root.sourceline)
        model = root.find("Model")
        if model is None:
            raise ModelError("no <Model> element to write into", path, root.sourceline)
        force_set = model.find("ForceSet")
        if force_set is None:
            raise ModelError("the model has no <ForceSet>, so no muscles to write into", path,
                             model.sourceline, f"<Model name={model.get('name')!r}>")
        objects = force_set.find("objects")
        return {node.get("name"): node for node in (objects if objects is not None else ())
                if isinstance(node.tag, str) and node.get("name") is not None}
    return muscles


def write_osim_parameters(path, values: Mapping[str, Mapping[str, float]]) -> bytes:
    """The bytes of the .osim file at ``path`` with, for each muscle name in
    ``values``, its properties {tag: value} replaced (or added, when the
    muscle took them from ``<defaults>``)."""
    path = str(path)
    return write_child_values(Path(path).read_bytes(), path, _muscles_of(path), values)


def write_osim_model(model, values: Mapping[str, Mapping[str, float]]) -> bytes:
    """``write_osim_parameters`` of the file ``model`` was read from."""
    return write_osim_parameters(model.file, values)
