"""Hostile inputs for tests/test_hostile.py (and benchmarks/fuzz.py): each
made from the sample models by code, small on disk (large ones are sparse or
made in a temporary folder and deleted with it)."""
from __future__ import annotations

import os
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_models"
LEG_REFERENCE = SAMPLES / "leg_reference.osim"
LEG_TARGET = SAMPLES / "leg_target.osim"
ARM_REFERENCE = SAMPLES / "arm_reference.urdf"


def _muscle_span(text: str, name: str) -> tuple[int, int]:
    start = text.index(f'Muscle name="{name}">')
    start = text.rindex("<", 0, start)
    tag = text[start + 1:text.index(" ", start)]
    end = text.index(f"</{tag}>", start) + len(f"</{tag}>")
    return start, end


def many_path_points(folder: Path, count: int = 30_000, muscle: str = "semimem_r") -> Path:
    """The leg reference with ``count`` path points on one muscle (~5 MB for 30 000)."""
    text = LEG_REFERENCE.read_text()
    start, end = _muscle_span(text, muscle)
    body = text[start:end]
    first = re.search(r"<PathPoint name=\"[^\"]*\">.*?</PathPoint>", body, re.S).group(0)
    points = "".join(first.replace(f'name="{muscle}-P1"', f'name="{muscle}-X{i}"')
                     for i in range(count))
    body = body.replace(first, first + points, 1)
    path = folder / f"{muscle}_{count}_points.osim"
    path.write_text(text[:start] + body + text[end:])
    return path


def many_elements(folder: Path, count: int = 1_100_000) -> Path:
    """A model with ``count`` junk elements inside <Model> (4 bytes each)."""
    text = LEG_REFERENCE.read_text()
    at = text.index("<ForceSet")
    path = folder / "junk_elements.osim"
    with open(path, "w") as stream:
        stream.write(text[:at])
        stream.write("<j/>" * count)
        stream.write(text[at:])
    return path


def huge_sparse_model(folder: Path, size: int = 200 * 1024 * 1024) -> Path:
    """A 200 MB .osim that takes no disk: the leg reference then a hole."""
    path = folder / "huge.osim"
    path.write_bytes(LEG_REFERENCE.read_bytes())
    os.truncate(path, size)
    return path


def poses_rows(folder: Path, rows: int, name: str = "poses.csv") -> Path:
    """``rows`` valid poses of the leg's knee and hip (cycling over a few values)."""
    path = folder / name
    pattern = "".join(f"{-0.2 * (i % 10):.1f},{0.1 * (i % 7):.1f}\n" for i in range(70))
    with open(path, "w") as stream:
        stream.write("knee_angle_r,hip_flexion_r\n")
        stream.write(pattern * (rows // 70))
        stream.write("".join(pattern.splitlines(keepends=True)[:rows % 70]))
    return path


def replaced(folder: Path, name: str, source: Path, *pairs: tuple[str, str], count: int = 1) -> Path:
    """``source`` with each (old, new) replaced (``count`` times; -1 for all)."""
    text = source.read_text()
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new, count)
    path = folder / name
    path.write_text(text)
    return path


def renamed_muscles(folder: Path) -> Path:
    """The leg target with every muscle renamed (no name in common with the reference)."""
    text = re.sub(r'(Muscle name=")', r"\1renamed_", LEG_TARGET.read_text())
    path = folder / "renamed_target.osim"
    path.write_text(text)
    return path


def no_muscles(folder: Path) -> Path:
    """The leg reference with an empty <ForceSet>."""
    text = LEG_REFERENCE.read_text()
    start = text.index("<objects>", text.index("<ForceSet"))
    end = text.index("</ForceSet>")
    path = folder / "no_muscles.osim"
    path.write_text(text[:start] + "<objects />\n\t\t\t<groups />\n\t\t" + text[end:])
    return path


SETUP = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="30000">
{tools}</OpenSimDocument>
"""
TOOL = """\t<MuscleOptimizeTool name="leg">
\t\t<model>{target}</model>
\t\t<reference_model>{reference}</reference_model>
\t\t<MuscleOptimizer>
\t\t\t<n_evaluation_points>2</n_evaluation_points>
\t\t\t<output_model_file>{output}</output_model_file>
\t\t</MuscleOptimizer>
\t</MuscleOptimizeTool>
"""


def setup_file(folder: Path, output: str = "out.osim", tools: int = 1) -> Path:
    path = folder / "setup.xml"
    tool = TOOL.format(target=LEG_TARGET, reference=LEG_REFERENCE, output=output)
    path.write_text(SETUP.format(tools=tool * tools))
    return path


LEG_COORDINATES = ("pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_ty",
                   "pelvis_tz", "hip_flexion_r", "hip_adduction_r", "hip_rotation_r",
                   "knee_angle_r", "ankle_angle_r")


def leg_motion(folder: Path, rows: int = 41, name: str = "motion.mot", columns=LEG_COORDINATES,
               value=None, labels=None) -> Path:
    """A smooth motion of the leg reference over 0..1 s (radians, every
    coordinate as an IK file has them); ``value(row, column)`` overrides a
    value as text; ``labels`` the column labels after time."""
    import math

    path = folder / name
    labels = labels if labels is not None else columns
    lines = [f"leg motion\nversion=1\nnRows={rows}\nnColumns={len(labels) + 1}\ninDegrees=no\n"
             "endheader\n", "\t".join(("time", *labels)) + "\n"]
    for row in range(rows):
        t = row / max(rows - 1, 1)
        values = []
        for column, coordinate in enumerate(columns):
            number = {"hip_flexion_r": 0.3 + 0.3 * math.sin(2 * math.pi * t),
                      "knee_angle_r": -0.6 + 0.4 * math.sin(2 * math.pi * t),
                      "ankle_angle_r": 0.1 * math.cos(2 * math.pi * t),
                      "pelvis_ty": 0.93}.get(coordinate, 0.0)
            given = value(row, column) if value is not None else None
            values.append(given if given is not None else f"{number:.10f}")
        lines.append("\t".join((f"{t:.8f}", *values)) + "\n")
    path.write_text("".join(lines))
    return path


FORCES_SETUP = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
\t<AnalyzeTool name="{name}">
\t\t<model_file>{model}</model_file>
\t\t<results_directory>{results}</results_directory>
{tool}\t\t<AnalysisSet name="Analyses">
\t\t\t<objects>
\t\t\t\t<StaticOptimization name="StaticOptimization">
{analysis}\t\t\t\t\t<activation_exponent>2</activation_exponent>
\t\t\t\t</StaticOptimization>
\t\t\t</objects>
\t\t</AnalysisSet>
\t\t<coordinates_file>{motion}</coordinates_file>
\t</AnalyzeTool>
</OpenSimDocument>
"""


def forces_setup(folder: Path, name: str = "leg", motion: str = "motion.mot",
                 results: str = "res", tool: dict | None = None, analysis: dict | None = None,
                 file: str = "setup.xml", model: Path | None = None) -> Path:
    """An AnalyzeTool setup for the leg reference (its copy in the test)
    with ``tool`` and ``analysis`` fields {tag: text}; the motion and the
    results folder relative to the setup."""
    def fields(values, indent):
        return "".join(f"{indent}<{tag}>{text}</{tag}>\n" for tag, text in (values or {}).items())

    path = folder / file
    path.write_text(FORCES_SETUP.format(name=name, model=model or LEG_REFERENCE, results=results,
                                        motion=motion, tool=fields(tool, "\t\t"),
                                        analysis=fields(analysis, "\t\t\t\t\t")))
    return path
