"""Read and write every shared .osim model (and the sample models) and keep
the results in one folder, so that two checkouts can be compared byte for
byte (issue 29: the faster reader and writer must change nothing):

    PYTHONPATH=OLD python tools/io_outputs.py before
    PYTHONPATH=NEW python tools/io_outputs.py after
    diff -r before after

The shared models are ../shared/models, or $MUSCLEOPT_SHARED_MODELS. The inputs are made in /tmp/muscleopt-io-inputs (the same paths in both runs:
a Model and its messages hold its file's path).

For each model and each layout (as it is, minified, CRLF and CR line ends,
comments inside the values): the pickle of ``read_model``'s Model (or its
error), and the file with every muscle's optimal_fiber_length,
tendon_slack_length and max_isometric_force written (or the error), as
force scaling writes them. Muscles are found as the writer finds them (the
objects of the ForceSet whose type ends in Muscle), so that a model the reader
refuses is still written.
"""
from __future__ import annotations

import hashlib
import os
import pickle
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("MUSCLEOPT_SHARED_MODELS", REPO.parent / "shared" / "models"))
INPUTS = Path("/tmp/muscleopt-io-inputs")
TAGS = ("optimal_fiber_length", "tendon_slack_length", "max_isometric_force")


def _comments(text: str) -> str:
    """A comment before and after the first values of each tag, as OpenSim
    allows (the value is the one text node)."""
    for number, tag in enumerate(TAGS):
        text = re.sub(f"<{tag}>([^<]*)</{tag}>",
                      lambda m: f"<{tag}><!-- was <{tag}>{m.group(1)}</{tag}> -->"
                                f"{m.group(1)}<!-- {number} --></{tag}>", text, count=5)
    return text


LAYOUTS = {
    "as_is": lambda text: text,
    "minified": lambda text: re.sub(r">\s+<", "><", text),
    "crlf": lambda text: text.replace("\n", "\r\n"),
    "cr": lambda text: text.replace("\n", "\r"),
    "comments": _comments,
}


def _error(error: BaseException) -> bytes:
    return f"{type(error).__name__}: {error}\n".encode()


def main(out: Path) -> None:
    from muscleopt.io.formats.osim_write import _muscles_of, write_osim_parameters
    from muscleopt.io.models import read_model
    from muscleopt.io.xml import parse_xml_bytes

    out.mkdir(parents=True, exist_ok=True)
    work = INPUTS  # one folder for both runs: the Model holds its file's path
    work.mkdir(exist_ok=True)
    models = [(SHARED, m) for m in sorted(SHARED.rglob("*.osim"))]
    models += [(REPO, m) for m in sorted((REPO / "sample_models").glob("*.osim"))]
    for root, model in models:
        text = model.read_bytes().decode("utf-8", "surrogateescape")
        where = hashlib.sha1(str(model.relative_to(root)).encode()).hexdigest()[:6]
        for layout, change in LAYOUTS.items():
            name = f"{model.stem}.{where}.{layout}"
            path = work / f"{name}.osim"
            path.write_bytes(change(text).encode("utf-8", "surrogateescape"))
            try:
                read = pickle.dumps(read_model(path))
            except Exception as error:  # the message is the result
                read = _error(error)
            (out / f"{name}.model").write_bytes(read)
            try:
                data = path.read_bytes()
                muscles = _muscles_of(str(path))(parse_xml_bytes(data, str(path)).getroot())
                values = {m: {tag: 0.0123 + 1e-4 * i + 1e-6 * j for j, tag in enumerate(TAGS)}
                          for i, (m, node) in enumerate(muscles.items())
                          if node.tag.endswith("Muscle")}
                written = write_osim_parameters(path, values)
            except Exception as error:
                written = _error(error)
            (out / f"{name}.written").write_bytes(written)
        print(model, flush=True)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
