"""How large an input muscleopt accepts, in one place.

Every limit is far above what a real model needs (the largest shared model,
Rajagopal 2016, is 0.9 MB with 12 000 elements and at most 10 path points a
muscle) and low enough that a run stays within a few hundred MB of memory:
a hostile or broken file is refused with one line before it can exhaust the
machine. The checks run right after reading (file size), before parsing
(tag count) and right after parsing (path points).
"""
from __future__ import annotations

from muscleopt.errors import ModelError, UserError

# Bytes of a model, muscles or setup file (lxml needs ~25 times that in memory).
MAX_MODEL_BYTES = 32 * 1024 * 1024
# Tags (start, end and empty-element tags: about twice the elements) of one XML file;
# lxml takes ~0.5 KB per element.
MAX_XML_TAGS = 1_000_000
# Path points (fixed, conditional, moving) of one muscle: the path arrays grow as
# points x poses.
MAX_PATH_POINTS = 200
# The shortest optimal fiber length or tendon slack length computed with (m): normalized
# lengths divide by them, and below this their squares overflow in the fit.
MIN_MUSCLE_LENGTH = 1e-9
# Bytes of a poses CSV for `sample`, and its rows (poses).
MAX_POSES_BYTES = 256 * 1024 * 1024
MAX_POSES = 1_000_000
# A coordinate value beyond this (radians or metres) is no pose: refused rather than
# computed into overflows.
MAX_COORDINATE_VALUE = 1e6
# Bytes of a batch manifest, and its rows (targets): the checks before any work (every
# output against every input) take about 0.1 ms of CPU a row; split larger cohorts.
MAX_MANIFEST_BYTES = 16 * 1024 * 1024
MAX_MANIFEST_ROWS = 10_000
# Bytes of one cache entry (a reference plan): 41 bytes a pose and muscle, so 300 muscles
# at the default budget of 65,536 poses stay below it. Entries are stored uncompressed:
# what is read is never more than the file holds.
MAX_CACHE_ENTRY_BYTES = 1024 * 1024 * 1024
# Bytes of an entry's JSON document (spans, groups, slices; ~0.5 KB a muscle), and its depth.
MAX_CACHE_DOCUMENT_BYTES = 16 * 1024 * 1024
MAX_CACHE_DOCUMENT_DEPTH = 8
# n_eval values one `assess --convergence` scales at (each a full reference sampling).
MAX_CONVERGENCE_STEPS = 30


def _mib(count: int) -> str:
    return f"{count / (1024 * 1024):.0f} MiB"


def check_size(name: str, size: int, limit: int = MAX_MODEL_BYTES, what: str = "input") -> None:
    if size > limit:
        raise UserError(f"{name}: {_mib(size)}, larger than the {_mib(limit)} muscleopt accepts "
                        f"for {what} files")


def check_tags(data: bytes, name: str) -> None:
    """Refuse, before parsing, an XML document with more tags than any model has.
    Counting '<' bounds the element count (a comment or CDATA holding '<'
    counts too, which only errs on the safe side)."""
    tags = data.count(b"<")
    if tags > MAX_XML_TAGS:
        raise ModelError(f"{tags:,} XML tags, more than the {MAX_XML_TAGS:,} muscleopt accepts "
                         "(the largest real models have ~25,000)", name)


def check_model(model) -> None:
    """Limits on a model description, checked right after it is read."""
    for muscle in model.muscles.values():
        if len(muscle.path) > MAX_PATH_POINTS:
            source = muscle.source
            raise ModelError(f"{len(muscle.path):,} path points, more than the {MAX_PATH_POINTS} "
                             "muscleopt accepts for one muscle", source.file, source.line,
                             source.element)
        for name in ("optimal_fiber_length", "tendon_slack_length"):
            value = getattr(muscle, name)
            if 0 < value < MIN_MUSCLE_LENGTH:
                raise ModelError(f"{name} {value:g} m is shorter than the {MIN_MUSCLE_LENGTH:g} m "
                                 "muscleopt computes with", muscle.source.file, muscle.source.line,
                                 muscle.source.element)


def check_poses(name: str, rows: int) -> None:
    if rows > MAX_POSES:
        raise UserError(f"{name}: {rows:,} poses, more than the {MAX_POSES:,} muscleopt samples "
                        "in one run (split the file)")


# Bytes and rows of a motion or storage (.mot/.sto) file: 100,000 rows is Storage's own
# MAX_RESAMPLE_SIZE (100 s at 1 kHz); a static optimization holds a few arrays of
# frames x coordinates, and its low-pass filter is a recursion over the padded rows.
MAX_MOTION_BYTES = 64 * 1024 * 1024
MAX_MOTION_ROWS = 100_000


def check_motion_rows(name: str, rows: int) -> None:
    if rows > MAX_MOTION_ROWS:
        raise UserError(f"{name}: {rows:,} rows, more than the {MAX_MOTION_ROWS:,} muscleopt "
                        "accepts in a motion or storage file (MAX_MOTION_ROWS; split the trial)")
# Frames x unknowns (muscles and actuators) x unconstrained coordinates of one static
# optimization: its moment arms and capacities are arrays of that size (the leg sample at
# 100,000 frames, 16.8 million cells: 1.3 GB resident, ~75 bytes a cell).
MAX_FORCES_CELLS = 25_000_000


def check_forces_size(name: str, frames: int, unknowns: int, coordinates: int) -> None:
    cells = frames * unknowns * coordinates
    if cells > MAX_FORCES_CELLS:
        raise UserError(f"{name}: {frames:,} frames x {unknowns} muscles and actuators x "
                        f"{coordinates} coordinates = {cells:,}, more than the "
                        f"{MAX_FORCES_CELLS:,} muscleopt solves in one run (MAX_FORCES_CELLS; "
                        "split the trial or use a step_interval)")


def check_rows(name: str, rows: int, limit: int, what: str) -> None:
    if rows > limit:
        raise UserError(f"{name}: more than {limit:,} {what}, the most muscleopt accepts in one "
                        "file (split it)")
