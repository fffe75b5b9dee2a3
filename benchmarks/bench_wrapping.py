"""Per-call speed of the wrap surfaces, and of wrapped musculotendon lengths.

Ellipsoid (default; muscleopt.paths.wrapping.wrap_ellipsoid):

Segments whose straight line crosses an elongated ellipsoid (radii like the
Arnold 2010 model's), N per call, for each wrap method; prints the best of
several runs in CPU milliseconds. ``--compare DIR`` also runs a copy of the
wrapping package kept in DIR (e.g. the previous implementation) on the same
segments and prints its time and the largest difference of r1, r2 and length.

    .venv/bin/python benchmarks/bench_wrapping.py [--n 1000] [--compare /tmp/old/wrapping]

``--ellipsoid-compiled``: also the compiled kernel (numba, _ellipsoid_kernel)
on the same segments, checked equal to the numpy code bit for bit (its
start-up printed on its own).

``--cylinder``: the cylinder's µs per segment (one and several wraps in the
path: the tangent-point sliding), numpy code and compiled kernel (numba,
issue 29) on the same segments, checked equal bit for bit. ``--lengths``:
Rajagopal2016's musculotendon lengths at random poses (the muscles with wrap
objects), CPU µs per muscle-pose, both ways, and the wrapped-path part alone
(``wrapped_path_length``: path.py's numpy, or the compiled _path_kernel). CPU time (process_time), best of
--reps; the compiled kernel's start-up (numba's import and cache load) is
printed on its own.

    .venv/bin/python benchmarks/bench_wrapping.py --cylinder --lengths [--poses 2000]
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
import types
from pathlib import Path

import numpy as np

from muscleopt.paths.wrapping.ellipsoid import wrap_ellipsoid

DIMS = (0.0218, 0.2, 0.0215)


def segments(n: int, seed: int = 0):
    """n segments p1->p2 outside the ellipsoid that mostly cross it."""
    rng = np.random.default_rng(seed)
    a = np.asarray(DIMS)
    c = rng.uniform(-0.6, 0.6, (n, 3)) * a                      # a point inside
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return c - 3.0 * a.max() * d, c + 3.0 * a.max() * d


def best_ms(fn, args, reps: int) -> float:
    best = np.inf
    for _ in range(reps):
        started = time.process_time()
        fn(*args)
        best = min(best, time.process_time() - started)
    return best * 1e3


def load_copy(directory: str):
    pkg = types.ModuleType("_wrapping_copy")
    pkg.__path__ = [directory]
    sys.modules["_wrapping_copy"] = pkg
    return importlib.import_module("_wrapping_copy.ellipsoid").wrap_ellipsoid


def max_difference(a, b) -> float:
    if not (np.array_equal(a.status, b.status) and np.array_equal(a.has_path, b.has_path)):
        return np.inf
    worst = 0.0
    for field in ("r1", "r2", "length"):
        x, y = getattr(a, field), getattr(b, field)
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            return np.inf
        ok = ~np.isnan(x)
        if ok.any():
            worst = max(worst, float(np.abs(x[ok] - y[ok]).max()))
    return worst


SHARED = Path(__file__).resolve().parents[2] / "shared" / "models"
POLICY = "MUSCLEOPT_WRAP_KERNELS"


def with_policy(policy: str, fn, *args):
    os.environ[POLICY] = policy
    try:
        return fn(*args)
    finally:
        del os.environ[POLICY]


def best_cpu(policy: str, fn, args, reps: int) -> float:
    """Best CPU seconds of fn(*args) over reps, under a kernel policy."""
    return with_policy(policy, lambda: min(_cpu(fn, args) for _ in range(reps)))


def _cpu(fn, args) -> float:
    started = time.process_time()
    fn(*args)
    return time.process_time() - started


def start_compiled() -> None:
    from muscleopt.paths.wrapping import load_compiled_kernels

    started = time.process_time()
    if not load_compiled_kernels():
        sys.exit("numba is not installed: no compiled kernel to measure")
    print(f"compiled kernels' start-up (numba import, cache load): "
          f"{time.process_time() - started:.2f} s CPU")


def bench_cylinder(n: int, reps: int) -> None:
    from muscleopt.paths.wrapping.cylinder import wrap_cylinder

    rng = np.random.default_rng(29)
    p1, p2 = rng.normal(size=(n, 3)) * 0.08, rng.normal(size=(n, 3)) * 0.08
    for single in (True, False):
        call = (p1, p2, 0.03, 0.2, "x", single)
        a = with_policy("numpy", wrap_cylinder, *call)
        b = with_policy("compiled", wrap_cylinder, *call)
        same = max_difference(a, b) == 0.0
        slow, fast = (best_cpu(p, wrap_cylinder, call, reps) for p in ("numpy", "compiled"))
        print(f"cylinder {'one wrap ' if single else 'several '} N={n} wrapped="
              f"{int(a.wrapped.sum()):6d}  numpy {slow / n * 1e6:6.2f} us/segment  compiled "
              f"{fast / n * 1e6:6.3f} us/segment  ({slow / fast:5.1f}x, same bits: {same})")


def rajagopal_wrapped_case(poses: int):
    """Rajagopal2016's skeleton, ``poses`` random poses (fixed seed) and its
    muscles with wrap objects: the lengths case of issue 29 (also used by
    bench_lengths.py and bench_goals.py)."""
    from muscleopt.io import read_osim
    from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
    from muscleopt.paths.moment_arms import independent_coordinates

    path = SHARED / "opensim-models" / "Rajagopal2016.osim"
    if not path.exists():
        sys.exit(f"{path} is not here")
    model = read_osim(path)
    skeleton = build_skeleton(model)
    rng = np.random.default_rng(29)
    given = {c: rng.uniform(*model.coordinates[c].range, poses)
             for c in independent_coordinates(skeleton)}
    coordinates = coordinate_values(skeleton, given, poses)
    wrapped = [m for m, muscle in model.muscles.items() if muscle.wraps]
    return skeleton, coordinates, wrapped


def bench_lengths(poses: int, reps: int) -> None:
    from muscleopt.kinematics.skeleton import body_placements, configurations
    from muscleopt.paths.length import musculotendon_lengths, path_points, wrap_frame
    from muscleopt.paths.wrapping import wrapped_path_length

    skeleton, coordinates, wrapped = rajagopal_wrapped_case(poses)
    model = skeleton.model
    call = (skeleton, coordinates, wrapped)
    a = with_policy("numpy", musculotendon_lengths, *call)
    b = with_policy("compiled", musculotendon_lengths, *call)
    same = all(np.array_equal(a[m], b[m]) for m in wrapped)
    pairs = len(wrapped) * poses
    slow, fast = (best_cpu(p, musculotendon_lengths, call, reps) for p in ("numpy", "compiled"))
    print(f"Rajagopal2016 lengths, {len(wrapped)} wrapped muscles x {poses} poses: numpy "
          f"{slow / pairs * 1e6:5.2f} us/muscle-pose, compiled {fast / pairs * 1e6:5.2f} "
          f"({slow / fast:4.1f}x, same bits: {same})")
    # The wrapped-path part alone (wrapped_path_length on the muscles' points
    # and wrap frames, computed beforehand), and the rest (placements, path
    # points and wrap frames), each measured on its own.
    def the_rest():
        placements = body_placements(skeleton, configurations(skeleton, coordinates))
        inputs = []
        for m in wrapped:
            muscle = model.muscles[m]
            points, active = path_points(skeleton, muscle, coordinates, placements)
            wraps = [(model.wrap_objects[w.wrap_object], w) for w in muscle.wraps]
            wraps = [(wrap, path_wrap) for wrap, path_wrap in wraps if wrap.active]
            inputs.append((points, active, wraps,
                           [wrap_frame(w, placements) for w, _ in wraps]))
        return inputs

    inputs = the_rest()

    def wrap_part():
        for args in inputs:
            wrapped_path_length(*args)

    rest = best_cpu("numpy", the_rest, (), reps)
    print(f"  placements, path points, wrap frames {rest / pairs * 1e6:5.2f} us/muscle-pose")
    for policy in ("numpy", "compiled"):
        part = best_cpu(policy, wrap_part, (), reps)
        print(f"  wrapped path ({policy}) {part / pairs * 1e6:5.2f} us/muscle-pose")
    sliding = measure_sliding(call, poses, reps)
    print(f"  cylinder sliding: {sliding['segments']:.1f} segments and "
          f"{sliding['iterations']:.0f} iterations a pose, {sliding['ns']:.0f} ns an iteration, "
          f"{sliding['us_a_pose']:.1f} us a pose = {sliding['us_a_pose'] / len(wrapped):.2f} "
          f"us/muscle-pose by itself")


def measure_sliding(call, poses: int, reps: int) -> dict:
    """The cylinders' tangent-point sliding (WrapCylinder's restart loop,
    paths of two or more wraps) alone: its segments (caught from the numpy
    path, each distinct one once, as the compiled path's memo does), its
    iterations, and the compiled _slide over them (a pose: segments,
    iterations, µs; ns an iteration). Each iteration is one arctan2, two
    sine-cosine pairs and a chain of roots and quotients that depend on each
    other: a floor for the lengths case as long as the results are OpenSim's."""
    from numba import njit

    from muscleopt.paths.length import musculotendon_lengths
    from muscleopt.paths.wrapping import _cylinder_kernel, cylinder

    caught = []
    spiral = cylinder._spiral

    def catching(p1, p2, r1, r2, long_wrap, radius, single_wrap):
        if not single_wrap:
            caught.append(np.column_stack([p1, p2, r1, r2, long_wrap, np.full(len(p1), radius)]))
        return spiral(p1, p2, r1, r2, long_wrap, radius, single_wrap)

    cylinder._spiral = catching
    try:
        with_policy("numpy", musculotendon_lengths, *call)
    finally:
        cylinder._spiral = spiral
    rows = np.unique(np.concatenate(caught), axis=0)
    slide = _cylinder_kernel._slide

    @njit
    def run(rows):
        total = 0
        for i in range(rows.shape[0]):
            r = rows[i]
            total += slide((r[0], r[1], r[2]), (r[3], r[4], r[5]), (r[6], r[7], r[8]),
                           (r[9], r[10], r[11]), r[12] != 0.0, r[13])[3]
        return total

    iterations = run(rows)
    seconds = min(_cpu(run, (rows,)) for _ in range(reps))
    return {"segments": rows.shape[0] / poses, "iterations": iterations / poses,
            "ns": seconds / iterations * 1e9, "us_a_pose": seconds / poses * 1e6}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--compare", metavar="DIR")
    parser.add_argument("--cylinder", action="store_true")
    parser.add_argument("--lengths", action="store_true")
    parser.add_argument("--poses", type=int, default=2000)
    parser.add_argument("--ellipsoid-compiled", action="store_true")
    args = parser.parse_args()
    if args.cylinder or args.lengths:
        start_compiled()
        if args.cylinder:
            bench_cylinder(max(args.n, 20000), args.reps)
        if args.lengths:
            bench_lengths(args.poses, args.reps)
        return
    other = load_copy(args.compare) if args.compare else None
    if args.ellipsoid_compiled:
        start_compiled()
    p1, p2 = segments(args.n)
    for method in ("hybrid", "midpoint", "axial"):
        for quadrant in ("all", "+x"):
            call = (p1, p2, DIMS, quadrant, method)
            result = with_policy("numpy", wrap_ellipsoid, *call)
            line = (f"{method:9s} {quadrant:4s} N={args.n} wrapped={int(result.has_path.sum()):5d}"
                    f"  {best_cpu('numpy', wrap_ellipsoid, call, args.reps) * 1e3:8.1f} ms")
            if args.ellipsoid_compiled:
                fast = best_cpu("compiled", wrap_ellipsoid, call, args.reps) * 1e3
                same = max_difference(result, with_policy("compiled", wrap_ellipsoid, *call)) == 0
                line += f"  compiled {fast:7.1f} ms (same bits: {same})"
            if other is not None:
                line += (f"  copy {best_ms(other, call, args.reps):8.1f} ms"
                         f"  max |diff| {max_difference(result, other(*call)):.1e} m")
            print(line)


if __name__ == "__main__":
    main()
