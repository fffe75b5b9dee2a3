"""OpenSim motion (.mot) and storage (.sto) files: header, time column and
data columns, as OpenSim's Storage reads them.

The header ends at a line ``endheader``; ``key=value`` lines before it are
kept (``inDegrees=yes`` marks angles in degrees; a .mot without a
``version=`` >= 1 line is in degrees regardless, as OpenSim's Storage reads
SIMM motion files; otherwise radians). The next line holds the column labels (tab or space separated),
the first being time; then one row of numbers per line.

Columns named by a coordinate's full path (``/jointset/<joint>/<coordinate>/value``,
as OpenSim 4 writes states) resolve to the coordinate's name; ``.../speed``
columns are kept under their full label.

Units: seconds; coordinates as in the file (see ``in_degrees``).
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from muscleopt.errors import UserError
from muscleopt.io.files import read_regular
from muscleopt.io.limits import MAX_MOTION_BYTES, check_motion_rows
from muscleopt.model.motion import Motion


def coordinate_label(label: str) -> str:
    """``/jointset/j/c/value`` -> ``c``; any other label unchanged."""
    parts = label.strip("/").split("/")
    if label.startswith("/") and len(parts) >= 2 and parts[-1] == "value":
        return parts[-2]
    return label


def _numbers(path: Path, lines: list[str], first: int, columns: int) -> np.ndarray:
    """The rows of numbers from line index ``first`` on (blank lines
    skipped): numpy's parser, and on any trouble a line-by-line reading that
    names the offending line."""
    body = lines[first:]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # an empty body warns: the slow path reports it
            data = np.loadtxt(body, dtype=float, comments=None, ndmin=2)
        if data.shape[1] == columns:
            return data
    except (ValueError, UserWarning):
        pass
    rows = []
    for number, line in enumerate(body, start=first + 1):
        if not line.strip():
            continue
        try:
            row = [float(v) for v in line.split()]
        except ValueError:
            raise UserError(f"{path}:{number}: a row must hold numbers") from None
        if len(row) != columns:
            raise UserError(f"{path}:{number}: {len(row)} values for {columns} columns")
        rows.append(row)
    if not rows:
        raise UserError(f"{path}: no rows of data")
    return np.array(rows)


def read_motion(path) -> Motion:
    path = Path(path)
    data = read_regular(path, MAX_MOTION_BYTES, "motion")
    # Rows bounded before the lines are split (a Python string each).
    end = re.search(rb"(?im)^[ \t]*endheader[ \t]*\r?$", data)
    if end is not None:
        check_motion_rows(str(path), data.count(b"\n", end.end()) - 2)
    try:
        lines = data.decode().splitlines()
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text motion file") from None
    del data
    end = next((i for i, line in enumerate(lines) if line.strip().lower() == "endheader"), None)
    if end is None:
        raise UserError(f"{path}: no 'endheader' line (not an OpenSim .mot/.sto file)")
    header: dict[str, str] = {}
    for line in lines[:end]:
        if "=" in line:
            key, _, value = line.partition("=")
            header[key.strip()] = value.strip()
    name = lines[0].strip() if end > 0 else path.stem
    label_line = end + 1
    while label_line < len(lines) and not lines[label_line].strip():
        label_line += 1
    if label_line >= len(lines):
        raise UserError(f"{path}: no column labels after 'endheader'")
    labels = lines[label_line].split("\t") if "\t" in lines[label_line] else lines[label_line].split()
    labels = [label.strip() for label in labels]
    if not labels or labels[0].lower() != "time":
        raise UserError(f"{path}:{label_line + 1}: the first column must be time, "
                        f"got {labels[0]!r}")
    check_motion_rows(str(path), len(lines) - label_line - 1)
    data = _numbers(path, lines, label_line + 1, len(labels))
    if not np.all(np.isfinite(data)):
        bad = int(np.flatnonzero(~np.isfinite(data).all(axis=1))[0])
        raise UserError(f"{path}: row {bad + 1} holds a value that is not finite")
    if np.any(np.diff(data[:, 0]) < 0):
        raise UserError(f"{path}: time must not decrease")
    in_degrees = header.get("inDegrees", "no").strip().lower() in ("yes", "y")
    try:
        version = int(header.get("version", "0"))
    except ValueError:
        version = 0
    # Storage.cpp: "Motion files from SIMM are in degrees" — a .mot without a
    # version >= 1 is in degrees whatever its inDegrees says.
    if version < 1 and path.suffix.lower() == ".mot":
        in_degrees = True
    return Motion(name, data[:, 0], tuple(coordinate_label(v) for v in labels[1:]), data[:, 1:],
                  in_degrees, header, str(path))
