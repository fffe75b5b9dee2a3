"""The compiled wrap kernels (numba), loaded lazily and only where they pay.

A kernel module (``_cylinder_kernel``) computes what its surface's numpy code
computes, segment by segment, with the same operations in the same order: the
results are the same bit for bit, so which one runs is a matter of speed only.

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


KERNELS = ("_cylinder_kernel", "_path_kernel")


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
