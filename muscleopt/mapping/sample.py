"""Sampling a model in given poses: musculotendon lengths and the muscles'
equilibrium, as a long table (one row per pose and muscle, pose-major).
Computed and written in chunks of poses, so memory stays flat however many
poses there are. Units: metres, radians, newtons."""
from __future__ import annotations

from typing import BinaryIO, Iterator

import numpy as np

from muscleopt.constants import CHUNK
from muscleopt.errors import UserError
from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
from muscleopt.mapping.selection import select_names
from muscleopt.mapping.settings import activation_value
from muscleopt.model.description import Model
from muscleopt.paths.length import musculotendon_lengths
from muscleopt.paths.moment_arms import independent_coordinates
from muscleopt.paths.moment_arms import moment_arms as compute_moment_arms

EQUILIBRIUM_COLUMNS = ("normalized_fiber_length", "fiber_length", "tendon_length",
                       "pennation_angle", "tendon_force", "converged")
COLUMNS = ("pose", "muscle", "mtl") + EQUILIBRIUM_COLUMNS


def _chosen(model: Model, muscles) -> list[str]:
    return select_names(list(model.muscles), muscles, "muscle", model.file)


def _columns(poses) -> dict[str, np.ndarray]:
    """Coordinate name -> values, from a Poses, a DataFrame or a mapping."""
    names = list(poses.columns) if hasattr(poses, "columns") else list(poses)
    return {name: np.asarray(poses[name], dtype=float) for name in names}


def sample_chunks(model: Model, poses, activation: float = 1.0, muscles=None,
                  equilibrium: bool = True, moment_arms: bool = False,
                  chunk: int = CHUNK) -> Iterator[dict[str, np.ndarray]]:
    """The long table in pieces of ``chunk`` poses: column name -> values,
    rows ordered by pose, then by muscle in model order. With
    ``moment_arms``, a column ``moment_arm_<coordinate>`` per independent
    coordinate (m, or m/m for a translational one; 0 where the muscle does
    not span it), as OpenSim's Muscle.computeMomentArm."""
    activation = activation_value(activation)
    names = _chosen(model, muscles)
    if not names:
        raise UserError(f"{model.file}: the model has no muscles to sample")
    given = _columns(poses)
    count = len(next(iter(given.values()))) if given else 0
    skeleton = build_skeleton(model)
    about = independent_coordinates(skeleton) if moment_arms else ()
    labels = np.array(names, dtype=object)
    for start in range(0, count, chunk):
        size = min(chunk, count - start)
        block = {c: values[start:start + size] for c, values in given.items()}
        coordinates = coordinate_values(skeleton, block, size)
        arms = compute_moment_arms(skeleton, coordinates, names, about) if about else None
        # The moment arms' paths give the lengths too.
        lengths = (dict(zip(names, arms.lengths.T)) if arms is not None
                   else musculotendon_lengths(skeleton, coordinates, names))
        # (poses, muscles) arrays, raveled pose-major.
        table = {"pose": np.repeat(np.arange(start, start + size), len(names)),
                 "muscle": np.tile(labels, size),
                 "mtl": np.column_stack([lengths[n] for n in names]).ravel()}
        if arms is not None:
            for c, coordinate in enumerate(about):
                table[f"moment_arm_{coordinate}"] = arms.values[:, :, c].ravel()  # (P, M, C)
        if equilibrium:
            from muscleopt.mechanics import equilibrate
            states = [equilibrate(model.muscles[n], lengths[n], activation) for n in names]
            for column in EQUILIBRIUM_COLUMNS:
                table[column] = np.column_stack(
                    [np.broadcast_to(np.asarray(getattr(s, column)), (size,)) for s in states]).ravel()
        yield table


def sample_model(model: Model, poses, activation: float = 1.0, muscles=None,
                 equilibrium: bool = True, moment_arms: bool = False):
    """The whole long table as a pandas DataFrame (for poses that fit in memory)."""
    import pandas as pd

    frames = [pd.DataFrame(t) for t in sample_chunks(model, poses, activation, muscles, equilibrium,
                                                     moment_arms)]
    return pd.concat(frames, ignore_index=True)


def _csv_name(name: str) -> str:
    if any(c in name for c in ',"\r\n'):
        return '"' + name.replace('"', '""') + '"'
    return name


def _csv_column(values: np.ndarray) -> list[str]:
    """Shortest round-trip text of each value (as pandas writes floats); NaN empty."""
    if values.dtype == bool:
        return ["True" if v else "False" for v in values.tolist()]
    if values.dtype.kind in "iu":
        return list(map(str, values.tolist()))
    text = list(map(repr, values.tolist()))
    for i in np.flatnonzero(np.isnan(values)).tolist():
        text[i] = ""
    return text


def write_sample_csv(stream: BinaryIO, model: Model, poses, activation: float = 1.0,
                     muscles=None, moment_arms: bool = False) -> int:
    """Write the long table to ``stream`` as CSV, chunk by chunk; the number of rows."""
    rows, header = 0, None
    names = [_csv_name(n) for n in _chosen(model, muscles)]
    for table in sample_chunks(model, poses, activation, muscles, moment_arms=moment_arms):
        if header is None:
            header = list(table)
            stream.write((",".join(header) + "\n").encode())
        columns = []
        for name in header:
            if name == "muscle":  # pose-major: the muscles repeat in model order
                columns.append(names * (len(table["pose"]) // len(names)))
            else:
                columns.append(_csv_column(np.asarray(table[name])))
        stream.write(("\n".join(map(",".join, zip(*columns))) + "\n").encode())
        rows += len(table["pose"])
    if header is None:  # no poses: the header alone
        stream.write((",".join(COLUMNS) + "\n").encode())
    return rows
