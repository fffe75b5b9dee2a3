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
  ``load_compiled_kernels``, which a cohort calls before forking its workers,
  or ``load_compiled_kernels_if_they_pay``, which a plan calls when its wraps
  would keep the numpy code busy long enough), numpy otherwise. A process
  pays ~0.5 s of CPU to start numba and load the kernels from its cache
  (numba 0.68: import 0.25 s, the kernel modules 0.07 s, its typing and
  target registries and the cached code 0.22 s): a small `scale` would not
  win it back.
- ``numpy``: never compiled. ``compiled``: always when numba is installed.

numba's first compile or cache load of a process imports numba.np.arraymath,
whose ``_check_blas`` imports scipy.linalg (0.2 s: scipy's array-API shims)
only to learn whether np.dot may call BLAS. The kernels are scalar code
without BLAS: while they load, that import fails at once, and numba's flag is
then set as its check would have set it (``_without_scipy_linalg``), so other
numba code of the process keeps np.dot on BLAS (numba's dot imports
scipy.linalg itself when it compiles one).

numba's on-disk cache (``cache=True``) keeps the machine code next to the
sources (``__pycache__``), or in the user's cache folder when that is read-only;
NUMBA_CACHE_DIR moves it. The first process that needs a kernel compiles it
(a few seconds), later ones load it.
"""
from __future__ import annotations

import contextlib
import functools
import importlib
import importlib.util
import os
import sys
import threading
from pathlib import Path

POLICY_VARIABLE = "MUSCLEOPT_WRAP_KERNELS"
POLICIES = ("auto", "numpy", "compiled")


def policy() -> str:
    value = os.environ.get(POLICY_VARIABLE, "auto").strip().lower() or "auto"
    return value if value in POLICIES else "auto"


@functools.cache
def _module(name: str):
    """The kernel module ``name`` with its machine code loaded (numba loads
    or compiles it at a first call: its warm_up makes that call), or None."""
    try:
        with _without_scipy_linalg():
            module = importlib.import_module(f"{__package__}.{name}")
            module.warm_up()
        return module
    except Exception:
        # numba not installed (ImportError), without a writable cache folder ("no
        # locator available": RuntimeError) or broken otherwise: the numpy code, the
        # same results (a job that loads the kernels by itself must not fail by them).
        return None


_BLAS_PROBE = "scipy.linalg.cython_blas"  # what numba.np.arraymath._check_blas imports


@contextlib.contextmanager
def _without_scipy_linalg():
    """numba's BLAS probe, made to fail at once while the kernels load (a
    None in sys.modules stops an import before its parent packages run),
    then numba's answer set to what the probe finds when scipy is installed:
    BLAS there. Nothing is done when numba or scipy.linalg is already in, nor
    while other threads run (one of them could be importing scipy.linalg)."""
    if (threading.active_count() > 1
            or any(name in sys.modules
                   for name in ("numba.np.arraymath", "scipy.linalg", _BLAS_PROBE))):
        yield
        return
    sys.modules[_BLAS_PROBE] = None
    try:
        yield
    finally:
        if _BLAS_PROBE in sys.modules and sys.modules[_BLAS_PROBE] is None:
            del sys.modules[_BLAS_PROBE]
        arraymath = sys.modules.get("numba.np.arraymath")
        if (getattr(arraymath, "_HAVE_BLAS", None) is False
                and importlib.util.find_spec("scipy") is not None):
            arraymath._HAVE_BLAS = True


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
    return all(_module(name) is not None for name in KERNELS)


# What the compiled path saves a wrapped muscle-pose against the numpy code,
# CPU seconds, by surface, measured on whole scales in one process under both
# policies: Rajagopal2016 onto itself at N = 10, 1.82 -> 0.83 s over 2 x
# 102,500 wrapped muscle-poses (cylinders); test2 at N = 10, 0.70 -> 0.22 s
# over 15,200 (ellipsoids; its target has no wraps). Spheres taken as
# cylinders; no torus kernel.
SAVED_SECONDS = {"WrapCylinder": 5e-6, "WrapSphere": 5e-6, "WrapEllipsoid": 32e-6}
START_UP_SECONDS = 0.5  # numba's import and cache load, in a process (above)
# A first compile (no machine code cached for these sources yet) is ~16 s of CPU.
FIRST_COMPILE_SECONDS = 16.0


def kernels_would_pay(numpy_seconds_saved: float) -> bool:
    """Whether loading the compiled kernels now (policy ``auto``) pays within
    a job whose wraps the compiled code would do ``numpy_seconds_saved``
    faster (``SAVED_SECONDS``): twice numba's start-up when the kernels' machine
    code is cached for these sources (``_cached``), the first compile too
    otherwise. Cheap: nothing is imported."""
    if policy() != "auto" or "numba" in sys.modules:
        return False  # numpy only, or already decided (compiled, or numba is in)
    if importlib.util.find_spec("numba") is None:
        return False
    cost = START_UP_SECONDS + (0.0 if _cached() else FIRST_COMPILE_SECONDS)
    return numpy_seconds_saved > 2.0 * cost


def load_compiled_kernels_if_they_pay(numpy_seconds_saved: float) -> bool:
    """``load_compiled_kernels`` when ``kernels_would_pay``; whether it did."""
    return kernels_would_pay(numpy_seconds_saved) and load_compiled_kernels()


def _cached(here: Path = Path(__file__).parent) -> bool:
    """Whether numba's cache beside the sources in ``here`` (its in-tree
    cache: ``__pycache__``, where a writable checkout or install keeps it)
    holds an index of every kernel module newer than the module's source (the
    path kernel's newer than every surface kernel's too: it compiles them in).
    numba checks the index itself; this only predicts its answer (a cache
    elsewhere, e.g. for a read-only install, counts as none)."""
    cache = here / "__pycache__"
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    sources = {name: here / f"{name}.py" for name in KERNELS}
    surfaces = [path for path in here.glob("_*_kernel.py") if path.name != "_path_kernel.py"]
    try:
        for name, source in sources.items():
            newest = max((index.stat().st_mtime for index in cache.glob(f"{name}.*.{tag}.nbi")),
                         default=None)
            needed = [source] + (surfaces if name == "_path_kernel" else [])
            if newest is None or newest < max(path.stat().st_mtime for path in needed):
                return False
    except OSError:
        return False
    return True
