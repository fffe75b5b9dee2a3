"""The compiled wrap kernels (numba), loaded lazily and only where they pay.

A kernel module (``_cylinder_kernel``) computes what its surface's numpy code
computes, segment by segment, with the same operations in the same order: the
results are the same bit for bit, so which one runs is a matter of speed only.
``_path_kernel`` is path.py's wrapped path (GeometryPath::applyWrapObjects)
pose by pose; path.py uses it when the policy allows and every wrap of the
path has a compiled surface kernel (``_path_kernel.COMPILED_SURFACES``).

The per-segment contract of a surface kernel: module ``_<surface>_kernel.py``
(``_cylinder_kernel``, ``_sphere_kernel``, ``_ellipsoid_kernel``,
``_torus_kernel``: the names ``_path_kernel._SURFACE_MODULES`` imports)
defines an ``@njit(cache=True)`` function

    wrap_segment(p1, p2, dims, axis, sign, method, single_wrap)
        -> (status, r1, r2, length, has_path)

p1, p2: UniTuple(float64, 3), the segment's end points in the surface frame;
dims: a 1-D float64 array of the surface's sizes in the order of its
dimensions dataclass's fields (cylinder: radius, length; sphere: radius;
ellipsoid: the 3 radii; torus: inner, outer); axis, sign: ints from
``_common.parse_quadrant`` (sign 0: all); method: int, 0 hybrid, 1 midpoint,
2 axial; single_wrap: bool, the path has one wrap. Returns status (int,
``_common``'s NO_WRAP .. MANDATORY_WRAP), r1, r2 (UniTuple(float64, 3),
surface frame; NaN where the numpy surface leaves them NaN), length (float64,
0.0 where not wrapped) and has_path (bool): the numpy surface's row for that
segment, bit for bit. It must be a pure function of its arguments (the path
kernel reuses a segment's result in a later pass of the same pose).

Choice (environment variable MUSCLEOPT_WRAP_KERNELS):
- ``auto`` (default): the compiled kernels once numba is imported (e.g. by
  ``load_compiled_kernels``, which a cohort calls before forking its workers),
  numpy otherwise. A process pays ~1 s of CPU to start numba and load a kernel
  from the cache (numba 0.68: import 0.35 s, LLVM and the cached code 0.5 s):
  a single `scale` would not win it back.
- ``numpy``: never compiled. ``compiled``: always when numba is installed.

numba's on-disk cache (``cache=True``) keeps the machine code next to the
sources (``__pycache__``), or in the user's cache folder when that is read-only;
NUMBA_CACHE_DIR moves it. The first process that needs a kernel compiles it
(a few seconds), later ones load it.
"""
from __future__ import annotations

import functools
import importlib
import os
import sys

POLICY_VARIABLE = "MUSCLEOPT_WRAP_KERNELS"
POLICIES = ("auto", "numpy", "compiled")


def policy() -> str:
    value = os.environ.get(POLICY_VARIABLE, "auto").strip().lower() or "auto"
    return value if value in POLICIES else "auto"


@functools.cache
def _module(name: str):
    try:
        return importlib.import_module(f"{__package__}.{name}")
    except ImportError:  # numba not installed (or not for this platform)
        return None
    except RuntimeError:  # numba finds no writable cache folder ("no locator available")
        return None
    # (numba loads a kernel's machine code at its first call: load_compiled_kernels
    # calls each module's warm_up.)


def kernel_module(name: str):
    """The compiled kernel module ``name``, or None to use the numpy code."""
    chosen = policy()
    if chosen == "numpy":
        return None
    if chosen == "auto" and "numba" not in sys.modules:
        return None
    return _module(name)


KERNELS = ("_cylinder_kernel", "_ellipsoid_kernel", "_path_kernel")


def load_compiled_kernels() -> bool:
    """Import numba and every compiled kernel now (from numba's cache when
    there), so that the calls that follow use them (policy ``auto``): for a
    process about to evaluate many paths, e.g. before a cohort's workers are
    forked. False when numba is not installed or the policy is ``numpy``."""
    if policy() == "numpy":
        return False
    modules = [_module(name) for name in KERNELS]
    if any(module is None for module in modules):
        return False
    for module in modules:
        module.warm_up()
    return True
