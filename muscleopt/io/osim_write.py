"""Write new muscle parameter values into an existing .osim file, changing
nothing else: every other byte, comment and piece of formatting is kept.

The file is parsed (safely) only to locate the elements; the edit is made on
the original bytes, replacing the text content of each element in place.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Mapping

from muscleopt.errors import ModelError
from muscleopt.io.xml import parse_xml_bytes


def format_value(value: float) -> str:
    """Shortest text that reads back as the same float."""
    return repr(float(value))


def edit_element_text(data: bytes, name: str, edits: Mapping[int, Mapping[str, float]],
                      locate) -> bytes:
    """Replace the text of child elements. ``edits`` maps the source line of
    an element (as lxml reports it) to {child tag: value}; ``locate`` returns
    for (line, tag) the line where that child element starts."""
    line_starts = [0] + [m.end() for m in re.finditer(rb"\n", data)]
    replacements = []
    for owner_line, values in edits.items():
        for tag, value in values.items():
            child_line = locate(owner_line, tag)
            start = line_starts[child_line - 1]
            opening = re.compile(rb"<" + re.escape(tag.encode()) + rb"(\s[^>]*)?>")
            match = opening.search(data, start)
            if match is None:
                raise ModelError(f"cannot locate <{tag}> to write", name, child_line)
            closing = data.find(b"</" + tag.encode() + b">", match.end())
            if closing < 0:
                raise ModelError(f"cannot locate </{tag}> to write", name, child_line)
            old = data[match.end():closing]
            leading = old[:len(old) - len(old.lstrip())]
            trailing = old[len(old.rstrip()):]
            replacements.append((match.end(), closing,
                                 leading + format_value(value).encode() + trailing))
    out = bytearray(data)
    for begin, end, text in sorted(replacements, reverse=True):
        out[begin:end] = text
    return bytes(out)


def write_osim_parameters(path, values: Mapping[str, Mapping[str, float]]) -> bytes:
    """The bytes of the .osim file at ``path`` with, for each muscle name in
    ``values``, its properties {tag: value} replaced."""
    data = Path(path).read_bytes()
    tree = parse_xml_bytes(data, str(path))
    model = tree.getroot().find("Model")
    muscles = {}
    force_set = model.find("ForceSet") if model is not None else None
    objects = force_set.find("objects") if force_set is not None else None
    for node in (objects if objects is not None else []):
        if isinstance(node.tag, str) and node.get("name") in values:
            muscles[node.get("name")] = node
    missing = set(values) - set(muscles)
    if missing:
        raise ModelError(f"muscles not found to write: {', '.join(sorted(missing))}", str(path))
    by_line = {}
    children = {}
    for muscle, node in muscles.items():
        by_line[node.sourceline] = values[muscle]
        for child in node:
            if isinstance(child.tag, str):
                children[(node.sourceline, child.tag)] = child.sourceline

    def locate(line, tag):
        if (line, tag) not in children:
            raise ModelError(f"muscle has no <{tag}> to write", str(path), line)
        return children[(line, tag)]

    edited = edit_element_text(data, str(path), by_line, locate)
    # Check the edit: the result parses and holds exactly the new values.
    check = parse_xml_bytes(edited, str(path)).getroot().find("Model/ForceSet/objects")
    for node in check:
        if isinstance(node.tag, str) and node.get("name") in values:
            for tag, value in values[node.get("name")].items():
                if float(node.find(tag).text) != float(value):
                    raise ModelError(f"writing <{tag}> of {node.get('name')} failed", str(path))
    return edited
