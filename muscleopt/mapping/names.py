"""Which target muscle each reference muscle maps onto: the same name, or a
row of a muscle map (a CSV with the columns ``reference,target``), for models
whose muscles are named differently (e.g. MyoArm against the OpenSim arm it
was converted from). Muscles no row names are matched by their exact name.
"""
from __future__ import annotations

import codecs
import csv
import io
from dataclasses import dataclass

from muscleopt.errors import UserError
from muscleopt.io.files import open_regular

MAX_MAP_BYTES = 1 << 20
HEADER = ["reference", "target"]


@dataclass(frozen=True)
class MapRow:
    reference: str
    target: str
    line: int  # in the file, 1-based

    def quoted(self) -> str:
        return f'"{self.reference},{self.target}"'


@dataclass(frozen=True)
class MuscleMap:
    file: str
    rows: tuple[MapRow, ...]

    def pairs(self) -> dict[str, str]:
        """{reference muscle: target muscle}."""
        return {row.reference: row.target for row in self.rows}

    def check(self, reference_muscles, target_muscles) -> None:
        """Refuse a row that names a muscle the model lacks (the row quoted)."""
        for row in self.rows:
            for side, name, names in (("reference", row.reference, reference_muscles),
                                      ("target", row.target, target_muscles)):
                if name not in names:
                    raise UserError(f"{self.file}:{row.line}: row {row.quoted()} names {name}, "
                                    f"which is not a muscle of the {side} model")


def read_muscle_map(path) -> MuscleMap:
    """The rows of a muscle map CSV: header ``reference,target``, then one
    pair a row; blank lines skipped. A reference or target muscle given
    twice is refused, as is any other shape (file and line in the message)."""
    with open_regular(path, "muscle map") as stream:
        data = stream.read(MAX_MAP_BYTES + 1)
    if len(data) > MAX_MAP_BYTES:
        raise UserError(f"{path}: a muscle map is at most {MAX_MAP_BYTES} bytes")
    try:
        text = codecs.decode(data, "utf-8-sig")
    except UnicodeDecodeError as error:
        raise UserError(f"{path}: not a CSV muscle map (not UTF-8 text: {error.reason} at byte "
                        f"{error.start})") from None
    rows, seen = [], {"reference": {}, "target": {}}
    try:
        reader = csv.reader(io.StringIO(text, newline=""), strict=True)
        header = None
        for fields in reader:
            line = reader.line_num
            if not fields or all(not f.strip() for f in fields):
                continue
            fields = [f.strip() for f in fields]
            if header is None:
                header = fields
                if header != HEADER:
                    raise UserError(f"{path}:{line}: a muscle map's header is "
                                    f"{','.join(HEADER)}, not {','.join(header)}")
                continue
            if len(fields) != 2 or not all(fields):
                raise UserError(f"{path}:{line}: a row is two muscle names, reference,target; "
                                f"got {','.join(fields)!r}")
            row = MapRow(fields[0], fields[1], line)
            for side, name in (("reference", row.reference), ("target", row.target)):
                if name in seen[side]:
                    raise UserError(f"{path}:{line}: row {row.quoted()} maps the {side} muscle "
                                    f"{name} again (line {seen[side][name]})")
                seen[side][name] = line
            rows.append(row)
    except csv.Error as error:
        raise UserError(f"{path}: not a CSV muscle map ({error})") from None
    if header is None:
        raise UserError(f"{path}: an empty muscle map (header {','.join(HEADER)} expected)")
    return MuscleMap(str(path), tuple(rows))
