"""CPU of a muscle length outside the wrap engine (issue 29): placements,
path points, straight lengths, wrap frames.

``--wrapped``: Rajagopal2016's 42 wrapped muscles at random poses (as
``bench_wrapping.py --lengths``) with ``wrapped_path_length`` replaced by a
stub, so what is timed is everything of ``musculotendon_lengths`` before the
wrap engine, in µs per muscle-pose. ``--batch``: ``design_lengths`` of one
scaled Rajagopal copy (a batch target) over every group of the reference's
N=10 layout, the wrap engine stubbed (placements, path points and the
unwrapped muscles' lengths), the unwrapped muscles alone, and the placements
alone (public ``body_placements`` of the bodies the paths need, in
``design_lengths``' blocks). CPU time (``time.process_time``), best of
``--reps``. glibc's page faults are a large part on big calls: compare runs
with ``MALLOC_MMAP_THRESHOLD_=268435456 MALLOC_TRIM_THRESHOLD_=268435456``.

    .venv/bin/python benchmarks/bench_lengths.py --wrapped --batch
"""
from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[2] / "shared" / "models"
TARGET = Path("/tmp/muscleopt-bench-batch/cohort/subject000.osim")


def best_cpu(fn, reps: int) -> float:
    best = float("inf")
    for _ in range(reps):
        started = time.process_time()
        fn()
        best = min(best, time.process_time() - started)
    return best


@contextlib.contextmanager
def stubbed_wrap_engine():
    """The wrap engine answers zeros at no cost: what remains is ours."""
    import muscleopt.paths.length as length

    engine = length.wrapped_path_length
    length.wrapped_path_length = lambda points, active, wraps, frames: np.zeros(points.shape[0])
    try:
        yield
    finally:
        length.wrapped_path_length = engine


def bench_wrapped(poses: int, reps: int) -> None:
    import muscleopt.paths.length as length
    from bench_wrapping import rajagopal_wrapped_case

    skeleton, coordinates, wrapped = rajagopal_wrapped_case(poses)
    with stubbed_wrap_engine():
        seconds = best_cpu(lambda: length.musculotendon_lengths(skeleton, coordinates, wrapped),
                           reps)
    print(f"Rajagopal2016, {len(wrapped)} wrapped muscles x {poses} poses, wrap engine stubbed: "
          f"{seconds / (len(wrapped) * poses) * 1e6:.3f} us/muscle-pose ({seconds * 1e3:.1f} ms)")


def bench_batch(target: Path, reps: int) -> None:
    from muscleopt.constants import CHUNK
    from muscleopt.io import read_osim
    from muscleopt.kinematics.skeleton import (body_placements, build_skeleton, configurations,
                                               coordinate_values)
    from muscleopt.mapping.sampling import design_lengths
    from muscleopt.mapping.scale import plan_layout
    from muscleopt.mapping.settings import ScaleSettings

    reference = read_osim(SHARED / "opensim-models" / "Rajagopal2016.osim")
    layout = plan_layout(reference, ScaleSettings(n_eval=10))  # spans need the real wraps
    model = read_osim(target)
    skeleton = build_skeleton(model)
    groups = [(layout.designs[c], names) for c, names in layout.groups.items()]
    unwrapped = [(d, [n for n in names if not model.muscles[n].wraps]) for d, names in groups]
    poses = sum(d.size for d, _ in groups)

    def all_groups(which):
        for design, names in which:
            design_lengths(skeleton, design, names)

    def placements():  # of the bodies the group's paths and wraps are on, as design_lengths
        for design, names in groups:
            bodies = {p.frame.body for n in names for p in model.muscles[n].path}
            bodies |= {model.wrap_objects[w.wrap_object].body for n in names
                       for w in model.muscles[n].wraps}
            for start, stop in design.blocks(CHUNK):
                coordinates = coordinate_values(skeleton, design.given(start, stop), stop - start)
                body_placements(skeleton, configurations(skeleton, coordinates), bodies)

    print(f"{target.name}: {len(groups)} groups, {poses} poses, "
          f"{sum(len(n) for _, n in groups)} muscles ({sum(len(n) for _, n in unwrapped)} unwrapped)")
    for label, fn in (("design_lengths, all muscles (wraps stubbed)", lambda: all_groups(groups)),
                      ("design_lengths, unwrapped muscles", lambda: all_groups(unwrapped)),
                      ("placements (bodies of the paths)", placements)):
        with stubbed_wrap_engine():
            print(f"  {label}: {best_cpu(fn, reps) * 1e3:.1f} ms CPU")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wrapped", action="store_true")
    parser.add_argument("--batch", action="store_true")
    parser.add_argument("--poses", type=int, default=2000)
    parser.add_argument("--reps", type=int, default=7)
    parser.add_argument("--target", type=Path, default=TARGET)
    args = parser.parse_args()
    if not (SHARED / "opensim-models" / "Rajagopal2016.osim").exists():
        sys.exit(f"{SHARED} has no Rajagopal2016.osim")
    if args.wrapped:
        bench_wrapped(args.poses, args.reps)
    if args.batch:
        bench_batch(args.target, args.reps)


if __name__ == "__main__":
    main()
