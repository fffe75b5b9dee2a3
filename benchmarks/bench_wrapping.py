"""Per-call speed of the ellipsoid wrap (muscleopt.paths.wrapping.wrap_ellipsoid).

Segments whose straight line crosses an elongated ellipsoid (radii like the
Arnold 2010 model's), N per call, for each wrap method; prints the best of
several runs in CPU milliseconds. ``--compare DIR`` also runs a copy of the
wrapping package kept in DIR (e.g. the previous implementation) on the same
segments and prints its time and the largest difference of r1, r2 and length.

    .venv/bin/python benchmarks/bench_wrapping.py [--n 1000] [--compare /tmp/old/wrapping]
"""
from __future__ import annotations

import argparse
import importlib
import sys
import time
import types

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--compare", metavar="DIR")
    args = parser.parse_args()
    other = load_copy(args.compare) if args.compare else None
    p1, p2 = segments(args.n)
    for method in ("hybrid", "midpoint", "axial"):
        for quadrant in ("all", "+x"):
            call = (p1, p2, DIMS, quadrant, method)
            result = wrap_ellipsoid(*call)
            line = (f"{method:9s} {quadrant:4s} N={args.n} wrapped={int(result.has_path.sum()):5d}"
                    f"  {best_ms(wrap_ellipsoid, call, args.reps):8.1f} ms")
            if other is not None:
                line += (f"  copy {best_ms(other, call, args.reps):8.1f} ms"
                         f"  max |diff| {max_difference(result, other(*call)):.1e} m")
            print(line)


if __name__ == "__main__":
    main()
