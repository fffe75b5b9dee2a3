"""The OpenSim MuscleOptimizer plugin's setup file (<MuscleOptimizeTool>):
read it to run the same job, write one from a run's settings.

Paths in the file are relative to the setup file; empty or ALL coordinates
and muscles mean all of them. Four elements are muscleopt's own, in
<MuscleOptimizer>, so that a setup holds every ScaleSettings field:
<sampling> (auto, grid or sobol) and <max_poses>, the pose design (README
"Pose designs"), <activation> of the reference's equilibrium and
<fiber_range> (two numbers, LO HI). The plugin ignores them (OpenSim reads
only the elements it knows); without them a setup runs auto with the default
budget, at activation 1, with no fiber range.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape

from muscleopt.errors import ModelError
from muscleopt.io.xml import child_integer, child_number, child_numbers, parse_xml, value_text
from muscleopt.mapping.settings import DEFAULT_MAX_POSES, ScaleSettings, SettingError

# The setup file's element for each ScaleSettings field it can hold.
ELEMENTS = {"n_eval": "n_evaluation_points", "min_increment": "min_degrees_increment",
            "muscles": "muscles", "coordinates": "coordinates", "sampling": "sampling",
            "max_poses": "max_poses", "activation": "activation", "fiber_range": "fiber_range"}


@dataclass(frozen=True)
class MuscleOptimizeSetup:
    name: str
    model: Path
    reference_model: Path
    settings: ScaleSettings
    output_model_file: Path | None


def _names(text: str | None) -> list[str] | None:
    names = (text or "").split()
    if not names or any(n.upper() == "ALL" for n in names):
        return None
    return names


def read_setup(path) -> MuscleOptimizeSetup:
    path = Path(path)
    root = parse_xml(path).getroot()
    tools = [root] if root.tag == "MuscleOptimizeTool" else root.findall("MuscleOptimizeTool")
    if len(tools) > 1:
        raise ModelError(f"{len(tools)} <MuscleOptimizeTool> elements; a setup file holds one "
                         "run (this is the second)", str(path), tools[1].sourceline)
    tool = tools[0] if tools else None
    if tool is None:
        raise ModelError("not a MuscleOptimizeTool setup file (no <MuscleOptimizeTool>)",
                         str(path), root.sourceline)
    optimizer = tool.find("MuscleOptimizer")
    holder = optimizer if optimizer is not None else tool
    base = path.parent

    def text(element, tag):
        node = element.find(tag)
        return None if node is None else value_text(node, str(path))

    def required_path(tag):
        value = text(tool, tag)
        if value is None:
            node = tool.find(tag)
            raise ModelError(f"<{tag}> is missing or empty", str(path),
                             (node if node is not None else tool).sourceline)
        return base / value

    def line(tag):
        node = holder.find(tag)
        return (node if node is not None else holder).sourceline

    def integer(tag, default):
        return child_integer(holder, tag, default, str(path))

    def numbers(tag, count):
        return child_numbers(holder, tag, count, None, str(path))

    n_eval = integer("n_evaluation_points", 10)
    activation = numbers("activation", 1)
    increment_text = text(holder, "min_degrees_increment")
    increment = child_number(holder, "min_degrees_increment", None, str(path))
    try:
        # 0 (the plugin's default) means no minimum increment.
        settings = ScaleSettings(n_eval=n_eval,
                                 min_increment=math.radians(increment) if increment else None,
                                 muscles=_names(text(holder, "muscles")),
                                 coordinates=_names(text(holder, "coordinates")),
                                 sampling=text(holder, "sampling") or "auto",
                                 max_poses=integer("max_poses", DEFAULT_MAX_POSES),
                                 activation=activation[0] if activation else 1.0,
                                 fiber_range=numbers("fiber_range", 2))
    except SettingError as error:
        tag = ELEMENTS.get(error.field, error.field)
        shown = increment_text if error.field == "min_increment" else None
        raise ModelError(error.say(f"<{tag}>", shown), str(path), line(tag)) from None
    output = text(holder, "output_model_file")
    return MuscleOptimizeSetup(tool.get("name", ""), required_path("model"),
                         required_path("reference_model"), settings,
                         base / output if output else None)


def setup_bytes(result, setup_path, output_path) -> bytes:
    """A MuscleOptimizeTool setup file that reproduces ``result``'s run."""
    folder = Path(setup_path).parent.resolve()

    def relative(path) -> str:
        return escape(os.path.relpath(Path(path).resolve(), folder))

    settings = result.settings
    increment = ("" if settings.min_increment is None
                 else f"\t\t\t<min_degrees_increment>{math.degrees(settings.min_increment):.12g}"
                      "</min_degrees_increment>\n")
    fiber_range = ("" if settings.fiber_range is None
                   else "\t\t\t<fiber_range>{!r} {!r}</fiber_range>\n".format(*settings.fiber_range))
    return (
        '<?xml version="1.0" encoding="UTF-8" ?>\n'
        '<OpenSimDocument Version="30000">\n'
        f'\t<MuscleOptimizeTool name="{escape(Path(result.target.file).stem)}_optimized">\n'
        f"\t\t<model>{relative(result.target.file)}</model>\n"
        f"\t\t<reference_model>{relative(result.reference.file)}</reference_model>\n"
        "\t\t<MuscleOptimizer>\n"
        "\t\t\t<apply>true</apply>\n"
        f"\t\t\t<coordinates>{escape(' '.join(settings.coordinates or ['ALL']))}</coordinates>\n"
        f"\t\t\t<muscles>{escape(' '.join(settings.muscles or ['ALL']))}</muscles>\n"
        f"\t\t\t<n_evaluation_points>{settings.n_eval}</n_evaluation_points>\n"
        f"{increment}"
        f"\t\t\t<sampling>{settings.sampling}</sampling>\n"
        f"\t\t\t<max_poses>{settings.max_poses}</max_poses>\n"
        f"\t\t\t<activation>{settings.activation!r}</activation>\n"
        f"{fiber_range}"
        f"\t\t\t<output_model_file>{relative(output_path)}</output_model_file>\n"
        "\t\t</MuscleOptimizer>\n"
        "\t</MuscleOptimizeTool>\n"
        "</OpenSimDocument>\n").encode()
