"""Safe XML parsing.

XML is parsed without entity expansion, DTD loading or network access: a
model file is data, never a program.

OpenSim reads and writes XML without namespaces: it names nested classes
``Outer::Inner`` (``<HuntCrossleyForce::ContactParametersSet>``), a legal
XML 1.0 name that libxml2 (always namespace-aware) refuses. Such element
names are read with each colon replaced by ``NAME_COLON`` (lxml cannot hold a
colon in a tag name without a namespace); ``display_tag`` gives the name back.
Files without such names are parsed exactly as before, in one pass.
"""
from __future__ import annotations

import math
import os
import re

from lxml import etree

from muscleopt.errors import ModelError
# Writing moved to io/files.py; these names stay importable from here.
from muscleopt.io.files import read_regular, write_all_atomically, write_atomically  # noqa: F401
from muscleopt.io.limits import check_tags

_MAX_BYTES = 512 * 1024 * 1024


def parse_xml(path: str | os.PathLike, shared: bool = False) -> etree._ElementTree:
    data = read_regular(path)  # regular files of bounded size only (io/limits.py)
    check_tags(data, str(path))
    return parse_xml_bytes(data, str(path), shared)


# The last document parsed with ``shared=True``: a model file is read, fitted,
# then written (xml_edit finds the muscles in the same bytes), so its second
# parse (~45 M instructions for a Rajagopal copy, half of writing it) is this
# tree. Callers that share must not modify the tree. Documents up to this
# size only (a tree takes ~6 times its file).
_SHARED_MAX_BYTES = 8 * 1024 * 1024
_shared: tuple[bytes, etree._ElementTree] | None = None


def parse_xml_bytes(data: bytes, name: str, shared: bool = False) -> etree._ElementTree:
    """The safe parse of ``data`` (``name`` for messages). With ``shared``,
    the tree of the last shared parse when its bytes are ``data``'s (the
    same bytes always parse alike), else a new one, remembered."""
    global _shared
    if shared:
        last = _shared
        if last is not None and last[0] == data:
            return last[1]
    tree = _parse_safely(data, name)
    if shared and len(data) <= _SHARED_MAX_BYTES:
        _shared = (data, tree)
    return tree


def _parse_safely(data: bytes, name: str) -> etree._ElementTree:
    if len(data) > _MAX_BYTES:
        raise ModelError("file too large for a model", name)
    try:
        tree = _parse(data)
    except etree.XMLSyntaxError as error:
        # A DTD makes the parser fail on the entities it does not expand: say why.
        declaration = _dtd_declaration(data)
        if declaration is not None:
            raise _dtd_error(name, data, declaration.start()) from None
        tree = _parse_colon_names(data, error, name)
        if tree is None:
            raise _syntax_error(name, error) from None
    except ValueError as error:
        raise ModelError(f"not XML ({' '.join(str(error).split())})", name) from None
    docinfo = tree.docinfo
    if docinfo.internalDTD is not None or docinfo.externalDTD is not None or _has_entities(tree):
        declaration = _dtd_declaration(data)
        raise _dtd_error(name, data, declaration.start() if declaration else 0)
    return tree


def _parse(data: bytes) -> etree._ElementTree:
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             dtd_validation=False, huge_tree=False, remove_comments=False)
    return etree.ElementTree(etree.fromstring(data, parser))


def _syntax_error(name: str, error: etree.XMLSyntaxError) -> ModelError:
    line = error.lineno if error.lineno else None
    message = error.msg if hasattr(error, "msg") and error.msg else str(error)
    message = display_tag(" ".join(message.split()))
    return ModelError(f"not well-formed XML ({message})", name, line)


# A colon in an element name stands for this letter in the tree: a name
# character (XML 1.0 5th edition NameStartChar, so a name may begin with it)
# that looks like a colon, U+02D0 MODIFIER LETTER TRIANGULAR COLON. A file
# that holds it already is not rewritten, so that every one in the tree is a
# replaced colon.
NAME_COLON = "\u02d0"
_NAME_COLON_UTF8 = NAME_COLON.encode()
# An element name (start or end tag) holding a colon. A match outside markup
# (in a comment, CDATA section or processing instruction) is replaced too, and
# restored after parsing.
_COLON_NAME = re.compile(rb"(</?)([^\s<>/!?=:\"']*:[^\s<>/=\"']*)")
_ENCODING = re.compile(rb"^(?:\xef\xbb\xbf)?<\?xml[^>]*?\bencoding\s*=\s*[\"']([A-Za-z0-9._-]+)")


def text_nodes(element) -> list[str]:
    """The text nodes of ``element`` as OpenSim's XML reader (Simbody's Xml
    over TinyXML) keeps them: the text before its first child node and the
    text after each comment or processing instruction in it, blank ones
    dropped. lxml merges a CDATA section into the text around it."""
    pieces = [element.text] + [node.tail for node in element if not isinstance(node.tag, str)]
    return [piece for piece in pieces if piece is not None and piece.strip()]


def value_text(element, file: str | None = None) -> str | None:
    """The text of a value element as OpenSim reads it, stripped: its one text
    node, wherever it sits among comments (``<l><!-- m --> 0.1</l>`` holds
    0.1); None when it has none. Text split by a comment is refused, as
    OpenSim refuses it (Simbody's ``Xml::Element::getValue``: "is not a value
    element")."""
    if len(element) == 0:  # no child nodes (comments included): the usual value element
        text = element.text
        return text.strip() or None if text is not None else None
    pieces = text_nodes(element)
    if len(pieces) > 1:
        raise ModelError("its text is split by a comment or processing instruction into "
                         f"{len(pieces)} pieces (OpenSim refuses such an element: one text "
                         "only)", file, element.sourceline, f"<{display_tag(element.tag)}>")
    return pieces[0].strip() if pieces else None


def document_element(root, tag: str, file: str | None = None, what: str | None = None):
    """The element ``tag`` of an OpenSim document: the root itself, or the
    root's child (``<OpenSimDocument><tag>``). When neither: None, or with
    ``what`` (what such a file is) one ModelError at the root's line."""
    found = root if root.tag == tag else root.find(tag)
    if found is None and what is not None:
        raise ModelError(f"no <{tag}> element ({what})", file, root.sourceline)
    return found


def child_value(element, tag: str, file: str | None = None) -> str | None:
    """The value (as :func:`value_text`) of ``element``'s first child
    ``tag``; None when there is no such child or it is empty."""
    found = element.find(tag)
    return None if found is None else (value_text(found, file) or None)


def child_line(element, tag: str) -> int | None:
    """The line of ``element``'s first child ``tag``, else of ``element``."""
    found = element.find(tag)
    return (found if found is not None else element).sourceline


# Typed values of child elements, one wording for every setup and force file:
# "<tag> 'text' is not ...", located by file and line (and the owner's name).

def _refuse(element, tag, value, what, file, owner):
    return ModelError(f"<{tag}> {value!r} is not {what}", file, child_line(element, tag), owner)


def child_number(element, tag: str, default, file: str | None = None, owner: str | None = None):
    """The number in ``element``'s child ``tag`` (inf and nan as Python reads
    them), ``default`` when there is none."""
    value = child_value(element, tag, file)
    if value is None:
        return default
    try:
        return float(value)
    except ValueError:
        raise _refuse(element, tag, value, "a number", file, owner) from None


def child_integer(element, tag: str, default, file: str | None = None,
                  owner: str | None = None):
    """The whole number in ``element``'s child ``tag``; ``default`` when none."""
    value = child_value(element, tag, file)
    if value is None:
        return default
    try:
        return int(value)
    except ValueError:
        raise _refuse(element, tag, value, "a whole number", file, owner) from None


def child_numbers(element, tag: str, count: int, default, file: str | None = None,
                  owner: str | None = None, finite: bool = False):
    """The ``count`` numbers in ``element``'s child ``tag`` as a tuple (all
    finite with ``finite``); ``default`` when there is none."""
    value = child_value(element, tag, file)
    if value is None:
        return default
    try:
        numbers = tuple(float(v) for v in value.split())
    except ValueError:
        numbers = ()
    if len(numbers) != count or (finite and not all(math.isfinite(v) for v in numbers)):
        what = f"{count} {'finite ' if finite else ''}number{'s' if count > 1 else ''}"
        raise _refuse(element, tag, value, what, file, owner)
    return numbers


def child_flag(element, tag: str, default, file: str | None = None, owner: str | None = None):
    """true or false (any case) in ``element``'s child ``tag``; ``default`` when none."""
    value = child_value(element, tag, file)
    if value is None:
        return default
    if value.lower() not in ("true", "false"):
        raise _refuse(element, tag, value, "true or false", file, owner)
    return value.lower() == "true"


def display_tag(tag) -> str:
    """An element's name as the file spells it (``Outer::Inner``)."""
    return tag.replace(NAME_COLON, ":") if isinstance(tag, str) else str(tag)


def _parse_colon_names(data: bytes, error: etree.XMLSyntaxError,
                       name: str) -> etree._ElementTree | None:
    """Parse again with the colons of element names replaced by NAME_COLON,
    when the first parse failed on namespaces; None when that was not the
    failure or the replacement cannot be undone exactly."""
    if not any(entry.domain == etree.ErrorDomains.NAMESPACE for entry in error.error_log):
        return None
    encoding = _ENCODING.match(data)
    if encoding is not None and encoding.group(1).lower() not in (b"utf-8", b"utf8", b"us-ascii",
                                                                   b"ascii"):
        return None  # the replacement is written in UTF-8
    if _NAME_COLON_UTF8 in data:
        return None
    replaced = _COLON_NAME.sub(lambda m: m.group(1) + m.group(2).replace(b":", _NAME_COLON_UTF8),
                               data)
    if replaced == data:
        return None
    try:
        tree = _parse(replaced)
    except etree.XMLSyntaxError as again:
        raise _syntax_error(name, again) from None
    # Outside markup a name can only be in a comment, a processing instruction
    # or a CDATA section (element text): restore those.
    if b"<![CDATA[" in data:
        root = tree.getroot()
        nodes = [node for top in (*root.itersiblings(preceding=True), root, *root.itersiblings())
                 for node in top.iter()]
    else:
        nodes = tree.xpath("//comment()[contains(., $c)] | //processing-instruction()"
                           "[contains(., $c)]", c=NAME_COLON)
    for node in nodes:
        if node.text is not None and NAME_COLON in node.text:
            node.text = node.text.replace(NAME_COLON, ":")
        if node.tail is not None and NAME_COLON in node.tail:
            node.tail = node.tail.replace(NAME_COLON, ":")
    return tree


_DTD = re.compile(rb"<!\s*(DOCTYPE|ENTITY)\b")
_FIRST_ELEMENT = re.compile(rb"<[A-Za-z_:]")


def _dtd_declaration(data: bytes):
    """Where a DTD starts in the prolog (before the first element), or None."""
    first = _FIRST_ELEMENT.search(data)
    return _DTD.search(data, 0, first.start() if first else len(data))


def _dtd_error(name: str, data: bytes, offset: int) -> ModelError:
    return ModelError("refusing an XML file with a DTD or entity declarations (<!DOCTYPE>, "
                      "<!ENTITY>): a model file needs neither, and entities are never expanded",
                      name, data.count(b"\n", 0, offset) + 1)


def _has_entities(tree) -> bool:
    # lxml's filter in C (etree.Entity selects entity references only).
    return next(tree.iter(etree.Entity), None) is not None
