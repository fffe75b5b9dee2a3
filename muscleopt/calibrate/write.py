"""The calibrated model: the original .osim bytes with only the fitted
values changed (muscleopt.io.xml_edit). A value in a curve element (Millard's
FiberForceLengthCurve) is written there; where the muscle has no such
element it is inserted as OpenSim writes an object property, holding the
fitted values. Values that did not change are left as they are written.

Units: as in the model (metres).
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from muscleopt.calibrate.fit import CalibrationResult, parameters_of
from muscleopt.errors import UserError
from muscleopt.io.formats.osim_write import _muscles_of
from muscleopt.io.xml_edit import insert_child_elements, write_child_values


def _curves_of(path: str, tag: str):
    muscles = _muscles_of(path)

    def curves(root) -> dict[str, object]:
        found = {}
        for name, muscle in muscles(root).items():
            child = next((c for c in muscle if c.tag == tag), None)
            if child is not None:
                found[name] = child
        return found
    return curves


def changed_values(result: CalibrationResult) -> dict[str, dict[tuple[str | None, str], float]]:
    """muscle -> {(curve element or None, tag): value} of the values the fit changed."""
    changed: dict = {}
    for muscle in result.muscles:
        for parameter in parameters_of(result.model.muscles[muscle],
                                       result.settings.fit_tendon_slack):
            value = result.final[muscle][parameter.tag]
            if value != result.start[muscle][parameter.tag]:
                changed.setdefault(muscle, {})[(parameter.curve, parameter.tag)] = value
    return changed


def calibrated_osim(result: CalibrationResult) -> bytes:
    """The bytes of the calibrated .osim file."""
    model = result.model
    if not model.format.startswith("osim"):
        raise UserError(f"{model.file}: writing a calibrated model is built for OpenSim .osim "
                        "files only")
    path = str(model.file)
    data = Path(path).read_bytes()
    changed = changed_values(result)
    direct = {m: {tag: v for (curve, tag), v in values.items() if curve is None}
              for m, values in changed.items()}
    direct = {m: v for m, v in direct.items() if v}
    if direct:
        data = write_child_values(data, path, _muscles_of(path), direct)
    by_curve: dict[str, dict[str, dict[str, float]]] = {}
    for m, values in changed.items():
        for (curve, tag), value in values.items():
            if curve is not None:
                by_curve.setdefault(curve, {}).setdefault(m, {})[tag] = value
    for curve, values in by_curve.items():
        present = set(_curves_of(path, curve)(_root(data, path)))
        absent = {m: (curve, tags) for m, tags in values.items() if m not in present}
        if absent:
            data = insert_child_elements(data, path, _muscles_of(path), absent)
        kept: Mapping = {m: tags for m, tags in values.items() if m in present}
        if kept:
            data = write_child_values(data, path, _curves_of(path, curve), kept,
                                      what=f"{curve} elements")
    return data


def _root(data: bytes, path: str):
    from muscleopt.io.xml import parse_xml_bytes

    return parse_xml_bytes(data, path).getroot()
