"""The wrap surfaces muscleopt computes: one registry entry per OpenSim wrap
object type. Each entry names the type (the XML element of .osim and URDF
muscles files), its typed dimensions dataclass, whose fields say which XML
elements hold the sizes (``_common.size_tag``), and its wrap function. The
readers (io/osim.py, io/urdf.py), the URDF schema and the path
(``path.wrap_segment``) use only this registry.

A wrap function takes (p1, p2, dimensions, quadrant, method, single_wrap):
segments p1->p2 ((N, 3), metres, in the surface frame), the surface's
dimensions, its quadrant, the PathWrap's method ("hybrid", "midpoint",
"axial") and whether it is the path's only wrap; it returns a WrapResult.
``independent_rows``: each segment's result is the same bit for bit whatever
other segments share the call, so the path may wrap all the segments of a
pass in one call. The ellipsoid's rows are independent too since it sums
its polyline in order (session 6), but it is left False: one call a segment
skips the segments after a MANDATORY_WRAP, and its segments are costly (test2
0.84 -> 0.88 s with True). The torus is not checked.

Units: metres.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from . import cylinder, ellipsoid, sphere, torus
from ._common import WrapResult


@dataclass(frozen=True)
class SizeTag:
    """One size of a surface: its dimensions field, the XML element that
    holds it, how many numbers that holds, and its XML Schema type."""

    field: str
    tag: str
    count: int
    xsd_type: str


@dataclass(frozen=True)
class WrapSurface:
    type: str  # OpenSim's class name, the XML element
    dimensions: type  # a frozen dataclass whose fields carry size_tag metadata
    wrap: Callable[..., WrapResult]
    independent_rows: bool = False

    @property
    def size_tags(self) -> tuple[SizeTag, ...]:
        return tuple(SizeTag(f.name, f.metadata["tag"], f.metadata["count"], f.metadata["xsd_type"])
                     for f in dataclasses.fields(self.dimensions))

    def dimensions_from_tags(self, values: Mapping[str, Any]):
        """The typed dimensions from {XML element: value} (a number, or a
        sequence of ``count`` numbers)."""
        fields = {}
        for size in self.size_tags:
            value = values[size.tag]
            fields[size.field] = (float(value) if size.count == 1
                                  else tuple(float(v) for v in value))
        return self.dimensions(**fields)


# The registry.
WRAP_SURFACE_REGISTRY: tuple[WrapSurface, ...] = (
    WrapSurface("WrapCylinder", cylinder.CylinderDimensions, cylinder.wrap_segments,
                independent_rows=True),
    WrapSurface("WrapSphere", sphere.SphereDimensions, sphere.wrap_segments,
                independent_rows=True),
    WrapSurface("WrapEllipsoid", ellipsoid.EllipsoidDimensions, ellipsoid.wrap_segments),
    WrapSurface("WrapTorus", torus.TorusDimensions, torus.wrap_segments),
)

_BY_TYPE = {s.type: s for s in WRAP_SURFACE_REGISTRY}
WRAP_TYPES = tuple(_BY_TYPE)


def wrap_surface(kind: str) -> WrapSurface | None:
    """The registered surface of wrap object type ``kind`` (None if there is none)."""
    return _BY_TYPE.get(kind)


def dimensions_from_tags(kind: str, values: Mapping[str, Any]):
    """Typed dimensions of a ``kind`` surface from {XML element: value}."""
    return _BY_TYPE[kind].dimensions_from_tags(values)
