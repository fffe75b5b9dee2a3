"""StaticOptimization's two output files, byte for byte in OpenSim's layout
(Storage::print at the setup's output_precision), and muscleopt's
certificate file beside them (same layout: OpenSim and muscleopt read it)."""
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


# The certificate's status column: one number per frame.
STATUS_CODES = {"optimal": 0, "infeasible": 1}  # anything else: 2, not proven optimal
CERTIFICATE_HEADER = (
    "Static Optimization certificate\nversion=1\nnRows={rows}\nnColumns={columns}\n"
    "inDegrees=no\nPer frame: objective, the sum of |x|^p over every muscle activation and "
    "actuator control; duality_gap, the objective minus the Lagrangian dual bound at the "
    "frame's multipliers (0 proves the optimum for p of 1 or more); kkt_residual, the largest "
    "violation of the optimality conditions relative to the largest gradient; "
    "moment_residual, the largest |moment produced - moment required| (N m or N); status: "
    "0 optimal (certified), 1 infeasible (the bounded unknowns cannot produce the moments: "
    "gap and residual nan, the missing moment in the warning), 2 not proven optimal.\n\n"
    "endheader\n")
CERTIFICATE_LABELS = ("objective", "duality_gap", "kkt_residual", "moment_residual", "status")


def status_codes(status) -> np.ndarray:
    return np.array([STATUS_CODES.get(word, 2) for word in status], dtype=float)


def certificate_bytes(sharing, precision: int = 20) -> bytes:
    """<name>_StaticOptimization_certificate.sto: the frames' certificate
    (muscleopt.forces.sharing.certificate) and status codes."""
    values = np.column_stack([sharing.objective, sharing.duality_gap, sharing.kkt_residual,
                              sharing.moment_residual, status_codes(sharing.status)])
    # Time as in the other two files; the rest in exponent form, so that a
    # gap of 1e-14 does not print as 0 at 8 digits.
    rows = [CERTIFICATE_HEADER.format(rows=len(sharing.time), columns=len(CERTIFICATE_LABELS) + 1),
            "\t".join(("time", *CERTIFICATE_LABELS)) + "\n"]
    line = "\t".join([f"%{precision + 8}.{precision}f"] + [f"%.{max(precision, 3)}e"] * 4
                     + ["%d"]) + "\n"
    rows.extend(line % (t, *row[:4], int(row[4])) for t, row in zip(sharing.time.tolist(),
                                                                     values.tolist()))
    return "".join(rows).encode()
