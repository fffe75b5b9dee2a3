"""The writer edits element texts by their byte offsets: any valid layout
(one line, CRLF or CR line ends, comments and CDATA next to or inside the
values, two muscles on a line, '>' inside attributes) is written, the output
differs from the input only in the edited texts, and the values read back.

Each input gets unique "sentinel" texts for the values to be written, so the
expected output is exactly the input with each sentinel replaced by the new
value's text: any other changed byte fails the test.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from conftest import SAMPLE_MODELS, opensim_or_skip, sample_generator
from muscleopt.cli import entry
from muscleopt.errors import ModelError, UserError
from muscleopt.io.formats import FORMATS, default_output_path, format_of_file
from muscleopt.io.models import read_model
from muscleopt.io.formats.urdf import read_urdf
from muscleopt.io.writers import write_parameters
from muscleopt.io.xml_edit import scan, write_child_values

LEG = SAMPLE_MODELS / "leg_target.osim"
ARM = SAMPLE_MODELS / "arm_target.urdf"
OFL, TSL = "optimal_fiber_length", "tendon_slack_length"

# muscle -> tag -> (sentinel text put into the input, new value to write)
OSIM_EDITS = {
    "glut_med_r": {OFL: ("0.0671111", 0.0712345), TSL: ("0.0472222", 0.0523456)},
    "glut_max_r": {OFL: ("0.1473333", 0.1534567), TSL: ("0.0664444", 0.0745678)},
}
URDF_EDITS = {
    "DELT1": {OFL: ("0.0976111", 0.0912345), TSL: ("0.0750222", 0.0823456)},
    "DELT3": {OFL: ("0.1367333", 0.1434567), TSL: ("0.0380444", 0.0445678)},
}


def _values(edits):
    return {muscle: {tag: new for tag, (_, new) in tags.items()} for muscle, tags in edits.items()}


def _block(text: str, muscle: str) -> tuple[int, int]:
    """[start, end) of the muscle's element (start tag to end tag)."""
    match = re.search(r'<(\w+) name="' + muscle + '"', text)
    end = text.index(f"</{match.group(1)}>", match.start()) + len(match.group(1)) + 3
    return match.start(), end


def _with_sentinels(text: str, edits) -> str:
    for muscle, tags in edits.items():
        start, end = _block(text, muscle)
        block = text[start:end]
        for tag, (sentinel, _) in tags.items():
            block, count = re.subn(f"<{tag}>[^<]*</{tag}>", f"<{tag}>{sentinel}</{tag}>", block)
            assert count == 1
        text = text[:start] + block + text[end:]
    return text


def _expected(data: bytes, edits) -> bytes:
    for tags in edits.values():
        for sentinel, new in tags.values():
            assert data.count(sentinel.encode()) == 1, sentinel
            data = data.replace(sentinel.encode(), repr(new).encode())
    return data


# -- layouts (the whole file) and features (next to the values) --------------------------

def _as_is(text):
    return text


def _minified(text):
    return re.sub(r">\s+<", "><", text)


def _crlf(text):
    return text.replace("\n", "\r\n")


def _cr(text):
    return text.replace("\n", "\r")


LAYOUTS = [_as_is, _minified, _crlf, _cr]


def _plain(text, first, second):
    return text


def _comments(text, first, second):
    """A comment after a value on its line, one before a value on its line,
    both holding the element's own tags as text."""
    text = text.replace(f"<{OFL}>{first[OFL]}</{OFL}>",
                        f"<{OFL}>{first[OFL]}</{OFL}> <!-- was <{OFL}>0.5</{OFL}> -->")
    return text.replace(f"<{TSL}>{first[TSL]}</{TSL}>",
                        f"<!-- <{TSL}>9</{TSL}> --><{TSL}>{first[TSL]}</{TSL}>")


def _after_comments(text, first, second):
    """Values after a comment inside their element (OpenSim reads the one
    text node wherever it is): on the same line, and on the line after."""
    text = text.replace(f"<{OFL}>{first[OFL]}</{OFL}>",
                        f"<{OFL}><!-- m, was <{OFL}>0.5</{OFL}> --> {first[OFL]}</{OFL}>")
    return text.replace(f"<{TSL}>{second[TSL]}</{TSL}>",
                        f"<{TSL}>\n  <!-- a --><!-- b -->\n  {second[TSL]}\n</{TSL}>")


def _first_muscle(text):
    return "glut_med_r" if "glut_med_r" in text else "DELT1"


def _cdata(text, first, second):
    """A value in a CDATA section; a processing instruction holding the
    element's tag as text first in the muscle (a comment in a URDF, where
    urdfdom refuses processing instructions); in the .osim a CDATA section
    holding the tags in <credits>, before the muscles."""
    text = text.replace(f"<{OFL}>{second[OFL]}</{OFL}>",
                        f"<{OFL}><![CDATA[{second[OFL]}]]></{OFL}>")
    text = re.sub(r"<credits>([^<]*)</credits>",
                  lambda m: f"<credits><![CDATA[{m.group(1)} <{OFL}>2</{OFL}> ]]></credits>", text)
    start, _ = _block(text, _first_muscle(text))
    head = text.index(">", start) + 1
    note = f"<!-- <{OFL}> -->" if "<robot" in text else f"<?note <{OFL} ?>"
    return text[:head] + note + text[head:]


def _attributes(text, first, second):
    """'>' inside quoted attribute values of the muscle and of a value
    element (the .osim only: the URDF muscles schema allows no such
    attributes)."""
    start, _ = _block(text, _first_muscle(text))
    head = text.index(">", start)
    text = text[:head] + ' note="l_o > 0"' + text[head:]
    return text.replace(f"<{TSL}>{second[TSL]}</{TSL}>",
                        f"<{TSL} unit='m>'>{second[TSL]}</{TSL}>")


def _two_on_a_line(text, first, second):
    """The two edited muscles on one line, the rest of the file as it was."""
    names = list(re.findall(r'<\w+ name="(\w+)"', text))
    a, b = [n for n in names if n in ("glut_med_r", "glut_max_r", "DELT1", "DELT3")][:2]
    start, _ = _block(text, a)
    _, end = _block(text, b)
    return text[:start] + re.sub(r">\s+<", "><", text[start:end]) + text[end:]


FEATURES = [_plain, _comments, _after_comments, _cdata, _attributes, _two_on_a_line]
URDF_FEATURES = [_plain, _comments, _after_comments, _cdata, _two_on_a_line]


def _sentinel_texts(edits):
    first, second = ({tag: sentinel for tag, (sentinel, _) in tags.items()}
                     for tags in edits.values())
    return first, second


def _input(text: str, edits, layout, feature) -> bytes:
    text = _with_sentinels(text, edits)
    text = feature(text, *_sentinel_texts(edits))
    return layout(text).encode()


def _values_of(model, names):
    return {name: {OFL: model.muscles[name].optimal_fiber_length,
                   TSL: model.muscles[name].tendon_slack_length} for name in names}


def _check_written(original_model, written_model, edits):
    """The edited muscles hold the new values, the others their old ones."""
    assert _values_of(written_model, edits) == _values(edits)
    others = set(original_model.muscles) - set(edits)
    assert others
    assert _values_of(written_model, others) == _values_of(original_model, others)


# -- .osim ---------------------------------------------------------------------------------

@pytest.mark.parametrize("feature", FEATURES, ids=lambda f: f.__name__.strip("_"))
@pytest.mark.parametrize("layout", LAYOUTS, ids=lambda f: f.__name__.strip("_"))
def test_osim_any_layout_is_edited_only_in_the_values(tmp_path, layout, feature):
    data = _input(LEG.read_text(), OSIM_EDITS, layout, feature)
    path = tmp_path / "target.osim"
    path.write_bytes(data)
    model = read_model(path)
    written = write_parameters(model, _values(OSIM_EDITS))
    assert written == _expected(data, OSIM_EDITS)
    out = tmp_path / "out.osim"
    out.write_bytes(written)
    _check_written(model, read_model(out), OSIM_EDITS)


@pytest.mark.parametrize("feature", [_plain, _comments, _after_comments, _cdata, _attributes],
                         ids=lambda f: f.__name__.strip("_"))
@pytest.mark.parametrize("layout", [_minified, _cr], ids=lambda f: f.__name__.strip("_"))
def test_opensim_reads_the_written_values(tmp_path, layout, feature):
    opensim = opensim_or_skip()
    data = _input(LEG.read_text(), OSIM_EDITS, layout, feature)
    path = tmp_path / "target.osim"
    path.write_bytes(data)
    out = tmp_path / "out.osim"
    out.write_bytes(write_parameters(read_model(path), _values(OSIM_EDITS)))
    model = opensim.Model(str(out))  # keep it: the muscle set belongs to it
    muscles = model.getMuscles()
    for name, tags in _values(OSIM_EDITS).items():
        assert muscles.get(name).getOptimalFiberLength() == tags[OFL]
        assert muscles.get(name).getTendonSlackLength() == tags[TSL]


# glut_med_r's <optimal_fiber_length> (0.067 in the sample) written in ways OpenSim reads
# (value: what it reads) or refuses (None: "is not a value element").
VALUE_ELEMENTS = {
    "after_a_comment": (f"<{OFL}><!-- c --> 0.1</{OFL}>", 0.1),
    "on_the_line_after_a_comment": (f"<{OFL}>\n  <!-- c -->\n  0.1\n</{OFL}>", 0.1),
    "between_comments": (f"<{OFL}><!-- a --><!-- b -->0.1<!-- c --></{OFL}>", 0.1),
    "before_a_comment": (f"<{OFL}>0.1<!-- c --></{OFL}>", 0.1),
    "after_a_processing_instruction": (f"<{OFL}><?x y?>0.1</{OFL}>", 0.1),
    "cdata_after_a_comment": (f"<{OFL}><!-- c --><![CDATA[0.1]]></{OFL}>", 0.1),
    "only_a_comment": (f"<{OFL}><!-- 0.1 --></{OFL}>", 0.09),  # the <defaults> value
    "split_by_a_comment": (f"<{OFL}>0.2<!-- c -->0.1</{OFL}>", None),
    "split_by_a_processing_instruction": (f"<{OFL}>0.<?x?>1</{OFL}>", None),
}


@pytest.mark.parametrize("case", VALUE_ELEMENTS)
def test_a_value_element_is_read_as_opensim_reads_it(tmp_path, case):
    """OpenSim (Simbody's Xml) reads a value element's one text node, also after
    comments, and refuses text split into two nodes; so does the reader."""
    element, expected = VALUE_ELEMENTS[case]
    text = _with_defaults(LEG.read_text())  # without its own value: 0.09 from <defaults>
    start, end = _block(text, "glut_med_r")
    block = text[start:end].replace(f"<{TSL}>", f"{element}<{TSL}>", 1)
    path = tmp_path / "target.osim"
    path.write_text(text[:start] + block + text[end:])
    line = text[:start].count("\n") + block[:block.index(element)].count("\n") + 1
    if expected is None:
        with pytest.raises(ModelError, match=rf"target.osim:{line}: <{OFL}>: its text is split "
                                             "by a comment or processing instruction into 2"):
            read_model(path)
    else:
        assert read_model(path).muscles["glut_med_r"].optimal_fiber_length == expected
    opensim = opensim_or_skip()
    if expected is None:
        with pytest.raises(Exception, match="is not a value element"):
            opensim.Model(str(path))
    else:
        model = opensim.Model(str(path))  # keep it: the muscle set belongs to it
        assert model.getMuscles().get("glut_med_r").getOptimalFiberLength() == expected


DEFAULTS = (f'<defaults><Thelen2003Muscle name="default"><{OFL}>0.09</{OFL}>'
            f'</Thelen2003Muscle></defaults>')


def _with_defaults(text: str) -> str:
    """glut_med_r without its own <optimal_fiber_length> line: the value
    comes from the file's <defaults>."""
    start, end = _block(text, "glut_med_r")
    block = re.sub(rf"\n\t*<{OFL}>[^<]*</{OFL}>", "", text[start:end])
    head = text.index(">", text.index("<Model ")) + 1
    return text[:head] + DEFAULTS + text[head:start] + block + text[end:]


# The inserted element: after the muscle's last child, with the line end and
# indentation of its siblings (none on a one-line file).
@pytest.mark.parametrize("layout, separator", [(_as_is, "\n\t\t\t\t\t"),
                                               (_minified, ""),
                                               (_crlf, "\r\n\t\t\t\t\t"),
                                               (_cr, "\r\t\t\t\t\t")],
                         ids=["as_is", "minified", "crlf", "cr"])
def test_a_value_from_defaults_is_inserted_like_its_siblings(tmp_path, layout, separator):
    text = layout(_with_defaults(_with_sentinels(LEG.read_text(), OSIM_EDITS)))
    path = tmp_path / "defaults.osim"
    path.write_bytes(text.encode())
    model = read_model(path)
    assert model.muscles["glut_med_r"].optimal_fiber_length == 0.09
    written = write_parameters(model, _values(OSIM_EDITS))
    closing = text.index("</Thelen2003Muscle>", _block(text, "glut_med_r")[0])
    closing -= len(separator) - (1 if separator else 0)  # the closing tag's own indentation
    inserted = f"{separator}<{OFL}>0.0712345</{OFL}>"
    edits = {m: {t: v for t, v in tags.items() if (m, t) != ("glut_med_r", OFL)}
             for m, tags in OSIM_EDITS.items()}
    expected = _expected((text[:closing] + inserted + text[closing:]).encode(), edits)
    assert written == expected
    out = tmp_path / "out.osim"
    out.write_bytes(written)
    _check_written(model, read_model(out), OSIM_EDITS)
    assert DEFAULTS.encode() in written  # the default itself is left alone


def test_opensim_reads_an_inserted_value_instead_of_the_default(tmp_path):
    opensim = opensim_or_skip()
    path = tmp_path / "defaults.osim"
    path.write_text(_with_defaults(LEG.read_text()))
    out = tmp_path / "out.osim"
    out.write_bytes(write_parameters(read_model(path), {"glut_med_r": {OFL: 0.0712345}}))
    for file, value in ((path, 0.09), (out, 0.0712345)):
        model = opensim.Model(str(file))
        assert model.getMuscles().get("glut_med_r").getOptimalFiberLength() == value


def test_scaling_a_one_line_cr_target_writes_the_fitted_values(tmp_path):
    from muscleopt.mapping.scale import scale
    path = tmp_path / "target.osim"
    text = _comments(_with_sentinels(LEG.read_text(), OSIM_EDITS), *_sentinel_texts(OSIM_EDITS))
    path.write_bytes(_cr(_minified(text)).encode())
    result = scale(SAMPLE_MODELS / "leg_reference.osim", path, n_eval=3)
    assert len(result.optimized) == len(read_model(path).muscles)
    out = tmp_path / "out.osim"
    out.write_bytes(result.model_bytes())
    assert _values_of(read_model(out), result.parameters()) == result.parameters()


def test_a_target_without_force_set_is_a_clean_error(tmp_path, capfd):
    path = tmp_path / "empty.osim"
    path.write_text('<OpenSimDocument Version="40000"><Model name="e"/></OpenSimDocument>')
    model = read_model(path)
    with pytest.raises(ModelError, match=r"empty.osim:1: <Model name='e'>: the model has no "
                                         r"<ForceSet>, so no muscles to write into"):
        write_parameters(model, {})
    output = tmp_path / "out.osim"
    code = entry(["-q", "scale", str(SAMPLE_MODELS / "leg_reference.osim"), str(path),
                  "-o", str(output)])
    # The CLI stops earlier, when nothing could be optimized.
    assert code == 2 and "empty.osim: the target has no muscles" in capfd.readouterr().err
    assert not output.exists()


def test_a_missing_muscle_is_a_clean_error(tmp_path):
    model = read_model(LEG)
    with pytest.raises(ModelError, match="muscles not found to write: nobody_r"):
        write_parameters(model, {"nobody_r": {OFL: 0.1}})


# -- URDF ----------------------------------------------------------------------------------

@pytest.mark.parametrize("feature", URDF_FEATURES, ids=lambda f: f.__name__.strip("_"))
@pytest.mark.parametrize("layout", LAYOUTS, ids=lambda f: f.__name__.strip("_"))
def test_urdf_embedded_muscles_any_layout(tmp_path, layout, feature):
    data = _input(ARM.read_text(), URDF_EDITS, layout, feature)
    path = tmp_path / "target.urdf"
    path.write_bytes(data)
    model = read_model(path)
    written = write_parameters(model, _values(URDF_EDITS))
    assert written == _expected(data, URDF_EDITS)
    out = tmp_path / "out.urdf"
    out.write_bytes(written)
    _check_written(model, read_urdf(out), URDF_EDITS)


@pytest.mark.parametrize("feature", URDF_FEATURES, ids=lambda f: f.__name__.strip("_"))
@pytest.mark.parametrize("layout", [_minified, _crlf, _cr], ids=lambda f: f.__name__.strip("_"))
def test_urdf_sidecar_muscles_file_any_layout(tmp_path, layout, feature):
    make = sample_generator("make_sample_urdf")
    arm = make.target_arm()
    skeleton = tmp_path / "skeleton.urdf"
    skeleton.write_text(make.urdf_text(arm, embed_muscles=False))
    data = _input(make.muscles_text(arm), URDF_EDITS, layout, feature)
    muscles = tmp_path / "muscles.xml"
    muscles.write_bytes(data)
    model = read_model(skeleton, muscles)
    written = write_parameters(model, _values(URDF_EDITS))
    assert written == _expected(data, URDF_EDITS)
    out = tmp_path / "out.xml"
    out.write_bytes(written)
    _check_written(model, read_urdf(skeleton, out), URDF_EDITS)


# -- the scanner and the value texts on small documents -----------------------------------

def _edit(document: str, values) -> str:
    def owners(root):
        return {node.get("name"): node for node in root if isinstance(node.tag, str)}
    return write_child_values(document.encode(), "small.xml", owners, values).decode()


@pytest.mark.parametrize("before, after", [
    ("<m name='a'><v> 1.5 </v></m>", "<m name='a'><v> 0.25 </v></m>"),
    ("<m name='a'><v>\n  1.5\n</v></m>", "<m name='a'><v>\n  0.25\n</v></m>"),
    ("<m name='a'><v/></m>", "<m name='a'><v>0.25</v></m>"),
    ("<m name='a'><v></v></m>", "<m name='a'><v>0.25</v></m>"),
    ("<m name='a'><v><![CDATA[ 1.5 ]]></v></m>", "<m name='a'><v><![CDATA[ 0.25 ]]></v></m>"),
    ("<m name='a'><v>1.5<!-- m --></v></m>", "<m name='a'><v>0.25<!-- m --></v></m>"),
    # A comment first: the value stays after it, where OpenSim and the reader find it.
    ("<m name='a'><v><!-- m -->1.5</v></m>", "<m name='a'><v><!-- m -->0.25</v></m>"),
    ("<m name='a'><v>\n <!-- m -->\n 1.5\n</v></m>",
     "<m name='a'><v>\n <!-- m -->\n 0.25\n</v></m>"),
    ("<m name='a'><v><!-- m --></v></m>", "<m name='a'><v>0.25<!-- m --></v></m>"),
    # Text split by a comment, which OpenSim refuses: one text node remains.
    ("<m name='a'><v>1.<!-- m -->5</v></m>", "<m name='a'><v>0.25<!-- m --></v></m>"),
    ("<m name='a'><v a='/>' b=\"x>y\">1.5</v></m>",
     "<m name='a'><v a='/>' b=\"x>y\">0.25</v></m>"),
    ("<m name='a'><w/><?v <v>9</v>?><v>1.5</v></m>",
     "<m name='a'><w/><?v <v>9</v>?><v>0.25</v></m>"),
])
def test_value_texts(before, after):
    assert _edit(f"<r>{before}</r>", {"a": {"v": 0.25}}) == f"<r>{after}</r>"


@pytest.mark.parametrize("before, after", [
    ("<m name='a'>\r\n  <w/>\r\n</m>", "<m name='a'>\r\n  <w/>\r\n  <v>0.25</v>\r\n</m>"),
    ("<m name='a'>\n\n\t<w/> <!-- last -->\n</m>",
     "<m name='a'>\n\n\t<w/> <!-- last -->\n\t<v>0.25</v>\n</m>"),
    ("<m name='a'><w/><x/></m>", "<m name='a'><w/><x/><v>0.25</v></m>"),
    ("<m name='a'/>", "<m name='a'><v>0.25</v></m>"),
])
def test_inserted_elements(before, after):
    assert _edit(f"<r>{before}</r>", {"a": {"v": 0.25}}) == f"<r>{after}</r>"


def test_a_value_element_holding_elements_is_refused():
    with pytest.raises(ModelError, match="<v> holds elements, not a value"):
        _edit("<r><m name='a'><v><x/></v></m></r>", {"a": {"v": 0.25}})


def test_the_scanner_finds_every_element_at_its_bytes():
    document = (b"<?xml version='1.0'?>\r<!-- <a> -->\r<r k=\"1 > 0\"><a/><![CDATA[<b>]]>"
                b"<b x='/>'>t<!-- </b> --></b><?p <c/> ?></r>\r")
    spans = scan(document, "d.xml")
    assert [s.tag for s in spans] == ["r", "a", "b"]
    r, a, b = spans
    assert document[r.start:r.end].startswith(b"<r k=") and document[r.end - 4:r.end] == b"</r>"
    assert a.self_closing and document[a.start:a.end] == b"<a/>"
    assert document[b.content_start:b.content_end] == b"t<!-- </b> -->"
    assert r.children == (1, 2) and b.parent == 0


def test_utf16_files_are_refused_with_a_reason(tmp_path):
    path = tmp_path / "wide.osim"
    path.write_bytes(LEG.read_text().replace('encoding="UTF-8"', 'encoding="UTF-16"')
                     .encode("utf-16"))
    with pytest.raises(ModelError, match="UTF-16"):
        write_parameters(read_model(path), _values(OSIM_EDITS))


# -- the format registry --------------------------------------------------------------------

def test_default_output_names():
    """In the current folder; next to the edited file when it must sit there."""
    assert default_output_path(Path("d/leg.osim")) == Path("leg_opt_N10.osim")
    assert default_output_path(Path("d/arm.urdf"), None, "N5") == Path("arm_opt_N5.urdf")
    assert default_output_path(Path("d/arm.urdf"), Path("e/m.xml"), "S4096") == \
        Path("m_opt_S4096.xml")
    assert default_output_path(Path("d/arm.urdf"), Path("e/m.xml"), "N5", beside_target=True) == \
        Path("e/m_opt_N5.xml")
    assert default_output_path(Path("d/leg.osim"), beside_target=True) == Path("d/leg_opt_N10.osim")
    with pytest.raises(UserError, match=r"x.stl: unknown model format \(expected a name ending in "
                                        r"\.osim or \.xml or \.urdf, or a root element "
                                        r"<OpenSimDocument> or <robot> or <mujoco>\)"):
        default_output_path(Path("x.stl"), None, "N10")


def test_every_format_reads_and_writes_its_own_models():
    assert {f.name for f in FORMATS} == {"OpenSim", "URDF with muscles", "MuJoCo (MJCF)"}
    assert format_of_file("a.OSIM").name == "OpenSim"
    for path in (LEG, ARM):
        model = read_model(path)
        assert model.format in format_of_file(path).model_formats
        assert write_parameters(model, {}) == path.read_bytes()
    with pytest.raises(UserError, match="applies to URDF models only"):
        read_model(LEG, ARM)


# -- the fast locator (issue 29): the same spans as the scanner, or the scanner -------------

_TRICKY = (b"<?xml version='1.0'?>\r<!-- <a> <?x --><r k=\"1 > 0\"><a/><![CDATA[<b> <!-- ]]>"
           b"<b x='/>'>t<!-- </b> <![CDATA[ --></b><?p <c/> <!-- ?><!-- <!DOCTYPE x> -->"
           b"<m name='a'><v>1.5</v><w><v>2</v></w></m></r>\r<!-- after -->")


@pytest.mark.parametrize("data", [LEG.read_bytes(), ARM.read_bytes(), _TRICKY],
                         ids=["leg", "arm", "tricky"])
def test_the_fast_locator_gives_the_scanners_spans(data):
    from lxml import etree

    from muscleopt.io import xml_edit
    from muscleopt.io.xml import parse_xml_bytes

    elements = list(parse_xml_bytes(data, "d.xml").getroot().iter(etree.Element))
    located = xml_edit._Located(data, elements, *xml_edit._tag_offsets(data))
    assert [located[i] for i in range(len(elements))] == scan(data, "d.xml")


def test_a_file_in_another_encoding_is_located_by_the_scanner(monkeypatch):
    from muscleopt.io import xml_edit

    calls = []
    monkeypatch.setattr(xml_edit, "_tag_offsets", lambda data: calls.append(data))
    document = "<?xml version='1.0' encoding='ISO-8859-1'?><r><m name='a'><v>1</v></m></r>"
    assert _edit(document, {"a": {"v": 0.25}}) == document.replace(">1<", ">0.25<")
    assert calls == []  # names may decode otherwise than the scanner's UTF-8: scan


def test_a_value_that_does_not_read_back_is_refused():
    # NaN is written as 'nan', which reads back as a NaN unequal to itself: the
    # edit's own read-back defers to the whole document's check, which says so.
    with pytest.raises(ModelError, match="writing <v> of a failed"):
        _edit("<r><m name='a'><v>1</v></m></r>", {"a": {"v": float("nan")}})


def test_the_reader_and_the_writer_share_one_parse(tmp_path):
    from lxml import etree

    from muscleopt.io import xml

    path = tmp_path / "leg.osim"
    path.write_bytes(LEG.read_bytes())
    read_model(path)
    tree = xml.parse_xml_bytes(path.read_bytes(), str(path), shared=True)
    before = etree.tostring(tree)
    written = write_parameters(read_model(path), _values_of(read_model(path), ["glut_med_r"]))
    assert written == path.read_bytes()  # the same values: the same bytes
    assert xml.parse_xml_bytes(path.read_bytes(), str(path), shared=True) is tree
    assert etree.tostring(tree) == before  # the writer leaves the shared tree as it was
    assert xml.parse_xml_bytes(path.read_bytes() + b" ", str(path), shared=True) is not tree
    assert xml.parse_xml_bytes(path.read_bytes(), str(path)) is not tree  # not shared
