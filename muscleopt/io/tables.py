"""Tables a user gives: poses as CSV with coordinate names as header."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from muscleopt.errors import UserError
from muscleopt.model.description import Model


def read_poses(path, model: Model) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such file")
    try:
        table = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as error:
        raise UserError(f"{path}: not a CSV table of poses ({error})") from None
    unknown = [c for c in table.columns if c not in model.coordinates]
    if unknown:
        raise UserError(f"{path}: column {unknown[0]!r} is not a coordinate of {model.name}")
    dependents = {c.dependent for c in model.couplers}
    coupled = [c for c in table.columns if c in dependents]
    if coupled:
        raise UserError(f"{path}: column {coupled[0]!r} is a coupled coordinate: it follows its "
                        "coupler, give its independent coordinate instead")
    for column in table.columns:
        values = pd.to_numeric(table[column], errors="coerce")
        bad = np.flatnonzero(~np.isfinite(values.to_numpy(dtype=float)))
        if bad.size:
            raise UserError(f"{path}:{bad[0] + 2}: column {column!r} holds "
                            f"{table[column].iloc[bad[0]]!r}, not a finite number")
        table[column] = values.astype(float)
    if len(table) == 0:
        raise UserError(f"{path}: no poses")
    return table
