"""Muscle path wrapping as OpenSim 4.6 computes it, vectorized over poses.

Surfaces (each in its own frame, arrays of segments p1->p2; registered, with
their typed dimensions, in :mod:`.surfaces`):
:func:`wrap_cylinder`, :func:`wrap_sphere`, :func:`wrap_ellipsoid`,
:func:`wrap_torus`, returning a :class:`WrapResult`. The path:
:func:`wrapped_path_length` (GeometryPath's length with its PathWraps) and
:func:`compute_wrapped_path` (the same with per-wrap details).

Units: metres, radians.
"""
from ._common import (INSIDE_RADIUS, MANDATORY_WRAP, NO_WRAP, WRAPPED, WrapResult,
                      parse_quadrant)
from ._compiled import (SAVED_SECONDS, kernels_would_pay, load_compiled_kernels,
                        load_compiled_kernels_if_they_pay)
from .cylinder import wrap_cylinder
from .ellipsoid import closest_point_on_ellipsoid, wrap_ellipsoid
from .path import WrappedPath, compute_wrapped_path, wrap_segment, wrapped_path_length
from .sphere import wrap_sphere
from .surfaces import (WRAP_SURFACE_REGISTRY, WRAP_TYPES, WrapSurface, dimensions_from_tags,
                       wrap_surface)
from .torus import wrap_torus

__all__ = [
    "NO_WRAP", "INSIDE_RADIUS", "WRAPPED", "MANDATORY_WRAP", "WrapResult", "WrappedPath",
    "parse_quadrant", "wrap_cylinder", "wrap_sphere", "wrap_ellipsoid", "wrap_torus",
    "closest_point_on_ellipsoid", "wrap_segment", "wrapped_path_length", "compute_wrapped_path",
    "load_compiled_kernels", "load_compiled_kernels_if_they_pay", "kernels_would_pay",
    "SAVED_SECONDS",
    "WrapSurface", "WRAP_SURFACE_REGISTRY", "WRAP_TYPES", "wrap_surface", "dimensions_from_tags",
]
