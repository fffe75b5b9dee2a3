"""Measured passive joint moments: the bundled data sets and a user's CSV.

A table has one pose a row: coordinate columns named as in the model
(radians and metres, or degrees for rotational coordinates with
``degrees``), and ``moment_<coordinate>`` columns in N m (N along a
translational coordinate); an empty moment cell means not measured there.
Lines starting with ``#`` before the header are comments (the bundled files
carry their citation there).

Bundled (package data, ``muscleopt/calibrate/data/``):
``silder2007``: Silder et al. 2007's digitized passive hip, knee and ankle
moments within Uhlrich et al. 2022's calibration ranges (hip flexion -15 to
40 deg, knee 0 to 75 deg, ankle -30 to 30 deg; 493 of 1072 samples);
``silder2007-full``: all 1072 samples.

Units: radians, metres, newton-metres.
"""
from __future__ import annotations

import codecs
import csv
import io
import re
from dataclasses import dataclass, field
from importlib import resources
from typing import Mapping

import numpy as np

from muscleopt.errors import UserError
from muscleopt.io.files import open_regular
from muscleopt.io.limits import MAX_COORDINATE_VALUE, MAX_POSES_BYTES, check_size
from muscleopt.model.description import Model

MOMENT_PREFIX = "moment_"
_NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


@dataclass(frozen=True)
class DataSet:
    """A bundled table and the rows it keeps (degrees, inclusive ranges)."""

    file: str
    degrees: bool
    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    about: str = ""


# Uhlrich et al.'s silderCoordRanges (PassiveCalibration.m): the walking ranges.
_UHLRICH_RANGES = {"hip_flexion_r": (-15.0, 40.0), "knee_angle_r": (0.0, 75.0),
                   "ankle_angle_r": (-30.0, 30.0)}
DATA_SETS = {
    "silder2007": DataSet("silder2007.csv", True, _UHLRICH_RANGES,
                          "Silder et al. 2007 within Uhlrich et al. 2022's calibration ranges"),
    "silder2007-full": DataSet("silder2007.csv", True, {}, "all of Silder et al. 2007's samples"),
}


@dataclass(frozen=True)
class PassiveMomentData:
    """Poses and measured moments. ``poses`` {coordinate: (S,)} in radians or
    metres; ``moments`` (S, C) about ``moment_coordinates``, NaN where not
    measured; ``lines`` the line of each sample in its file."""

    source: str
    poses: Mapping[str, np.ndarray]
    moment_coordinates: tuple[str, ...]
    moments: np.ndarray
    lines: np.ndarray
    comments: str = ""

    def __len__(self) -> int:
        return self.moments.shape[0]

    def subset(self, rows: np.ndarray) -> "PassiveMomentData":
        return PassiveMomentData(self.source, {n: v[rows] for n, v in self.poses.items()},
                                 self.moment_coordinates, self.moments[rows], self.lines[rows],
                                 self.comments)


def _decode(data: bytes, source: str) -> str:
    check_size(source, len(data), MAX_POSES_BYTES, "passive moments")
    try:
        return codecs.decode(data, "utf-8-sig")
    except UnicodeDecodeError as error:
        raise UserError(f"{source}: not a CSV table of passive moments (not UTF-8 text: "
                        f"{error.reason} at byte {error.start})") from None


def parse_passive_moments(text: str, source: str, degrees: bool = False) -> PassiveMomentData:
    """The table in ``text`` (see the module's docstring); ``degrees``:
    coordinate columns in degrees (converted to radians)."""
    lines = text.splitlines(keepends=True)
    skipped = 0
    while skipped < len(lines) and lines[skipped].lstrip().startswith("#"):
        skipped += 1
    comments = "".join(lines[:skipped])
    reader = csv.reader(io.StringIO("".join(lines[skipped:]), newline=""), strict=True)
    try:
        header = next(reader, None)
        if header is None:
            raise UserError(f"{source}: no header (a CSV table of passive moments)")
        header = [name.strip() for name in header]
        seen = set()
        for name in header:
            if not name or name == MOMENT_PREFIX:
                raise UserError(f"{source}:{skipped + 1}: an empty column name in the header")
            if name in seen:
                raise UserError(f"{source}:{skipped + 1}: column {name!r} is given twice")
            seen.add(name)
        moment_columns = [j for j, n in enumerate(header) if n.startswith(MOMENT_PREFIX)]
        if not moment_columns:
            raise UserError(f"{source}:{skipped + 1}: no moment column (moment_<coordinate>, N m)")
        pose_columns = [j for j in range(len(header)) if j not in moment_columns]
        rows, numbers = [], []
        for row in reader:
            if not row:
                continue
            line = skipped + reader.line_num
            if len(row) != len(header):
                raise UserError(f"{source}:{line}: {len(row)} fields, but the header names "
                                f"{len(header)} columns")
            values = []
            for j, (name, cell) in enumerate(zip(header, row)):
                cell = cell.strip()
                if not cell and j in moment_columns:
                    values.append(np.nan)  # not measured
                    continue
                if not _NUMBER.fullmatch(cell):
                    raise UserError(f"{source}:{line}: column {name!r} holds {cell!r}, not a "
                                    "finite number")
                value = float(cell)
                limit = np.inf if j in moment_columns else (
                    MAX_COORDINATE_VALUE * (180.0 / np.pi if degrees else 1.0))
                if not np.isfinite(value):  # 1e999
                    raise UserError(f"{source}:{line}: column {name!r} holds {cell}, not a "
                                    "finite number")
                if not abs(value) <= limit:
                    raise UserError(f"{source}:{line}: column {name!r} holds {cell}, beyond "
                                    f"±{limit:g}: not a pose")
                values.append(value)
            rows.append(values)
            numbers.append(line)
    except csv.Error as error:
        raise UserError(f"{source}:{skipped + reader.line_num}: not a CSV table of passive "
                        f"moments ({error})") from None
    if not rows:
        raise UserError(f"{source}: no samples")
    table = np.array(rows, dtype=float).reshape(len(rows), len(header))
    scale = np.pi / 180.0 if degrees else 1.0
    poses = {header[j]: table[:, j] * scale for j in pose_columns}
    return PassiveMomentData(source, poses,
                             tuple(header[j][len(MOMENT_PREFIX):] for j in moment_columns),
                             table[:, moment_columns], np.array(numbers), comments)


def read_passive_moments(path, degrees: bool = False) -> PassiveMomentData:
    """A user's CSV file of passive moments."""
    with open_regular(path, "passive moments") as stream:
        data = stream.read(MAX_POSES_BYTES + 1)
    return parse_passive_moments(_decode(data, str(path)), str(path), degrees)


def bundled_passive_moments(name: str) -> PassiveMomentData:
    """A bundled data set by name (DATA_SETS), with the rows it keeps."""
    if name not in DATA_SETS:
        raise UserError(f"no bundled data set {name!r} (bundled: {', '.join(DATA_SETS)})")
    dataset = DATA_SETS[name]
    text = (resources.files("muscleopt.calibrate") / "data" / dataset.file).read_text("utf-8")
    data = parse_passive_moments(text, f"{name} ({dataset.file})", dataset.degrees)
    keep = np.ones(len(data), dtype=bool)
    for coordinate, (low, high) in dataset.ranges.items():
        degrees = np.rad2deg(data.poses[coordinate])
        # Compare in the file's degrees (rad2deg(deg2rad(x)) may miss x by an ulp).
        degrees = np.round(degrees, 9)
        keep &= (degrees >= low) & (degrees <= high)
    return data.subset(np.flatnonzero(keep))


def passive_moments_data(spec: str, degrees: bool = False) -> PassiveMomentData:
    """``spec``: a bundled data set's name, or a CSV file."""
    if spec in DATA_SETS:
        return bundled_passive_moments(spec)
    return read_passive_moments(spec, degrees)


def check_against_model(data: PassiveMomentData, model: Model, strict: bool = False
                        ) -> tuple[str, ...]:
    """Refuse coordinates the model lacks (named), and pose columns it cannot
    set (dependent or locked); the warnings (poses outside a coordinate's
    range; refused when ``strict``)."""
    named = list(data.poses) + [c for c in data.moment_coordinates if c not in data.poses]
    missing = [n for n in named if n not in model.coordinates]
    if missing:
        raise UserError(f"{data.source}: {model.name} has no coordinate "
                        f"{', '.join(map(repr, missing))}")
    dependents = {c.dependent: c for c in model.couplers}
    for name in named:
        if name in dependents:
            raise UserError(f"{data.source}: {name!r} is a coupled coordinate (it follows "
                            f"{dependents[name].independents[0]!r}): give its independent one")
        if name in data.poses and model.coordinates[name].locked:
            raise UserError(f"{data.source}: {name!r} is locked in {model.name}: it cannot take "
                            "the data's values")
    measured = np.any(np.isfinite(data.moments), axis=1)
    if not measured.any():
        raise UserError(f"{data.source}: no sample has a measured moment")
    outside = np.zeros(len(data), dtype=bool)
    for name, values in data.poses.items():
        low, high = model.coordinates[name].range
        outside |= (values < low) | (values > high)
    if outside.any():
        first = int(data.lines[np.flatnonzero(outside)[0]])
        message = (f"{data.source}: {int(outside.sum())} of {len(data)} poses are outside a "
                   f"coordinate's range in {model.name} (the first on line {first})")
        if strict:
            raise UserError(message + "; refused with --strict")
        return (message,)
    return ()
