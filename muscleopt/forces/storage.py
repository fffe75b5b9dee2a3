"""StaticOptimization's two output files, byte for byte in OpenSim's layout
(Storage::print at the setup's output_precision)."""
from __future__ import annotations

import numpy as np

from muscleopt.errors import UserError

ACTIVATION_HEADER = ("Static Optimization\nversion=1\nnRows={rows}\nnColumns={columns}\n"
                     "inDegrees=no\nThis file contains static optimization results.\n\n"
                     "endheader\n")
FORCE_HEADER = ("ModelForces\nversion=1\nnRows={rows}\nnColumns={columns}\ninDegrees=no\n\n"
                "This file contains the forces exerted on a model during a simulation.\n\n"
                "A force is a generalized force, meaning that it can be either a force (N) or a "
                "torque (Nm).\n\n"
                "Units are S.I. units (second, meters, Newtons, ...)\n"
                "If the header above contains a line with 'inDegrees', this indicates whether "
                "rotational values are in degrees (yes) or radians (no).\n\nendheader\n")


def storage_bytes(header: str, time: np.ndarray, labels, values: np.ndarray,
                  precision: int = 20) -> bytes:
    """The file's bytes; a UserError naming the first frame and column that
    is not finite (such a result is never written)."""
    finite = np.isfinite(values)
    if not finite.all():
        frame, column = np.argwhere(~finite)[0]
        raise UserError(f"{labels[column]} is {values[frame, column]} at t = {time[frame]:.6f} s "
                        f"(frame {frame + 1}): a result that is not finite is not written")
    rows = [header.format(rows=len(time), columns=len(labels) + 1),
            "\t".join(("time", *labels)) + "\n"]
    table = np.column_stack([time, values])
    line = "\t".join([f"%{precision + 8}.{precision}f"] * table.shape[1]) + "\n"
    rows.extend(line % tuple(row) for row in table.tolist())
    return "".join(rows).encode()


def activation_bytes(sharing, precision: int = 20) -> bytes:
    return storage_bytes(ACTIVATION_HEADER, sharing.time, sharing.muscles, sharing.activations,
                         precision)


def force_bytes(sharing, table=None, precision: int = 20) -> bytes:
    """``table``: (labels, values (F, n)), every column of the force file
    (muscleopt.forces.inputs.force_table); default the sharing's forces."""
    labels, values = table if table is not None else (sharing.muscles, sharing.forces)
    return storage_bytes(FORCE_HEADER, sharing.time, labels, values, precision)
