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
    """One reference,target row of a muscle map file."""

    reference: str
    target: str
    line: int  # in the file, 1-based

    def quoted(self) -> str:
        return f'"{self.reference},{self.target}"'


@dataclass(frozen=True)
class MuscleMap:
    """A muscle map: the target muscle of each reference muscle named in the file."""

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


@dataclass(frozen=True)
class MirrorPattern:
    """Left/right names: ``right`` and ``left`` each hold one ``*`` standing
    for the shared part (``*_r`` and ``*_l``, MyoSuite's and OpenSim's)."""

    right: str = "*_r"
    left: str = "*_l"

    @classmethod
    def parse(cls, text: str) -> "MirrorPattern":
        parts = [p.strip() for p in text.split(",")]
        if len(parts) != 2 or any(p.count("*") != 1 for p in parts) or parts[0] == parts[1]:
            raise UserError(f"mirror pattern {text!r}: give RIGHT,LEFT, each with one * for the "
                            "shared part of the name (e.g. *_r,*_l or R_*,L_*)")
        return cls(*parts)

    @staticmethod
    def _stem(name: str, side: str) -> str | None:
        prefix, suffix = side.split("*")
        if len(name) > len(prefix) + len(suffix) and name.startswith(prefix) \
                and name.endswith(suffix):
            return name[len(prefix):len(name) - len(suffix)]
        return None

    def mirror(self, name: str) -> str | None:
        """The other side's name of ``name`` (None if it names neither side)."""
        for here, there in ((self.right, self.left), (self.left, self.right)):
            stem = self._stem(name, here)
            if stem is not None:
                return there.replace("*", stem)
        return None

    def pairs(self, names) -> dict[str, str]:
        """{muscle: its mirror} for every muscle of ``names`` (both directions).
        Refused: a pattern that pairs nothing, a muscle whose mirror is missing."""
        names = list(names)
        present = set(names)
        matched = {name: self.mirror(name) for name in names if self.mirror(name) is not None}
        if not matched:
            raise UserError(f"symmetric: the mirror pattern {self.right},{self.left} pairs no "
                            f"muscle of the reference (e.g. {', '.join(names[:3])})")
        for name, other in matched.items():
            if other not in present:
                raise UserError(f"symmetric: muscle {name} has no mirror {other} among the "
                                f"reference's muscles (mirror pattern {self.right},{self.left})")
        return matched
