"""OpenSim ExternalLoads files: ExternalForce elements and their data file.

As OpenSim 4.6 (Simulation/Model/ExternalLoads.cpp, ExternalForce.cpp): the
data file (``<datafile>``: first as given from the working directory — a
tool's setup folder while the tool runs —, else relative to the XML file)
holds columns whose
labels start with each force's ``force_identifier``, ``point_identifier``
and ``torque_identifier`` — exactly three each. Each column is interpolated
over time by a natural cubic spline (GCVSpline of degree 3 without
smoothing; piecewise linear below four rows, constant for one). The force
and the torque are expressed in ``force_expressed_in_body``, the point in
``point_expressed_in_body``; both are applied to ``applied_to_body`` (at its
origin when no point is given). A force with ``appliesForce`` false (3.x
``isDisabled`` true) does not act.

Units: N, m, N m, s.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from muscleopt.errors import UserError
from muscleopt.io.motion import read_motion
from muscleopt.io.xml import child_value, document_element, parse_xml
from muscleopt.model.external_loads import ExternalForce, ExternalLoads
from muscleopt.model.motion import Motion


def _columns(data: Motion, identifier: str | None, what: str, where: str) -> tuple[int, ...]:
    if not identifier:
        return ()
    found = tuple(i for i, label in enumerate(data.labels) if label.startswith(identifier))
    if len(found) != 3:
        raise UserError(f"{where}: {what} {identifier!r} matches {len(found)} columns of "
                        f"{data.file}, not 3")
    return found


def _body(name: str | None) -> str:
    """OpenSim names the ground 'ground' in 4.x files; paths like /bodyset/x are x."""
    if not name:
        return "ground"
    return name.strip().rstrip("/").split("/")[-1]


def _holder_and_datafile(path: Path, working_directory):
    root = parse_xml(path).getroot()
    holder = document_element(root, "ExternalLoads", str(path),
                              "an external loads file is an OpenSim ExternalLoads")
    datafile = child_value(holder, "datafile", str(path))
    if datafile is None:
        raise UserError(f"{path}:{holder.sourceline}: <ExternalLoads> has no <datafile>")
    first = Path(working_directory) / datafile if working_directory is not None else None
    return holder, (first if first is not None and first.is_file() else path.parent / datafile)


def external_loads_datafile(path, working_directory=None) -> Path:
    """The data file ``read_external_loads`` reads for the loads file ``path``."""
    return _holder_and_datafile(Path(path), working_directory)[1]


def read_external_loads(path, working_directory=None) -> ExternalLoads:
    """``working_directory``: where OpenSim looks for the datafile first
    (the tool's setup folder); the loads file's folder otherwise."""
    path = Path(path)
    holder, datafile = _holder_and_datafile(path, working_directory)

    def text(element, tag):
        return child_value(element, tag, str(path))

    data = read_motion(datafile)
    repeated = np.flatnonzero(np.diff(data.time) <= 0)
    if repeated.size:
        row = int(repeated[0]) + 2
        raise UserError(f"{data.file}: row {row} repeats the time {data.time[row - 1]:g} of the "
                        "row before (ExternalForce's splines need increasing times)")
    forces = []
    objects = holder.find("objects")
    for node in (objects if objects is not None else []):
        if node.tag != "ExternalForce":
            continue
        if (text(node, "appliesForce") or "true").lower() == "false" or \
                (text(node, "isDisabled") or "false").lower() == "true":
            continue
        where = f"{path}:{node.sourceline}: ExternalForce {node.get('name')!r}"
        applied = text(node, "applied_to_body")
        if applied is None:
            raise UserError(f"{where}: no <applied_to_body>")
        force_id = text(node, "force_identifier")
        point_id = text(node, "point_identifier")
        torque_id = text(node, "torque_identifier")
        if point_id and not force_id:
            raise UserError(f"{where}: a point is given for no applied force")
        forces.append(ExternalForce(
            node.get("name", ""), _body(applied), _body(text(node, "force_expressed_in_body")),
            _body(text(node, "point_expressed_in_body")),
            _columns(data, force_id, "force_identifier", where),
            _columns(data, point_id if force_id else None, "point_identifier", where),
            _columns(data, torque_id, "torque_identifier", where)))
    return ExternalLoads(str(path), data, tuple(forces))
