"""Every model OpenSim distributes loads (issue 17): element names with
colons, components irrelevant to muscles, and sockets resolved as OpenSim
resolves them (component paths: absolute, relative, frames nested in bodies,
joints, other frames and the model's components)."""
from __future__ import annotations

import numpy as np
import pytest
from lxml import etree

from conftest import opensim_or_skip, shared_model
from muscleopt.cli import entry
from muscleopt.errors import ModelError, UnsupportedError
from muscleopt.io import read_osim
from muscleopt.io.formats.osim import OsimReader, normalize_component_path
from muscleopt.io.xml import NAME_COLON, display_tag, parse_xml_bytes
from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
from muscleopt.mapping.scale import scale
from muscleopt.paths.length import musculotendon_lengths

MORE = "more/opensim-models"
FOUR = ("ToyLandingModel.osim", "SoccerKickingModel.osim", "double_pendulum.osim", "wrist.osim")


# -- the four models of more/opensim-models ------------------------------------------------

@pytest.mark.parametrize("name", FOUR)
def test_more_models_inspect(name, capsys):
    path = shared_model(f"{MORE}/{name}")
    code = entry(["inspect", str(path)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    model = read_osim(path)
    assert f"{len(model.muscles)} muscles" in captured.out


def test_toy_landing_reads_what_opensim_reads():
    """70 muscles and 13 joints; the contact forces (with their
    HuntCrossleyForce::ContactParametersSet), controllers, bushings and
    coordinate limit forces are left out without a word."""
    model = read_osim(shared_model(f"{MORE}/ToyLandingModel.osim"))
    assert len(model.muscles) == 70 and len(model.joints) == 13
    assert len(model.coordinates) == 27
    assert model.unsupported == ()


@pytest.mark.parametrize("name", ["ToyLandingModel.osim", "SoccerKickingModel.osim"])
def test_scales_onto_itself(name, tmp_path):
    path = shared_model(f"{MORE}/{name}")
    model = read_osim(path)
    result = scale(path, path, n_eval=5)
    optimized = [m for m in result.muscles if m.status == "optimized"]
    # ToyLanding's left leg is locked: its 32 muscles span no free coordinate.
    assert len(optimized) == {"ToyLandingModel.osim": 38, "SoccerKickingModel.osim": 9}[name]
    assert all(m.reason.startswith("spans no unlocked coordinate")
               for m in result.muscles if m.status != "optimized")
    for muscle in optimized:
        original = model.muscles[muscle.muscle]
        assert abs(muscle.optimal_fiber_length / original.optimal_fiber_length - 1) <= 1e-9
        assert abs(muscle.tendon_slack_length / original.tendon_slack_length - 1) <= 1e-9
    # The model written back holds every muscle's parameters (skipped ones untouched).
    written = tmp_path / name
    written.write_bytes(result.model_bytes())
    again = read_osim(written)
    for muscle_name, original in model.muscles.items():
        for tag in ("optimal_fiber_length", "tendon_slack_length"):
            new, old = getattr(again.muscles[muscle_name], tag), getattr(original, tag)
            assert abs(new - old) <= 1e-9 * old, (muscle_name, tag)


# -- sockets resolved as OpenSim resolves them ------------------------------------------------

def our_connections(path) -> dict:
    """{(owner path, socket name): connectee path} for every socket in the file."""
    reader = OsimReader.load(str(path))
    found = {}
    for node in reader.model.iter():
        if not isinstance(node.tag, str) or not node.tag.startswith("socket_"):
            continue
        text = (node.text or "").strip()
        if text:
            owner = node.getparent()
            target = reader.resolve_path(owner, text, node)
            found[(reader.component_path(owner), node.tag[len("socket_"):])] = (
                None if target is None else reader.component_path(target))
    return found


def opensim_connections(opensim, path) -> dict:
    model = opensim.Model(str(path))
    model.finalizeConnections()
    found = {}
    for component in model.getComponentsList():
        for name in component.getSocketNames():
            socket = component.getSocket(name)
            if socket.getNumConnectees() == 1 and socket.isConnected():
                target = opensim.Component.safeDownCast(component.getConnectee(name))
                found[(component.getAbsolutePathString(), name)] = target.getAbsolutePathString()
    return found


def assert_same_connections(opensim, path):
    ours, theirs = our_connections(path), opensim_connections(opensim, path)
    # Members and defaults that are not in the file (a path point's station, a
    # wrap's points, a frame's geometry when the file has none).
    theirs = {k: v for k, v in theirs.items() if k in ours
              or k[0].rsplit("/", 1)[-1] not in ("station", "pwpt1", "pwpt2", "frame_geometry")}
    assert ours == theirs
    return ours


FOUR_X_MODELS = ["opensim-models/arm26.osim", "opensim-models/gait10dof18musc.osim",
                 "opensim-models/Rajagopal2016.osim", "opensim-models/leg6dof9musc.osim",
                 f"{MORE}/ToyLandingModel.osim", f"{MORE}/SoccerKickingModel.osim",
                 f"{MORE}/double_pendulum.osim", f"{MORE}/wrist.osim"]


@pytest.mark.parametrize("relative", FOUR_X_MODELS)
def test_every_socket_connects_where_opensim_connects(relative):
    opensim = opensim_or_skip()
    connections = assert_same_connections(opensim, shared_model(relative))
    assert len(connections) > 20


SYNTHETIC = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
<Model name="synthetic">
  <Ground name="ground"><components>{ground_components}</components></Ground>
  <BodySet name="{bodyset}"><objects>
    <Body name="a"><mass>1</mass><mass_center>0 0 0</mass_center><inertia>1 1 1 0 0 0</inertia>
      <components>{a_components}</components>
      <WrapObjectSet name="wrapobjectset"><objects>{a_wraps}</objects></WrapObjectSet></Body>
    <Body name="b"><mass>1</mass><mass_center>0 0 0</mass_center><inertia>1 1 1 0 0 0</inertia>
      <components>{b_components}</components></Body>
  </objects></BodySet>
  <JointSet name="jointset"><objects>
    <PinJoint name="ja">
      <socket_parent_frame>{ja_parent}</socket_parent_frame>
      <socket_child_frame>{ja_child}</socket_child_frame>
      <coordinates><Coordinate name="qa"><range>-1.5 1.5</range></Coordinate></coordinates>
      <frames>{ja_frames}</frames>
    </PinJoint>
    <PinJoint name="jb">
      <socket_parent_frame>{jb_parent}</socket_parent_frame>
      <socket_child_frame>{jb_child}</socket_child_frame>
      <coordinates><Coordinate name="qb"><range>-1.5 1.5</range></Coordinate></coordinates>
      <frames>{jb_frames}</frames>
    </PinJoint>
  </objects></JointSet>
  <ForceSet name="forceset"><objects>
    <Thelen2003Muscle name="m">
      <GeometryPath name="geometrypath"><PathPointSet><objects>
        <PathPoint name="p1"><socket_parent_frame>{p1}</socket_parent_frame>
          <location>0.01 0.02 0.03</location></PathPoint>
        <PathPoint name="p2"><socket_parent_frame>{p2}</socket_parent_frame>
          <location>0.02 -0.1 0.01</location></PathPoint>
      </objects></PathPointSet>
      <PathWrapSet><objects>{path_wraps}</objects></PathWrapSet></GeometryPath>
      <max_isometric_force>100</max_isometric_force><optimal_fiber_length>0.1</optimal_fiber_length>
      <tendon_slack_length>0.2</tendon_slack_length>
    </Thelen2003Muscle>{forces}
  </objects></ForceSet>
  <ComponentSet name="{componentset_name}"><objects>{componentset}</objects></ComponentSet>
  <components>{model_components}</components>
</Model>
</OpenSimDocument>
"""
DEFAULTS = dict(bodyset="bodyset", componentset_name="componentset", ground_components="", a_components="", a_wraps="", b_components="",
                ja_parent="/ground", ja_child="/bodyset/a", ja_frames="", jb_parent="/bodyset/a",
                jb_child="/bodyset/b", jb_frames="", p1="/bodyset/a", p2="/bodyset/b",
                path_wraps="", forces="", componentset="", model_components="")


def offset_frame(name, parent, translation="0 0 0", orientation="0 0 0", inner=""):
    return (f'<PhysicalOffsetFrame name="{name}"><socket_parent>{parent}</socket_parent>'
            f'<translation>{translation}</translation><orientation>{orientation}</orientation>'
            f'<components>{inner}</components></PhysicalOffsetFrame>')


def synthetic(tmp_path, name="synthetic.osim", **changes):
    values = dict(DEFAULTS)
    values.update(changes)
    path = tmp_path / name
    path.write_text(SYNTHETIC.format(**values))
    return path


CASES = {
    "absolute": {},
    # Frames in a body's components on "..", a frame on a frame, joint frames
    # named relative to their joint, a path point reaching up to the model.
    "relative": dict(
        a_components=offset_frame("fa", "..", "0.1 0.02 0", "0.3 0 0.2",
                                  inner=offset_frame("fa2", "..", "0 0.1 0.03", "0 0.4 0")),
        p1="../../../../bodyset/a/fa/fa2", jb_parent="../../bodyset/a/fa",
        jb_frames=offset_frame("jbf", "../../../bodyset/b", "0 0.05 0.1", "0.1 0.2 0.3"),
        jb_child="jbf"),
    # Frames in the model's own components and in its ComponentSet; the
    # sets are named by their class, whatever the file says.
    "model components": dict(bodyset="bodies", componentset_name="misc",
        model_components=offset_frame("mf", "/bodyset/a", "0.3 0 0", "0 0 0.5"),
        componentset=offset_frame("cf", "../../mf", "0 0.3 0", "0.2 0 0"),
        p1="/componentset/cf", jb_parent="/mf"),
    # A frame on ground carries the first joint; "." and "x/.." in paths.
    "ground frame, dotted paths": dict(
        ground_components=offset_frame("gf", "..", "0 1 0", "0.5 0 0"),
        ja_parent="/ground/./gf", p2="/bodyset/x/../b//"),
    # A wrap cylinder on an offset frame of body a.
    "wrap on an offset frame": dict(
        a_components=offset_frame("wf", "..", "0.05 -0.02 0", "0.2 0.3 0.1"),
        p1="/bodyset/a", p2="/bodyset/b"),
}


def add_wrap_on_frame(text: str) -> str:
    """Put a WrapCylinder into the WrapObjectSet of frame wf and wrap m on it."""
    cylinder = ('<WrapObjectSet name="wrapobjectset"><objects><WrapCylinder name="cyl">'
                '<xyz_body_rotation>0.1 0 0.2</xyz_body_rotation><translation>0 -0.04 0.01'
                '</translation><radius>0.03</radius><length>0.2</length></WrapCylinder></objects>'
                '</WrapObjectSet>')
    text = text.replace('<components></components></PhysicalOffsetFrame>',
                        f'<components></components>{cylinder}</PhysicalOffsetFrame>', 1)
    wrap = '<PathWrap name="w"><wrap_object>cyl</wrap_object><method>hybrid</method></PathWrap>'
    return text.replace("<PathWrapSet><objects>", f"<PathWrapSet><objects>{wrap}")


@pytest.mark.parametrize("case", CASES)
def test_synthetic_sockets_and_lengths_equal_opensim(case, tmp_path, rng):
    opensim = opensim_or_skip()
    path = synthetic(tmp_path, **CASES[case])
    if case == "wrap on an offset frame":
        path.write_text(add_wrap_on_frame(path.read_text()))
    connections = assert_same_connections(opensim, path)
    assert len(connections) >= 6
    model = read_osim(path)
    if case == "wrap on an offset frame":
        assert model.muscles["m"].wraps and model.wrap_objects["cyl"].body == "a"
    skeleton = build_skeleton(model)
    poses = 40
    given = {"qa": rng.uniform(-1.5, 1.5, poses), "qb": rng.uniform(-1.5, 1.5, poses)}
    ours = musculotendon_lengths(skeleton, coordinate_values(skeleton, given, poses))["m"]
    osim_model = opensim.Model(str(path))
    state = osim_model.initSystem()
    muscle = osim_model.getMuscles().get("m")
    theirs = np.empty(poses)
    for i in range(poses):
        for name, values in given.items():
            osim_model.getCoordinateSet().get(name).setValue(state, float(values[i]), False)
        osim_model.realizePosition(state)
        theirs[i] = muscle.getLength(state)
    assert np.ptp(theirs) > 1e-3  # the poses move the muscle
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)


WRONG = {
    "a joint is not a frame": (dict(p1="/jointset/ja"), "is a PinJoint, not a physical frame"),
    "a name is not a path": (dict(p1="a"), "frame 'a' does not exist"),
    "above the model": (dict(p1="../../../../../bodyset/a"), "does not exist"),
    "absolute path starting with ..": (dict(p1="/../bodyset/a"), "absolute but starts with '..'"),
    "a set's name in the file is not its name": (dict(bodyset="bodies", p2="/bodies/b"),
                                                  "'/bodies/b' does not exist"),
    "a space in a path": (dict(p2="/bodyset/ b"), "a character OpenSim does not allow"),
}


@pytest.mark.parametrize("case", WRONG)
def test_paths_opensim_refuses_are_refused(case, tmp_path):
    changes, message = WRONG[case]
    path = synthetic(tmp_path, **changes)
    with pytest.raises(ModelError, match=message.replace("(", r"\(").replace(".", r"\.")) as error:
        read_osim(path)
    assert error.value.line is not None
    opensim = opensim_or_skip()
    with pytest.raises(Exception):
        opensim.Model(str(path)).initSystem()


def test_offset_frames_in_a_cycle_are_refused(tmp_path):
    path = synthetic(tmp_path, a_components=offset_frame("f1", "../f2") + offset_frame("f2", "../f1"),
                     p1="/bodyset/a/f1")
    with pytest.raises(ModelError, match="offset frames form a cycle"):
        read_osim(path)


@pytest.mark.parametrize("path, expected", [
    ("/bodyset/femur", (True, ("bodyset", "femur"))),
    ("..", (False, ("..",))),
    ("../..", (False, ("..", ".."))),
    ("../offset", (False, ("..", "offset"))),
    ("./../a/./b/", (False, ("..", "a", "b"))),
    ("a/../b", (False, ("b",))),
    ("/a//b/../c", (True, ("a", "c"))),
    ("a/..", (False, ())),
])
def test_component_path_normalized(path, expected):
    assert normalize_component_path(path) == expected


def test_component_paths_normalized_as_opensim_does():
    """Against OpenSim's ComponentPath on every path of up to 4 elements
    from a, b, ., .., with and without a leading and trailing slash."""
    opensim = opensim_or_skip()
    import itertools
    checked = 0
    for count in range(1, 5):
        for elements in itertools.product(("a", "b", ".", ".."), repeat=count):
            for lead, trail in itertools.product(("", "/"), repeat=2):
                path = lead + "/".join(elements) + trail
                try:
                    theirs = opensim.ComponentPath(path).toString()
                except Exception:
                    theirs = None
                try:
                    absolute, names = normalize_component_path(path)
                    ours = ("/" if absolute else "") + "/".join(names)
                except ValueError:
                    ours = None
                assert ours == theirs, path
                checked += 1
    assert checked == 4 * (4 + 16 + 64 + 256)


# -- skipped and reported components -----------------------------------------------------------

CONTACT = """
    <HuntCrossleyForce name="contact">
      <HuntCrossleyForce::ContactParametersSet name="contact_parameters"><objects>
        <HuntCrossleyForce::ContactParameters>
          <geometry></geometry><stiffness>1e6</stiffness><dissipation>1</dissipation>
        </HuntCrossleyForce::ContactParameters>
      </objects></HuntCrossleyForce::ContactParametersSet>
    </HuntCrossleyForce>
    <CoordinateLimitForce name="limit"><coordinate>qa</coordinate></CoordinateLimitForce>"""


def test_outer_inner_names_parse_and_irrelevant_components_are_skipped(tmp_path):
    # A comment holding such a name is kept exactly.
    comment = "<!-- <HuntCrossleyForce::ContactParameters> as OpenSim names it -->"
    path = synthetic(tmp_path, forces=comment + CONTACT,
                     a_components='<Marker name="mk"><socket_parent_frame>..</socket_parent_frame>'
                                  '</Marker>')
    model = read_osim(path)
    assert list(model.muscles) == ["m"] and model.unsupported == ()
    tree = parse_xml_bytes(path.read_bytes(), str(path))
    tags = [display_tag(node.tag) for node in tree.iter() if isinstance(node.tag, str)]
    assert "HuntCrossleyForce::ContactParametersSet" in tags
    assert "HuntCrossleyForce::ContactParameters" in tags
    comments = [node.text for node in tree.iter(etree.Comment)]
    assert comments == [" <HuntCrossleyForce::ContactParameters> as OpenSim names it "]
    assert tree.getroot().sourceline == 2
    parameters = next(n for n in tree.iter() if isinstance(n.tag, str)
                      and n.tag == f"HuntCrossleyForce{NAME_COLON * 2}ContactParameters")
    assert parameters.sourceline == path.read_text().splitlines().index(
        "        <HuntCrossleyForce::ContactParameters>") + 1
    opensim = opensim_or_skip()
    opensim.Model(str(path)).initSystem()  # OpenSim reads the same file


def test_outer_inner_names_in_errors_and_with_a_dtd():
    mismatched = b'<?xml version="1.0"?>\n<OpenSimDocument>\n<A::B>\n</A::C>\n</OpenSimDocument>\n'
    with pytest.raises(ModelError, match=r"not well-formed XML \(.*A::B") as error:
        parse_xml_bytes(mismatched, "bad.osim")
    assert NAME_COLON not in str(error.value) and error.value.line == 4
    with_dtd = (b'<?xml version="1.0"?>\n<!DOCTYPE OpenSimDocument [<!ENTITY x "y">]>\n'
                b'<OpenSimDocument><A::B>&x;</A::B></OpenSimDocument>\n')
    with pytest.raises(ModelError, match="refusing an XML file with a DTD") as error:
        parse_xml_bytes(with_dtd, "dtd.osim")
    assert error.value.line == 2
    latin = b'<?xml version="1.0" encoding="ISO-8859-1"?>\n<r><A::B/></r>\n'
    with pytest.raises(ModelError, match="Failed to parse QName 'A::B'"):
        parse_xml_bytes(latin, "latin.osim")  # the placeholder is UTF-8: refused as before
    holding = '<r><A::B/><!-- \u02d0 --></r>'.encode()
    with pytest.raises(ModelError, match="Failed to parse QName 'A::B'"):
        parse_xml_bytes(holding, "holds.osim")  # holds the placeholder: refused as before


def test_what_matters_is_still_reported(tmp_path):
    text = shared_model(f"{MORE}/ToyLandingModel.osim").read_text()
    joint = tmp_path / "joint.osim"
    joint.write_text(text.replace('<CustomJoint name="knee_r">', '<ScrewJoint name="knee_r">', 1)
                     .replace("</CustomJoint>\n\t\t\t\t<CustomJoint name=\"ankle_r\">",
                              "</ScrewJoint>\n\t\t\t\t<CustomJoint name=\"ankle_r\">", 1))
    with pytest.raises(UnsupportedError, match="joint type ScrewJoint is not supported"):
        read_osim(joint)
    muscle = tmp_path / "muscle.osim"
    start = text.index("<Thelen2003Muscle ")
    end = text.index("</Thelen2003Muscle>", start)
    muscle.write_text(text[:start] + text[start:end].replace("Thelen2003Muscle", "Hill2030Muscle", 1)
                      + "</Hill2030Muscle>" + text[end + len("</Thelen2003Muscle>"):])
    with pytest.raises(UnsupportedError, match="muscle type Hill2030Muscle is not supported"):
        read_osim(muscle)


@pytest.mark.parametrize("document, expected", [
    (b'<!-- <A::B> --><r><A::B/><?pi <C::D ?></r><!-- <E::F> -->',
     [" <A::B> ", None, None, "<C::D ", " <E::F> "]),
    (b'<r><A::B><![CDATA[<X::Y]]></A::B><q/>tail <!-- <Z::W> --></r>',
     [None, "<X::Y", None, " <Z::W> "]),
])
def test_names_outside_markup_are_kept(document, expected):
    """A name-like text in a comment, processing instruction or CDATA section
    is read exactly as written."""
    tree = parse_xml_bytes(document, "text.osim")
    root = tree.getroot()
    nodes = [node for top in (*root.itersiblings(preceding=True), root, *root.itersiblings())
             for node in top.iter()]
    assert [node.text for node in nodes] == expected
    assert [display_tag(node.tag) for node in nodes if isinstance(node.tag, str)][:2] == ["r", "A::B"]


def test_a_path_we_cannot_compute_is_reported(tmp_path):
    path = synthetic(tmp_path)
    text = path.read_text()
    start, end = text.index("<GeometryPath"), text.index("</GeometryPath>") + len("</GeometryPath>")
    path.write_text(text[:start] + '<FunctionBasedPath name="path"><length_function>'
                    '<Constant><value>0.3</value></Constant></length_function></FunctionBasedPath>'
                    + text[end:])
    with pytest.raises(UnsupportedError, match="muscle path type FunctionBasedPath is not supported"):
        read_osim(path)
