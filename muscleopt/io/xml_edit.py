"""Edit the values of XML elements in place, changing no other byte.

A model file is a person's work: its comments, indentation, line ends and
attribute order must survive an edit. So the file is never re-serialized.
Instead a small strict scanner finds the byte offsets of every element of
the document (start tag, content, end tag), understanding comments, CDATA
sections, processing instructions, quoted attribute values (which may hold
``>``) and self-closing tags; only the bytes of the edited element texts
change. The scanner works on the bytes, not on lines, so a file on one line,
with CR, LF or CRLF line ends, or with several elements per line is edited
the same way.

The scanner's elements are matched to lxml's (safe parser, muscleopt.io.xml)
in document order, and its tags must agree with lxml's, so that callers can
find the elements to edit with lxml and the edit lands exactly on them.
After the edit the result is parsed again and every written value read back.

Finding the elements costs little (issue 29: a batch target's write was a
quarter of its CPU): lxml parses the document (which refuses what is not
well-formed), numpy finds the '<' of every tag outside comments, CDATA
sections and processing instructions, and only the elements edited are
scanned (``_Located``): the same spans ``scan`` gives, checked against lxml's
tags at each one. An in-place value edit is read back from its own element
bytes (one small parse), not from the whole document again. A file the fast
path does not read alike (another encoding than UTF-8, a count or tag that
disagrees with lxml) is located by ``scan`` as before.
"""
from __future__ import annotations

import re
from typing import Callable, Mapping, NamedTuple

import numpy as np
from lxml import etree

from muscleopt.errors import ModelError
from muscleopt.io.xml import display_tag, parse_xml_bytes, text_nodes

_WHITESPACE = b" \t\r\n"  # XML's white space (production S)
_NAME = rb"[^\s/>=<!?\"']+"
_ATTRIBUTE = rb"\s+" + _NAME + rb"\s*=\s*(?:\"[^\"<]*\"|'[^'<]*')"  # quoted values may hold '>'
_START_TAG = re.compile(rb"<(" + _NAME + rb")((?:" + _ATTRIBUTE + rb")*)\s*(/?)>")
_END_TAG = re.compile(rb"</(" + _NAME + rb")\s*>")


def format_value(value: float) -> str:
    """Shortest text that reads back as the same float."""
    return repr(float(value))


class Span(NamedTuple):
    """Where one element is in the bytes of its document (offsets into the
    bytes; ``content`` is empty for a self-closing element, whose
    ``content_start == content_end == end``). (A named tuple: cheaper to
    make than a frozen dataclass, and scan makes one per element.)"""
    tag: str
    start: int          # the '<' of the start tag
    content_start: int  # just after the start tag's '>'
    content_end: int    # the '<' of the end tag
    end: int            # just after the end tag's '>'
    self_closing: bool
    parent: int | None  # index of the parent element in document order
    children: tuple[int, ...] = ()  # indices of the child elements


class Piece(NamedTuple):
    """One node of an element's content: ``text``, ``cdata``, ``comment``,
    ``pi`` (processing instruction) or ``element``; [start, end) in bytes."""
    kind: str
    start: int
    end: int


def line_of(data: bytes, offset: int) -> int:
    """1-based line of a byte offset; a line ends at LF, CRLF or a lone CR."""
    before = data[:offset]
    return before.count(b"\n") + before.count(b"\r") - before.count(b"\r\n") + 1


def _refuse_wide_encodings(data: bytes, name: str) -> None:
    # The scanner reads markup as ASCII bytes: true of UTF-8 and the 8-bit
    # encodings, not of UTF-16/32 (which OpenSim does not read either).
    if data[:2] in (b"\xff\xfe", b"\xfe\xff") or b"\x00" in data[:4]:
        raise ModelError("cannot edit a UTF-16 or UTF-32 file in place (save it as UTF-8)", name)


def scan(data: bytes, name: str) -> list[Span]:
    """Every element of the XML document ``data``, in document order."""
    _refuse_wide_encodings(data, name)
    spans: list[Span | None] = []
    # (index, tag, start, content start, child indices) of the elements not yet closed
    opened: list[tuple[int, str, int, int, list[int]]] = []
    parents: list[int | None] = []
    position = 0
    while True:
        position = data.find(b"<", position)
        if position < 0:
            break
        if data.startswith(b"<!--", position):
            position = _after(data, b"-->", position + 4, name, "comment")
        elif data.startswith(b"<![CDATA[", position):
            position = _after(data, b"]]>", position + 9, name, "CDATA section")
        elif data.startswith(b"<?", position):
            position = _after(data, b"?>", position + 2, name, "processing instruction")
        elif data.startswith(b"<!", position):
            raise ModelError("cannot edit a file with a document type declaration (<!DOCTYPE>)",
                             name, line_of(data, position))
        elif data.startswith(b"</", position):
            match = _END_TAG.match(data, position)
            if match is None or not opened:
                raise ModelError("malformed end tag", name, line_of(data, position))
            index, tag, start, content_start, children = opened.pop()
            if match.group(1).decode("utf-8", "replace") != tag:
                raise ModelError(f"end tag </{match.group(1).decode('utf-8', 'replace')}> does "
                                 f"not close <{tag}>", name, line_of(data, position))
            spans[index] = Span(tag, start, content_start, position, match.end(), False,
                                parents[index], tuple(children))
            position = match.end()
        else:
            match = _START_TAG.match(data, position)
            if match is None:
                raise ModelError("malformed start tag", name, line_of(data, position))
            tag = match.group(1).decode("utf-8", "replace")
            index = len(spans)
            spans.append(None)
            parents.append(opened[-1][0] if opened else None)
            if opened:
                opened[-1][4].append(index)
            if match.group(3):
                spans[index] = Span(tag, position, match.end(), match.end(), match.end(), True,
                                    parents[index])
            else:
                opened.append((index, tag, position, match.end(), []))
            position = match.end()
    if opened:
        raise ModelError(f"<{opened[-1][1]}> is not closed", name, line_of(data, opened[-1][2]))
    return spans  # type: ignore[return-value]


def _after(data: bytes, terminator: bytes, start: int, name: str, what: str) -> int:
    end = data.find(terminator, start)
    if end < 0:
        raise ModelError(f"unterminated {what}", name, line_of(data, start))
    return end + len(terminator)


def content_pieces(data: bytes, spans: list[Span], index: int) -> list[Piece]:
    """The nodes of element ``index``'s content, in order."""
    span = spans[index]
    children = [spans[i] for i in span.children]
    pieces: list[Piece] = []
    position = span.content_start
    child = 0
    while position < span.content_end:
        if child < len(children) and children[child].start == position:
            pieces.append(Piece("element", position, children[child].end))
            position = children[child].end
            child += 1
            continue
        for kind, opening, closing in (("comment", b"<!--", b"-->"),
                                       ("cdata", b"<![CDATA[", b"]]>"), ("pi", b"<?", b"?>")):
            if data.startswith(opening, position):
                end = data.index(closing, position + len(opening)) + len(closing)
                pieces.append(Piece(kind, position, end))
                position = end
                break
        else:
            end = data.find(b"<", position, span.content_end)
            end = span.content_end if end < 0 else end
            pieces.append(Piece("text", position, end))
            position = end
    return pieces


def _core(data: bytes, start: int, end: int) -> tuple[int, int]:
    """[start, end) without its leading and trailing XML white space."""
    while start < end and data[start] in _WHITESPACE:
        start += 1
    while end > start and data[end - 1] in _WHITESPACE:
        end -= 1
    return start, end


def _text_edits(data: bytes, spans: list[Span], index: int, value: bytes, name: str):
    """Replacements [(start, end, bytes)] that make element ``index``'s text
    ``value``. Surrounding white space, comments and processing instructions
    stay. The value goes where the old value was, also after a comment (where
    OpenSim and muscleopt's reader find it: ``xml.value_text``), else at the
    front. Other character data is removed, so that the element holds one
    text node, which is what OpenSim requires."""
    span = spans[index]
    if span.self_closing:
        slash = data.rindex(b"/", span.start, span.end)
        return [(slash, span.end, b">" + value + b"</" + span.tag.encode() + b">")]
    if not span.children and data.find(b"<", span.content_start, span.content_end) < 0:
        # Text only (the usual value element): what the general case below
        # gives for one text piece, or none (its core, else its end).
        return [(*_core(data, span.content_start, span.content_end), value)]
    pieces = content_pieces(data, spans, index)
    if any(piece.kind == "element" for piece in pieces):
        raise ModelError(f"<{span.tag}> holds elements, not a value", name,
                         line_of(data, span.start))
    data_pieces = []  # (piece, core start, core end) of character data that is not blank
    for piece in pieces:
        if piece.kind == "text":
            core = _core(data, piece.start, piece.end)
        elif piece.kind == "cdata":
            core = _core(data, piece.start + 9, piece.end - 3)
        else:
            continue
        if core[1] > core[0] or piece.kind == "cdata":
            data_pieces.append((piece, *core))
    if data_pieces:
        _, start, end = data_pieces[0]
        edits = [(start, end, value)]
    else:
        front = span.content_start
        if pieces and pieces[0].kind == "text":
            front = _core(data, pieces[0].start, pieces[0].end)[0]
        edits = [(front, front, value)]
    for piece, start, end in data_pieces[1:]:
        if piece.kind == "cdata":
            edits.append((piece.start, piece.end, b""))
        else:
            edits.append((start, end, b""))
    return edits


def _separator(data: bytes, spans: list[Span], index: int) -> bytes:
    """The line end and indentation before the last child element of
    element ``index`` (nothing on a file without them)."""
    if not spans[index].children:
        return b""
    start = spans[spans[index].children[-1]].start
    begin = start
    while begin > spans[index].content_start and data[begin - 1] in _WHITESPACE:
        begin -= 1
    white = data[begin:start]
    line_break = max(white.rfind(b"\n"), white.rfind(b"\r"))
    if line_break < 0:
        return white
    if white[line_break:line_break + 1] == b"\n" and white[line_break - 1:line_break] == b"\r":
        line_break -= 1
    return white[line_break:]


def _insertion(data: bytes, spans: list[Span], index: int, tag: str, value: bytes):
    """A replacement that adds ``<tag>value</tag>`` as the last child of
    element ``index``, indented and line-ended like its sibling elements."""
    span = spans[index]
    element = b"<" + tag.encode() + b">" + value + b"</" + tag.encode() + b">"
    if span.self_closing:
        slash = data.rindex(b"/", span.start, span.end)
        return (slash, span.end, b">" + element + b"</" + span.tag.encode() + b">")
    position = span.content_end
    while position > span.content_start and data[position - 1] in _WHITESPACE:
        position -= 1
    return (position, position, _separator(data, spans, index) + element)


def _first_child(element, tag: str):
    if tag.isidentifier():
        # lxml's filter in C (a plain name matches only elements without a
        # namespace, as ``==`` does; '*' and '{...}' would be patterns).
        return next(element.iterchildren(tag), None)
    for child in element:
        if child.tag == tag:
            return child
    return None


def child_value(element, tag: str) -> float | None:
    """The number in ``element``'s first ``<tag>`` child, as muscleopt's
    readers (and OpenSim) read it; None when absent, not a number, or not
    one text node."""
    child = _first_child(element, tag)
    return None if child is None else _value_of(child)


def _value_of(element) -> float | None:
    pieces = text_nodes(element)
    if not pieces or len(pieces) > 1:
        return None
    try:
        return float(pieces[0])
    except ValueError:
        return None


class _Mismatch(Exception):
    """The fast locator does not read the file as ``scan`` would: locate by ``scan``."""


# An encoding declaration other than UTF-8 or ASCII: names may then decode differently.
_ENCODING = re.compile(rb"^(?:\xef\xbb\xbf)?<\?xml[^>]*?\bencoding\s*=\s*[\"']([A-Za-z0-9._-]+)")
_UTF8 = (b"utf-8", b"utf8", b"us-ascii", b"ascii")


def _tag_offsets(data: bytes) -> tuple[np.ndarray, np.ndarray] | None:
    """The offsets of the '<' of every start (or empty-element) tag and of
    every end tag, in document order, of a document lxml parsed (so
    well-formed, without a DTD: a '<' is a tag, or opens or lies in a
    comment, CDATA section or processing instruction). None when the
    markup is not what that assumes (the caller then uses ``scan``)."""
    a = np.frombuffer(data + b"\0" * 9, dtype=np.uint8)
    lt = np.flatnonzero(a[:len(data)] == 0x3C)
    after = a[lt + 1]
    # Comments, CDATA sections and processing instructions, and where each
    # ends: its first terminator after its opening, as scan's _after finds it.
    opening = np.flatnonzero((after == 0x21) | (after == 0x3F))  # '<!', '<?'
    starts = lt[opening]
    bang = after[opening] == 0x21
    comment = bang & (a[starts + 2] == 0x2D) & (a[starts + 3] == 0x2D)
    cdata = bang & (a[starts + 2] == 0x5B)
    for i in np.flatnonzero(cdata).tolist():
        cdata[i] = data.startswith(b"<![CDATA[", int(starts[i]))
    pi = ~bang
    known = comment | cdata | pi
    ends = starts + 2  # another '<!': fine inside a comment, else a declaration (below)
    unterminated = len(data) + 1  # (fine inside another section, e.g. '<![CDATA[' in a comment)
    gt = None
    for kind, skip, terminator in ((comment, 4, b"-->"), (cdata, 9, b"]]>"), (pi, 2, b"?>")):
        count = int(kind.sum())
        if count == 0:
            continue
        if count < 16:  # a few (the XML declaration): find each
            for i in np.flatnonzero(kind).tolist():
                found = data.find(terminator, int(starts[i]) + skip)
                ends[i] = found + len(terminator) if found >= 0 else unterminated
            continue
        if gt is None:
            gt = np.flatnonzero(a[:len(data)] == 0x3E)
        closing = gt  # the '>' that end this kind: after its terminator's other bytes
        for i, byte in enumerate(reversed(terminator[:-1])):
            closing = closing[a[np.maximum(closing - 1 - i, 0)] == byte]
        first = closing - (len(terminator) - 1)  # where each terminator starts
        found = np.searchsorted(first, starts[kind] + skip)
        ends[kind] = np.where(found < len(first), first[np.minimum(found, len(first) - 1)]
                              + len(terminator), unterminated) if len(first) else unterminated
    if len(starts) > 1 and np.any(starts[1:] < ends[:-1]):
        # An opening inside another section (e.g. '<?' in a comment): keep
        # the ones that start after the previous kept one ends, as scan does.
        kept, reach = [], -1
        for i, (start, end) in enumerate(zip(starts.tolist(), ends.tolist())):
            if start >= reach:
                kept.append(i)
                reach = end
        opening, ends, known = opening[kept], ends[kept], known[kept]
    if not np.all(known) or np.any(ends == unterminated):
        return None  # a declaration (<!DOCTYPE ...>), which scan refuses, or unterminated
    if len(opening):
        # '<' from a section's opening up to its end are not tags: +1 at the
        # opening, -1 at the first '<' after its end (sections do not overlap).
        depth = np.zeros(len(lt) + 1, dtype=np.int8)
        depth[opening] = 1
        depth[np.searchsorted(lt, ends)] -= 1  # (distinct: one section ends before the next opens)
        visible = np.cumsum(depth[:-1]) == 0
        lt, after = lt[visible], after[visible]
    closing_tag = after == 0x2F  # '</'
    return lt[~closing_tag], lt[closing_tag]


class _Located:
    """The spans ``scan`` gives, each computed when asked for (``spans[i]``)
    from the tag offsets and lxml's elements; ``position[element]`` is an
    element's index. Raises _Mismatch where the bytes and lxml disagree."""

    def __init__(self, data: bytes, elements: list, starts: list[int], ends: list[int]):
        self.data, self.elements, self.starts, self.ends = data, elements, starts, ends
        self.spans: dict[int, Span] = {}
        self.indices: dict[object, int] = {}
        self.hint = 0
        self.position = self  # so that ``position[element]`` reads as for a dict

    def __len__(self) -> int:
        return len(self.elements)

    def index(self, element) -> int:
        """The element's index among all, searched from the last one found
        (edits go through the document mostly in order)."""
        index = self.indices.get(element)
        if index is None:
            try:
                index = self.elements.index(element, self.hint)
            except ValueError:
                index = self.elements.index(element, 0, self.hint)
            self.indices[element] = index
        self.hint = index
        return index

    def __getitem__(self, key):
        if not isinstance(key, int):
            return self.index(key)
        span = self.spans.get(key)
        if span is None:
            span = self.spans[key] = self._span(key)
        return span

    def _span(self, index: int) -> Span:
        data, element = self.data, self.elements[index]
        start = int(self.starts[index])
        match = _START_TAG.match(data, start)
        if match is None:
            raise _Mismatch
        tag = match.group(1).decode("utf-8", "replace")
        if tag != element.tag and _local(tag) != _local(element.tag):
            raise _Mismatch
        parent = element.getparent()
        parent_index = None if parent is None else self.index(parent)
        children, position = [], index + 1
        for child in (element.iterchildren(etree.Element) if len(element) else ()):
            self.indices[child] = position = self.elements.index(child, position)
            children.append(position)
        if match.group(3):
            if children:
                raise _Mismatch
            return Span(tag, start, match.end(), match.end(), match.end(), True, parent_index)
        # The end tag: the first after the last child element (or the start tag).
        after = self[children[-1]].end if children else match.end()
        found = int(self.ends.searchsorted(after))
        if found >= len(self.ends):
            raise _Mismatch
        end = _END_TAG.match(data, int(self.ends[found]))
        if end is None or end.group(1).decode("utf-8", "replace") != tag:
            raise _Mismatch
        return Span(tag, start, match.end(), end.start(), end.end(), False, parent_index,
                    tuple(children))


def _locate(data: bytes, name: str, owners, values: Mapping, what: str):
    """The owners found in ``data``, its element spans and each element's
    index among them (the byte offsets the edits are made at); None when
    ``values`` asks for no edit. Refuses owners that are absent, and a file
    whose elements the scanner and lxml do not see alike. The spans are a
    ``_Located`` when the fast locator applies, else ``scan``'s list."""
    tree = parse_xml_bytes(data, name, shared=True)  # (the reader's, after reading this file)
    found = owners(tree.getroot())
    if not found:
        raise ModelError(f"the model has no {what} to write into", name)
    missing = sorted(set(values) - set(found))
    if missing:
        raise ModelError(f"{what} not found to write: {', '.join(missing)}", name)
    if not any(values.values()):
        return None
    _refuse_wide_encodings(data, name)
    encoding = _ENCODING.match(data)
    if encoding is None or encoding.group(1).lower() in _UTF8:
        elements = list(tree.getroot().iter(etree.Element))
        offsets = _tag_offsets(data)
        if offsets is not None and len(offsets[0]) == len(elements):
            located = _Located(data, elements, *offsets)
            return found, located, located.position, tree
    return (found, *_scanned(data, name, tree), tree)


def _scanned(data: bytes, name: str, tree):
    """``_locate``'s owners, spans and positions by ``scan`` of the whole file."""
    spans = scan(data, name)
    elements = [e for e in tree.getroot().iter() if isinstance(e.tag, str)]
    if len(elements) != len(spans) or any(
            _local(element.tag) != _local(span.tag) for element, span in zip(elements, spans)):
        raise ModelError("cannot locate the elements to edit (the file's structure is not "
                         "what the XML parser reads)", name)
    return spans, {element: i for i, element in enumerate(elements)}


def _edit_located(edit, data: bytes, name: str, owners, values: Mapping, what: str) -> bytes:
    """``edit(found, spans, position)`` with the fast locator, and again with
    ``scan``'s spans where the fast one disagrees with lxml (it gives the
    same spans where it agrees, so the same edit); ``data`` when ``values``
    asks for no edit."""
    located = _locate(data, name, owners, values, what)
    if located is None:
        return data
    found, spans, position, tree = located
    try:
        return edit(found, spans, position)
    except _Mismatch:
        spans, position = _scanned(data, name, tree)
        return edit(found, spans, position)


def _same_element(parsed, original) -> bool:
    if parsed.tag != original.tag or len(parsed) != len(original):
        return False
    if len(original) == 0:  # no child nodes: its one text
        same_text = parsed.text == original.text
    else:
        same_text = text_nodes(parsed) == text_nodes(original)
    return same_text and (parsed.attrib == original.attrib if original.attrib else
                          not parsed.attrib)


def _read_back_in_place(data: bytes, name: str, edited: list) -> bool:
    """Whether each edited value element [(key, tag, value, element, span,
    replacements)], parsed from its own bytes, holds its new value. Those
    bytes must first parse as lxml read the element in the whole document
    (else False: no local answer). The rest of the file is unchanged, so
    this is the whole document's read-back, at the cost of ~1 % of it."""
    old, new = [], []
    for _, _, _, _, span, replacements in edited:
        fragment = data[span.start:span.end]
        if any(start < span.start or end > span.end for start, end, _ in replacements):
            return False
        old.append(fragment)
        new.append(_apply(fragment, [(start - span.start, end - span.start, text)
                                     for start, end, text in replacements], name))
    try:
        root = parse_xml_bytes(b"<c><o>" + b"".join(old) + b"</o><n>" + b"".join(new)
                               + b"</n></c>", name).getroot()
    except ModelError:
        return False
    if len(root) != 2 or len(root[0]) != len(edited) or len(root[1]) != len(edited):
        return False
    for (_, _, value, element, _, _), before, after in zip(edited, root[0], root[1]):
        if not _same_element(before, element) or after.tag != element.tag:
            return False
        if _value_of(after) != float(value):
            return False  # the whole document's check says which value failed
    return True


def write_child_values(data: bytes, name: str, owners: Callable[[object], Mapping[str, object]],
                       values: Mapping[str, Mapping[str, float]], what: str = "muscles") -> bytes:
    """``data`` with, for each key of ``values``, the text of the child
    elements {tag: value} of the element ``owners(root)[key]`` replaced; a
    child that is absent (its value came from a default) is added after the
    owner's last child, formatted like its siblings.

    ``owners`` finds the owner elements (e.g. muscles by name) in an lxml
    root; it is applied to the original and to the edited document, whose
    values are then read back (an edit in place: from the edited elements'
    own bytes)."""
    return _edit_located(lambda found, spans, position: _write_child_values(
        data, name, owners, values, found, spans, position), data, name, owners, values, what)


def _write_child_values(data, name, owners, values, found, spans, position) -> bytes:
    replacements = []
    edited = []  # the values written in place, to read back
    inserted = False
    for key, tags in values.items():
        owner = found[key]
        position[owner]  # (the fast locator then finds its children from there)
        for tag, value in tags.items():
            text = format_value(value).encode()
            child = _first_child(owner, tag)
            if child is None:
                replacements.append(_insertion(data, spans, position[owner], tag, text))
                inserted = True
            else:
                index = position[child]
                edits = _text_edits(data, spans, index, text, name)
                replacements.extend(edits)
                edited.append((key, tag, value, child, spans[index], edits))
    result = _apply(data, replacements, name)
    if not inserted and isinstance(spans, _Located) and _read_back_in_place(data, name, edited):
        return result
    # Check the edit: the result parses and holds exactly the new values.
    check = owners(parse_xml_bytes(result, name).getroot())
    for key, tags in values.items():
        for tag, value in tags.items():
            if key not in check or child_value(check[key], tag) != float(value):
                raise ModelError(f"writing <{tag}> of {key} failed", name)
    return result


def _local(tag: str) -> str:
    # lxml spells OpenSim's nested-class names (Outer::Inner) with U+02D0.
    return display_tag(tag).rsplit("}", 1)[-1].rsplit(":", 1)[-1]


def _apply(data: bytes, replacements, name: str) -> bytes:
    """Apply [(start, end, bytes)] replacements, which must not overlap
    (insertions at one point keep their order)."""
    ordered = sorted(enumerate(replacements), key=lambda item: (item[1][0], item[1][1], item[0]))
    out = []
    position = 0
    for _, (start, end, text) in ordered:
        if start < position:
            raise ModelError("overlapping edits (an element written twice)", name)
        out.append(data[position:start])
        out.append(text)
        position = end
    out.append(data[position:])
    return b"".join(out)


_ATTRIBUTE_PARTS = re.compile(rb"\s+(" + _NAME + rb")\s*=\s*(\"[^\"<]*\"|'[^'<]*')")


def _attributes(data: bytes, span: Span):
    """(name, value start, value end) of each attribute of the start tag, in
    order (the offsets are of the value inside its quotes)."""
    position = span.start + 1 + len(span.tag.encode())
    while True:
        match = _ATTRIBUTE_PARTS.match(data, position, span.content_start)
        if match is None:
            return
        yield match.group(1).decode("utf-8", "replace"), match.start(2) + 1, match.end(2) - 1
        position = match.end()


def _attribute_edit(data: bytes, span: Span, attribute: str, value: bytes, name: str):
    """A replacement that makes ``attribute`` of element ``span``'s start tag
    ``value``: its value replaced in place (its quotes kept), or, when
    absent, `` attribute="value"`` added after the last attribute."""
    tag_end = span.content_start  # just after the start tag's '>'
    for found, start, end in _attributes(data, span):
        if found == attribute:
            return (start, end, value)
    # After the last attribute (or the tag name): before white space and '/>' or '>'.
    end = tag_end - (2 if span.self_closing else 1)
    while end > span.start and data[end - 1] in _WHITESPACE:
        end -= 1
    return (end, end, b" " + attribute.encode() + b'="' + value + b'"')


def write_attribute_values(data: bytes, name: str, owners: Callable[[object], Mapping[str, object]],
                           values: Mapping[str, Mapping[str, str]], what: str = "muscles") -> bytes:
    """``data`` with, for each key of ``values``, the attributes {name: text}
    of the element ``owners(root)[key]`` set: an existing attribute's value
    is replaced between its quotes, an absent one (its value came from a
    default, or the program's) is added at the end of the start tag. Every
    other byte is kept; the result is parsed again and every written value
    read back. ``owners`` as for ``write_child_values``."""
    return _edit_located(lambda found, spans, position: _write_attribute_values(
        data, name, owners, values, found, spans, position), data, name, owners, values, what)


def _write_attribute_values(data, name, owners, values, found, spans, position) -> bytes:
    replacements = []
    for key, attributes in values.items():
        span = spans[position[found[key]]]
        for attribute, text in attributes.items():
            if any(c in text for c in "<&"):
                raise ModelError(f"cannot write {attribute}={text!r} of {key}", name)
            replacements.append(_attribute_edit(data, span, attribute, text.encode(), name))
    edited = _apply(data, replacements, name)
    check = owners(parse_xml_bytes(edited, name).getroot())
    for key, attributes in values.items():
        for attribute, text in attributes.items():
            if key not in check or check[key].get(attribute) != text:
                raise ModelError(f"writing {attribute} of {key} failed", name)
    return edited


def insert_child_elements(data: bytes, name: str, owners: Callable[[object], Mapping[str, object]],
                          elements: Mapping[str, tuple[str, Mapping[str, float]]],
                          what: str = "muscles") -> bytes:
    """``data`` with, for each key of ``elements`` = (tag, {child: value}), a
    new element ``<tag>`` holding those children added as the last child of
    ``owners(root)[key]``, indented one level deeper than its siblings (as
    OpenSim writes an object property). Refuses an owner that has a ``<tag>``
    already."""
    def edit(found, spans, position):
        return _insert_child_elements(data, name, owners, elements, found, spans, position)
    return _edit_located(edit, data, name, owners, {k: dict(v[1]) for k, v in elements.items()},
                         what)


def _insert_child_elements(data, name, owners, elements, found, spans, position) -> bytes:
    replacements = []
    for key, (tag, children) in elements.items():
        owner = found[key]
        if _first_child(owner, tag) is not None:
            raise ModelError(f"{key} has a <{tag}> already", name, owner.sourceline)
        index = position[owner]
        separator = _separator(data, spans, index)
        unit = b"\t" if b"\t" in separator or not separator else b"    "
        inner = separator + unit if separator else b""
        body = b"".join(inner + b"<" + child.encode() + b">" + format_value(value).encode()
                        + b"</" + child.encode() + b">" for child, value in children.items())
        replacements.append(_insertion(data, spans, index, tag, body + separator))
    edited = _apply(data, replacements, name)
    check = owners(parse_xml_bytes(edited, name).getroot())
    for key, (tag, children) in elements.items():
        added = _first_child(check[key], tag) if key in check else None
        if added is None or any(child_value(added, c) != float(v) for c, v in children.items()):
            raise ModelError(f"adding <{tag}> to {key} failed", name)
    return edited
