"""Tables a user gives: poses as CSV with coordinate names as header.

Read strictly: every row has as many fields as the header has names, every
field is a decimal number (no NaN, no ``True``), every name an independent,
unlocked coordinate of the model. Values outside a coordinate's range are
allowed (OpenSim allows them unless the coordinate is clamped) but said in
``Poses.warnings``. Units: radians and metres, as in the model.
"""
from __future__ import annotations

import codecs
import csv
import io
import re
from dataclasses import dataclass

import numpy as np

from muscleopt.errors import UserError
from muscleopt.io.files import open_regular
from muscleopt.io.limits import MAX_COORDINATE_VALUE, MAX_POSES_BYTES, check_poses, check_size
from muscleopt.model.description import Model

_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


@dataclass(frozen=True)
class Poses:
    """Coordinate values, one row a pose: ``values[:, j]`` is ``columns[j]``."""

    file: str
    columns: tuple[str, ...]
    values: np.ndarray  # (poses, columns)
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return self.values.shape[0]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[:, self.columns.index(name)]


def _text(path) -> str:
    with open_regular(path, "poses") as stream:
        data = stream.read(MAX_POSES_BYTES + 1)
    check_size(str(path), len(data), MAX_POSES_BYTES, "poses")
    check_poses(str(path), data.count(b"\n") - 1)
    try:
        return codecs.decode(data, "utf-8-sig")
    except UnicodeDecodeError as error:
        raise UserError(f"{path}: not a CSV table of poses (not UTF-8 text: {error.reason} "
                        f"at byte {error.start})") from None


def _check_columns(path, header: list[str], model: Model) -> None:
    dependents = {c.dependent: c for c in model.couplers}
    seen = set()
    for name in header:
        if not name:
            raise UserError(f"{path}:1: an empty column name in the header")
        if name in seen:
            raise UserError(f"{path}:1: column {name!r} is given twice")
        seen.add(name)
        if name not in model.coordinates:
            raise UserError(f"{path}:1: column {name!r} is not a coordinate of {model.name}")
        if name in dependents:
            raise UserError(f"{path}:1: column {name!r} is a coupled coordinate: it follows its "
                            f"coupler, give its independent coordinate "
                            f"{dependents[name].independents[0]!r} instead")
        if model.coordinates[name].locked:
            raise UserError(f"{path}:1: column {name!r} is a locked coordinate: it stays at its "
                            f"default {model.coordinates[name].default_value:g}; remove the column "
                            "or unlock it in the model")


def check_numeric_row(path, line: int, header, row) -> None:
    """A CSV row of plain decimal numbers, one per header column (a poses
    table, a qpos motion); one line naming the row and column otherwise."""
    if len(row) != len(header):
        raise UserError(f"{path}:{line}: {len(row)} fields, but the header names "
                        f"{len(header)} columns")
    for name, field in zip(header, row):
        if not _NUMBER.fullmatch(field.strip()):
            raise UserError(f"{path}:{line}: column {name!r} holds {field!r}, not a finite number")


def read_poses(path, model: Model) -> Poses:
    """The poses of a CSV file (header: coordinate names of ``model``)."""
    text = _text(path)
    try:
        reader = csv.reader(io.StringIO(text, newline=""), strict=True)
        header = next(reader, None)
        if header is None:
            raise UserError(f"{path}: not a CSV table of poses (empty file)")
        header = [name.strip() for name in header]
        _check_columns(path, header, model)
        rows, lines = [], []
        for row in reader:
            if not row:  # a blank line
                continue
            check_numeric_row(path, reader.line_num, header, row)
            rows.append(row)
            lines.append(reader.line_num)
    except csv.Error as error:
        raise UserError(f"{path}:{reader.line_num}: not a CSV table of poses ({error})") from None
    if not rows:
        raise UserError(f"{path}: no poses")
    values = np.array(rows, dtype=float).reshape(len(rows), len(header))
    warnings = []
    for j, name in enumerate(header):
        column = values[:, j]
        huge = np.flatnonzero(~(np.abs(column) <= MAX_COORDINATE_VALUE))  # also inf from 1e999
        if huge.size:
            raise UserError(f"{path}:{lines[huge[0]]}: column {name!r} holds {column[huge[0]]:g}, "
                            f"beyond ±{MAX_COORDINATE_VALUE:g} (radians or metres): not a pose")
        low, high = model.coordinates[name].range
        outside = np.count_nonzero((column < low) | (column > high))
        if outside:
            warnings.append(f"{path}: column {name!r}: {outside} of {len(column)} values outside "
                            f"the coordinate's range [{low:g}, {high:g}]")
    return Poses(str(path), tuple(header), values, tuple(warnings))
