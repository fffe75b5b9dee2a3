"""Write new muscle values into an MJCF file, changing no other byte.

An optimized MuJoCo muscle gets ``lengthrange="LT + r0 L0  LT + r1 L0"`` on its
actuator element (range kept), and ``force`` when forces were scaled: the
attribute's value is replaced in place, or added to the element when the
value came from a default class or MuJoCo computed it
(muscleopt.io.xml_edit.write_attribute_values).

Only the model's own file is edited. A muscle whose actuator is defined in an
``<include>``d file is refused with one line: the output would have to be
several files, with the includes redirected. Units: metres, newtons.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from muscleopt.errors import ModelError
from muscleopt.io.files import read_regular
from muscleopt.io.xml_edit import format_value, write_attribute_values
from muscleopt.model.description import Model

ACTUATOR_ELEMENTS = ("muscle", "general")


def _actuators_of(path: str):
    def actuators(root) -> dict[str, object]:
        """The named <muscle> and <general> elements of the file's <actuator> sections."""
        if not isinstance(root.tag, str) or root.tag != "mujoco":
            raise ModelError(f"not an MJCF model (root element is <{root.tag}>, expected "
                             "<mujoco>)", path, root.sourceline)
        found = {}
        for section in root.iter("actuator"):
            for node in section:
                if isinstance(node.tag, str) and node.tag in ACTUATOR_ELEMENTS \
                        and node.get("name") is not None:
                    found.setdefault(node.get("name"), node)
        return found
    return actuators


def lengthrange_text(muscle, optimal_length: float, tendon_length: float) -> str:
    """MuJoCo's lengthrange for L0 and LT: LT + range L0."""
    low, high = muscle.properties["range"]
    return f"{format_value(tendon_length + low * optimal_length)} " \
           f"{format_value(tendon_length + high * optimal_length)}"


def mjcf_attribute_values(model: Model, values: Mapping[str, Mapping[str, float]],
                          elements: Mapping[str, object]) -> dict[str, dict[str, str]]:
    """{actuator: {attribute: text}} for the new values of each muscle."""
    out = {}
    for name, new in values.items():
        muscle = model.muscles[name]
        attributes = {}
        if "optimal_fiber_length" in new or "tendon_slack_length" in new:
            attributes["lengthrange"] = lengthrange_text(
                muscle, new.get("optimal_fiber_length", muscle.optimal_fiber_length),
                new.get("tendon_slack_length", muscle.tendon_slack_length))
        if "max_isometric_force" in new:
            element = elements.get(name)
            if element is not None and element.tag != "muscle":
                raise ModelError("a <general> muscle's force is in gainprm and biasprm: force "
                                 "scaling writes <muscle> elements only", model.file,
                                 element.sourceline, f"<general name={name!r}>")
            attributes["force"] = format_value(new["max_isometric_force"])
        out[name] = attributes
    return out


def write_mjcf_parameters(model: Model, values: Mapping[str, Mapping[str, float]]) -> bytes:
    """The bytes of the model's file with each muscle's new values."""
    from muscleopt.io.xml import parse_xml_bytes

    path = model.file
    data = read_regular(path)
    elements = _actuators_of(path)(parse_xml_bytes(data, path).getroot())
    elsewhere = [name for name in values if name not in elements]
    if elsewhere:
        includes = [node.get("file") for node in parse_xml_bytes(data, path).getroot().iter("include")]
        where = f" (it includes {', '.join(map(str, includes))})" if includes else ""
        more = f" and {len(elsewhere) - 1} more" if len(elsewhere) > 1 else ""
        raise ModelError(f"muscle {elsewhere[0]!r}{more} is not defined in this file but in an "
                         f"included one{where}; muscleopt edits one file: move the <actuator> "
                         f"section into {Path(path).name}, or flatten the model "
                         "(mujoco.MjSpec.from_file(...).to_xml())", path)
    return write_attribute_values(data, path, _actuators_of(path),
                                  mjcf_attribute_values(model, values, elements))
