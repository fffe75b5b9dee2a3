"""One registry per extension point: the muscle types (mechanics) and the wrap
surfaces (paths/wrapping) are the only lists; the readers, the URDF schema
and the path dispatch derive from them."""
from __future__ import annotations

import re

import numpy as np
import pytest
from lxml import etree

from conftest import SAMPLE_MODELS
from muscleopt.errors import ModelError
from muscleopt.io.formats import osim as osim_reader
from muscleopt.io.formats import urdf as urdf_reader
from muscleopt.io.formats.urdf_schema import XSD
from muscleopt.mechanics import MUSCLE_TYPE_REGISTRY, SUPPORTED_TYPES, muscle_type
from muscleopt.model.description import Source, Transform, WrapObject
from muscleopt.paths.wrapping import (NO_WRAP, WRAP_SURFACE_REGISTRY, dimensions_from_tags,
                                      wrap_segment, wrap_surface)
from muscleopt.paths.wrapping.cylinder import CylinderDimensions, wrap_cylinder
from muscleopt.paths.wrapping.ellipsoid import EllipsoidDimensions, wrap_ellipsoid
from muscleopt.paths.wrapping.sphere import wrap_sphere
from muscleopt.paths.wrapping.torus import TorusDimensions, wrap_torus

XS = "{http://www.w3.org/2001/XMLSchema}"


def _schema_choice_elements():
    root = etree.fromstring(XSD.encode())
    muscles = root.find(f"{XS}element[@name='muscles']")
    return [e.get("name") for e in muscles.iter(f"{XS}element")][1:]


def test_readers_and_schema_accept_exactly_the_registered_muscle_types():
    names = [t.name for t in MUSCLE_TYPE_REGISTRY]
    assert len(set(names)) == len(names)
    assert osim_reader.MUSCLE_TYPES == tuple(t.name for t in MUSCLE_TYPE_REGISTRY if t.opensim)
    assert "Hill" not in osim_reader.MUSCLE_TYPES  # muscleopt's own: URDF <Muscle> only
    assert urdf_reader.MUSCLE_TYPES == tuple(t.xml_element for t in MUSCLE_TYPE_REGISTRY if t.urdf)
    assert "MuJoCoMuscle" not in urdf_reader.MUSCLE_TYPES + osim_reader.MUSCLE_TYPES  # MJCF only
    elements = _schema_choice_elements()
    assert [e for e in elements if e in urdf_reader.MUSCLE_TYPES] == list(urdf_reader.MUSCLE_TYPES)
    assert muscle_type("Hill").xml_element == "Muscle"
    # Read but not computed: no builder, so not in SUPPORTED_TYPES.
    assert muscle_type("Millard2012AccelerationMuscle").build is None
    assert "Millard2012AccelerationMuscle" not in SUPPORTED_TYPES
    assert muscle_type("NoSuchMuscle") is None


def test_the_osim_reader_checks_the_registered_lower_bounds(tmp_path):
    source = (SAMPLE_MODELS / "leg_reference.osim").read_text()
    start = source.index('<Thelen2003Muscle name="glut_med_r">')
    flen = re.compile(r"<Flen>[^<]*</Flen>")
    assert flen.search(source, start)

    def with_flen(value):
        found = flen.search(source, start)
        path = tmp_path / f"flen_{value}.osim"
        path.write_text(source[:found.start()] + f"<Flen>{value}</Flen>" + source[found.end():])
        return path

    assert osim_reader.read_osim(with_flen(1.8)).muscles["glut_med_r"].properties["Flen"] == 1.8
    assert muscle_type("Thelen2003Muscle").lower_bounds["Flen"] == 1.0
    with pytest.raises(ModelError, match="Flen> must be greater than 1"):
        osim_reader.read_osim(with_flen(1.0))


def test_schema_declares_every_registered_surface_with_its_size_elements():
    assert osim_reader.WRAP_TYPES == urdf_reader.WRAP_TYPES == tuple(s.type for s in WRAP_SURFACE_REGISTRY)
    root = etree.fromstring(XSD.encode())
    elements = _schema_choice_elements()
    for surface in WRAP_SURFACE_REGISTRY:
        assert surface.type in elements
        declared = root.find(f"{XS}complexType[@name='{surface.type}']")
        sizes = {e.get("name"): e.get("type") for e in declared.iter(f"{XS}element")}
        for size in surface.size_tags:
            assert sizes[size.tag] == size.xsd_type


def test_typed_dimensions_from_the_size_elements():
    assert dimensions_from_tags("WrapCylinder", {"radius": 0.02, "length": 0.1}) == \
        CylinderDimensions(radius=0.02, length=0.1)
    assert dimensions_from_tags("WrapEllipsoid", {"dimensions": np.array([0.03, 0.02, 0.045])}) == \
        EllipsoidDimensions(radii=(0.03, 0.02, 0.045))
    assert dimensions_from_tags("WrapTorus", {"inner_radius": 0.01, "outer_radius": 0.05}) == \
        TorusDimensions(inner_radius=0.01, outer_radius=0.05)
    assert [s.tag for s in wrap_surface("WrapEllipsoid").size_tags] == ["dimensions"]
    assert wrap_surface("WrapNothing") is None


SIZES = {"WrapCylinder": {"radius": 0.02, "length": 0.1}, "WrapSphere": {"radius": 0.025},
         "WrapEllipsoid": {"dimensions": (0.03, 0.02, 0.045)},
         "WrapTorus": {"inner_radius": 0.01, "outer_radius": 0.05}}


@pytest.mark.parametrize("kind", [s.type for s in WRAP_SURFACE_REGISTRY])
def test_path_dispatches_through_the_registry(kind, rng):
    """wrap_segment gives exactly the surface function's result."""
    sizes = SIZES[kind]
    wrap_object = WrapObject("w", kind, "ground", Transform(np.eye(3), np.zeros(3)), True, "all",
                             dimensions_from_tags(kind, sizes), Source("test"))
    p1 = rng.uniform(-0.08, 0.08, (200, 3))
    p2 = rng.uniform(-0.08, 0.08, (200, 3))
    got = wrap_segment(wrap_object, "hybrid", p1, p2, True)
    direct = {"WrapCylinder": lambda: wrap_cylinder(p1, p2, 0.02, 0.1, "all", True),
              "WrapSphere": lambda: wrap_sphere(p1, p2, 0.025, "all"),
              "WrapEllipsoid": lambda: wrap_ellipsoid(p1, p2, (0.03, 0.02, 0.045), "all", "hybrid"),
              "WrapTorus": lambda: wrap_torus(p1, p2, 0.01, 0.05, "all", True)}[kind]()
    assert np.count_nonzero(got.status != NO_WRAP) > 0
    np.testing.assert_array_equal(got.status, direct.status)
    np.testing.assert_array_equal(got.length, direct.length)
    np.testing.assert_array_equal(got.r1, direct.r1)
