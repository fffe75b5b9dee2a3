"""The .osim reader's fast paths (issue 29) read what OpenSim reads: value
text stripped of white space, the first child element found past comments and
processing instructions, text split by a comment still refused."""
from __future__ import annotations

import pickle
import re
from pathlib import Path

import pytest

from muscleopt.errors import ModelError
from muscleopt.io import read_osim

SAMPLE = Path(__file__).resolve().parents[1] / "sample_models" / "leg_reference.osim"


def padded(text: str) -> str:
    """Every value element's text with white space (a newline, tabs) around it."""
    return re.sub(r"<(\w+)>([^<>\s][^<>]*?)</\1>", r"<\1>\n\t \2 \t\n</\1>", text)


def commented(text: str) -> str:
    """A comment and a processing instruction before every value element."""
    return re.sub(r"(\n\s*)(<\w+>[^<>]*</\w+>)", r"\1<!-- c --><?pi x?>\2", text)


def model_bytes(model) -> bytes:
    return pickle.dumps(model)


def read_text(tmp_path, text: str):
    path = tmp_path / "model.osim"
    path.write_text(text)
    return read_osim(path)


def strip_sources(model):
    """The model without its sources (line numbers, which the edits move) and file name."""
    import dataclasses

    def strip(value):
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            changes = {f.name: (None if f.name in ("source", "file")
                                else strip(getattr(value, f.name)))
                       for f in dataclasses.fields(value)}
            return dataclasses.replace(value, **changes)
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items()}
        if isinstance(value, tuple):
            return tuple(strip(v) for v in value)
        return value

    return strip(model)


@pytest.mark.parametrize("edit", [padded, commented])
def test_white_space_and_comments_around_values_read_the_same(tmp_path, edit):
    text = SAMPLE.read_text()
    edited = edit(text)
    assert edited != text
    ours = strip_sources(read_text(tmp_path, edited))
    theirs = strip_sources(read_osim(SAMPLE))
    assert model_bytes(ours) == model_bytes(theirs)


def test_text_split_by_a_comment_is_refused(tmp_path):
    text = SAMPLE.read_text().replace("<optimal_fiber_length>0.067</optimal_fiber_length>",
                                      "<optimal_fiber_length>0.0<!-- x -->67</optimal_fiber_length>")
    with pytest.raises(ModelError, match="split by a comment"):
        read_text(tmp_path, text)
