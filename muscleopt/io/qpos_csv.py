"""A MuJoCo motion as CSV: one row a frame, a ``time`` column and one
column per hinge or slide joint, named as the joint.

The values are MuJoCo's qpos of each joint (so a joint at its ``ref`` holds
``ref``, not 0), radians for hinges and metres for slides whatever the
model's ``<compiler angle>``. Joints without a column stay at their qpos0.
Read strictly: a header with ``time`` first and unique names, every row as
many fields as the header, every field a finite decimal number, times
increasing. The result is a muscleopt.model.motion.Motion (not in degrees),
so a .mot/.sto and a CSV take the same path afterwards.

Units: seconds, radians, metres.
"""
from __future__ import annotations

import codecs
import csv
import io

import numpy as np

from muscleopt.errors import UserError
from muscleopt.io.files import open_regular
from muscleopt.io.limits import MAX_POSES_BYTES, check_size
from muscleopt.io.tables import check_numeric_row
from muscleopt.model.motion import Motion


def read_qpos_csv(path) -> Motion:
    """The frames of a qpos CSV file (see the module notes)."""
    with open_regular(path, "motion") as stream:
        data = stream.read(MAX_POSES_BYTES + 1)
    check_size(str(path), len(data), MAX_POSES_BYTES, "motion")
    try:
        text = codecs.decode(data, "utf-8-sig")
    except UnicodeDecodeError as error:
        raise UserError(f"{path}: not a qpos CSV file (not UTF-8 text: {error.reason} at byte "
                        f"{error.start})") from None
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    rows = []
    try:
        header = next(reader, None)
        if header is None:
            raise UserError(f"{path}: an empty file (a qpos CSV has a header: time, then joint "
                            "names)")
        header = [name.strip() for name in header]
        if header[0].lower() != "time":
            raise UserError(f"{path}:1: the first column must be time, got {header[0]!r}")
        for name in header[1:]:
            if not name:
                raise UserError(f"{path}:1: an empty column name in the header")
        twice = sorted({n for n in header if header.count(n) > 1})
        if twice:
            raise UserError(f"{path}:1: column {twice[0]!r} is given twice")
        for row in reader:
            if not row or not "".join(row).strip():  # a blank line
                continue
            check_numeric_row(path, reader.line_num, header, row)
            rows.append((reader.line_num, row))
    except csv.Error as error:
        raise UserError(f"{path}:{reader.line_num}: not a qpos CSV file ({error})") from None
    if not rows:
        raise UserError(f"{path}: no frames (the header is all there is)")
    values = np.array([row for _, row in rows], dtype=float)
    huge = np.flatnonzero(~np.isfinite(values).all(axis=1))  # 1e999 parses as inf
    if huge.size:
        raise UserError(f"{path}:{rows[huge[0]][0]}: a value that is not finite")
    backwards = np.flatnonzero(np.diff(values[:, 0]) <= 0)
    if backwards.size:
        line = rows[backwards[0] + 1][0]
        raise UserError(f"{path}:{line}: time {values[backwards[0] + 1, 0]:g} does not follow "
                        f"{values[backwards[0], 0]:g} (times must increase)")
    return Motion(str(path), values[:, 0], tuple(header[1:]), values[:, 1:], False, {},
                  str(path))
