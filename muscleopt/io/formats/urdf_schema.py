"""The XML Schema (XSD 1.0) of muscleopt's muscles document for URDF models.

The same ``<muscles>`` element is either embedded in a URDF (a child of
``<robot>``, which URDF parsers ignore) or the root of a separate muscles
file. The schema checks structure and value syntax; muscleopt.io.formats.urdf then
checks what a schema cannot (links, joints, wrap objects and coordinates that
exist; the required muscle properties; unique names). docs/urdf-muscles.md
documents both.

Print the schema, e.g. to validate files with other tools::

    python -m muscleopt.io.formats.urdf_schema > urdf_muscles.xsd
"""
from __future__ import annotations

from functools import lru_cache

from muscleopt.mechanics.muscles import MUSCLE_TYPE_REGISTRY
from muscleopt.paths.wrapping.surfaces import WRAP_SURFACE_REGISTRY

# The muscle elements, from the muscle-type registry ("Muscle" names no
# OpenSim type: muscleopt's dimensionless Hill model).
MUSCLE_TYPES = tuple(t.xml_element for t in MUSCLE_TYPE_REGISTRY if t.urdf)

_MUSCLE_ELEMENTS = "\n".join(
    f'        <xs:element name="{name}" type="Muscle"/>' for name in MUSCLE_TYPES)


def _wrap_object_type(surface) -> str:
    # One complexType per registered wrap surface: the placement elements
    # every wrap object has, then its size elements.
    sizes = "".join(f'\n      <xs:element name="{size.tag}" type="{size.xsd_type}"/>'
                    for size in surface.size_tags)
    return f"""  <xs:complexType name="{surface.type}">
    <xs:all>
      <xs:element name="xyz_body_rotation" type="vector3" minOccurs="0"/>
      <xs:element name="translation" type="vector3" minOccurs="0"/>
      <xs:element name="active" type="flag" minOccurs="0"/>
      <xs:element name="quadrant" type="quadrant" minOccurs="0"/>{sizes}
    </xs:all>
    <xs:attributeGroup ref="onLink"/>
  </xs:complexType>"""


_WRAP_ELEMENTS = "\n".join(f'        <xs:element name="{s.type}" type="{s.type}"/>'
                            for s in WRAP_SURFACE_REGISTRY)
_WRAP_OBJECT_TYPES = "\n".join(_wrap_object_type(s) for s in WRAP_SURFACE_REGISTRY)

XSD = f"""<?xml version="1.0" encoding="UTF-8"?>
<!-- muscleopt muscles document for URDF models, version 1 (docs/urdf-muscles.md). -->
<xs:schema xmlns:xs="http://www.w3.org/2001/XMLSchema" elementFormDefault="unqualified">

  <!-- Finite numbers (no INF or NaN) and whitespace-separated lists of them. -->
  <xs:simpleType name="number">
    <xs:restriction base="xs:double">
      <xs:pattern value="[+\\-]?([0-9]+(\\.[0-9]*)?|\\.[0-9]+)([eE][+\\-]?[0-9]+)?"/>
    </xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="positive">
    <xs:restriction base="number"><xs:minExclusive value="0"/></xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="nonNegative">
    <xs:restriction base="number"><xs:minInclusive value="0"/></xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="numberList">
    <xs:list itemType="number"/>
  </xs:simpleType>
  <xs:simpleType name="vector3">
    <xs:restriction base="numberList"><xs:length value="3"/></xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="pair">
    <xs:restriction base="numberList"><xs:length value="2"/></xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="nonNegativeList">
    <xs:list itemType="nonNegative"/>
  </xs:simpleType>
  <xs:simpleType name="radii">
    <xs:restriction base="nonNegativeList"><xs:length value="3"/></xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="integerPair">
    <xs:restriction>
      <xs:simpleType><xs:list itemType="xs:integer"/></xs:simpleType>
      <xs:length value="2"/>
    </xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="flag">
    <xs:restriction base="xs:string">
      <xs:enumeration value="true"/><xs:enumeration value="false"/>
    </xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="name">
    <xs:restriction base="xs:string">
      <xs:minLength value="1"/><xs:pattern value="\\S(.*\\S)?"/>
    </xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="quadrant">
    <xs:restriction base="xs:string">
      <xs:enumeration value="all"/>
      <xs:enumeration value="x"/><xs:enumeration value="+x"/><xs:enumeration value="-x"/>
      <xs:enumeration value="y"/><xs:enumeration value="+y"/><xs:enumeration value="-y"/>
      <xs:enumeration value="z"/><xs:enumeration value="+z"/><xs:enumeration value="-z"/>
    </xs:restriction>
  </xs:simpleType>
  <xs:simpleType name="wrapMethod">
    <xs:restriction base="xs:string">
      <xs:enumeration value="hybrid"/><xs:enumeration value="midpoint"/>
      <xs:enumeration value="axial"/>
    </xs:restriction>
  </xs:simpleType>

  <xs:element name="muscles">
    <xs:complexType>
      <xs:choice minOccurs="0" maxOccurs="unbounded">
        <xs:element name="Coordinate" type="Coordinate"/>
{_WRAP_ELEMENTS}
{_MUSCLE_ELEMENTS}
      </xs:choice>
      <xs:attribute name="version" type="xs:string" fixed="1"/>
    </xs:complexType>
  </xs:element>

  <!-- Settings of the coordinate of a URDF joint (name = the joint's name). -->
  <xs:complexType name="Coordinate">
    <xs:all>
      <xs:element name="default_value" type="number" minOccurs="0"/>
      <xs:element name="range" type="pair" minOccurs="0"/>
      <xs:element name="locked" type="flag" minOccurs="0"/>
      <xs:element name="clamped" type="flag" minOccurs="0"/>
    </xs:all>
    <xs:attribute name="name" type="name" use="required"/>
  </xs:complexType>

  <!-- Wrap objects, fixed on a link: OpenSim's properties and semantics. -->
  <xs:attributeGroup name="onLink">
    <xs:attribute name="name" type="name" use="required"/>
    <xs:attribute name="link" type="name" use="required"/>
  </xs:attributeGroup>
{_WRAP_OBJECT_TYPES}

  <!-- A muscle: any of OpenSim's properties of its type, with OpenSim's tag
       names and text (the curve properties and nested curve objects too),
       and one GeometryPath. The elements declared below are checked wherever
       they appear in a muscle; the others are read as the .osim reader reads
       them. -->
  <xs:complexType name="Muscle">
    <xs:sequence>
      <xs:any processContents="lax" minOccurs="0" maxOccurs="unbounded"/>
    </xs:sequence>
    <xs:attribute name="name" type="name" use="required"/>
  </xs:complexType>
  <xs:element name="max_isometric_force" type="positive"/>
  <xs:element name="optimal_fiber_length" type="positive"/>
  <xs:element name="tendon_slack_length" type="positive"/>
  <xs:element name="pennation_angle_at_optimal" type="nonNegative"/>
  <xs:element name="max_contraction_velocity" type="positive"/>

  <!-- The path: at least two points in their order, then the wraps. -->
  <xs:element name="GeometryPath">
    <xs:complexType>
      <xs:sequence>
        <xs:choice minOccurs="2" maxOccurs="unbounded">
          <xs:element name="PathPoint" type="PathPoint"/>
          <xs:element name="ConditionalPathPoint" type="ConditionalPathPoint"/>
        </xs:choice>
        <xs:element name="PathWrap" type="PathWrap" minOccurs="0" maxOccurs="unbounded"/>
      </xs:sequence>
    </xs:complexType>
  </xs:element>
  <xs:complexType name="PathPoint">
    <xs:all>
      <xs:element name="location" type="vector3"/>
    </xs:all>
    <xs:attributeGroup ref="onLink"/>
  </xs:complexType>
  <xs:complexType name="ConditionalPathPoint">
    <xs:all>
      <xs:element name="location" type="vector3"/>
      <xs:element name="coordinate" type="name"/>
      <xs:element name="range" type="pair"/>
    </xs:all>
    <xs:attributeGroup ref="onLink"/>
  </xs:complexType>
  <xs:complexType name="PathWrap">
    <xs:all>
      <xs:element name="wrap_object" type="name"/>
      <xs:element name="method" type="wrapMethod" minOccurs="0"/>
      <xs:element name="range" type="integerPair" minOccurs="0"/>
    </xs:all>
    <xs:attribute name="name" type="xs:string"/>
  </xs:complexType>
</xs:schema>
"""


@lru_cache(maxsize=1)
def schema():
    """The compiled schema (lxml.etree.XMLSchema)."""
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False)
    return etree.XMLSchema(etree.fromstring(XSD.encode(), parser))


if __name__ == "__main__":  # pragma: no cover
    print(XSD, end="")
