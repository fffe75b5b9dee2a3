"""Every command the docs show runs as printed, in order, one document at a
time, in a fresh copy of the checkout (with ../shared beside it when it is
there): each must exit as documented and produce the files it names.

A code block is an indented (4 spaces) or fenced block of README.md or
docs/*.md. Shell blocks are those whose first word is a command (muscleopt,
python, ...); fenced ``python`` blocks and indented blocks that start with an
import are Python, run by the project's interpreter. Everything else (YAML,
XML, formulas, printed output) is text. An HTML comment on the line before a
block says what the test cannot: ``<!-- docs: skip (reason) -->`` for a
template with placeholders or a step that needs what a test machine lacks (a
scheduler, the network), ``<!-- docs: exit N -->`` for a block documented to
end with status N. The install steps of the quick start (``python3 -m venv``,
``pip install``) are the test environment's own and are not run again; nor is
the test command (this suite).
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import REPO, SHARED_MODELS

DOCUMENTS = ["README.md", *sorted(str(p.relative_to(REPO)) for p in (REPO / "docs").glob("*.md"))]
# The first words of shell blocks ("muscleopt: error: ..." is printed output, not a command).
COMMANDS = ("muscleopt", "python", "python3", "pip", "printf", "mkdir", "cp", "cd", "dask")
MARKER = re.compile(r"<!--\s*docs:\s*(skip|exit)\s*(.*?)\s*-->")
# Options whose value is a file or folder the command writes.
OUTPUT_OPTIONS = ("-o", "--output", "--report", "--out-dir", "--results-dir", "--plots",
                  "--write-setup", "--write-baseline", "--junit")


@dataclass(frozen=True)
class Block:
    document: str
    line: int
    kind: str  # shell | python | text
    text: str
    skip: str | None = None
    exit_code: int = 0


def _kind(first: str, fence: str | None) -> str:
    if fence is not None:
        return {"python": "python", "bash": "shell", "sh": "shell"}.get(fence, "text")
    if first.startswith(("from ", "import ")):
        return "python"
    word = first.split(maxsplit=1)[0] if first.strip() else ""
    shell = word in COMMANDS or word.startswith(".venv/bin/") or re.match(r"[A-Za-z_]+=", word)
    return "shell" if shell else "text"


def blocks(document: str) -> list[Block]:
    lines = (REPO / document).read_text().splitlines()
    found = []
    i = 0
    while i < len(lines):
        line = lines[i]
        fence = None
        if line.startswith("```"):
            fence = line[3:].strip()
            j = i + 1
            while j < len(lines) and not lines[j].startswith("```"):
                j += 1
            body, start, end = lines[i + 1:j], i, j + 1
        elif line.startswith("    ") and line.strip() and \
                (i == 0 or not lines[i - 1].strip() or MARKER.search(lines[i - 1])) \
                and not line.lstrip().startswith(("-", "|", "*")):
            j = i
            while j < len(lines) and (lines[j].startswith("    ") or not lines[j].strip()):
                j += 1
            body, start, end = [text[4:] for text in lines[i:j]], i, j
        else:
            i += 1
            continue
        text = "\n".join(body).strip("\n")
        kind = _kind(text.lstrip(), fence)
        marker = next((MARKER.search(lines[k]) for k in range(max(0, start - 2), start)
                       if MARKER.search(lines[k])), None)
        skip = exit_code = None
        if marker is not None and marker.group(1) == "skip":
            skip = marker.group(2) or "marked"
        elif marker is not None:
            exit_code = int(marker.group(2))
        found.append(Block(document, start + 1, kind, text, skip, exit_code or 0))
        i = end
    return found


def _install_free(text: str) -> str | None:
    """The block without the quick start's install steps (the test
    environment is that install); None when nothing else is left or the
    block is the test command itself."""
    kept = []
    for command in text.replace("\\\n", " ").splitlines():
        parts = [part.strip() for part in command.split("&&")]
        parts = [p for p in parts if p and not re.match(r"(python3? -m venv|(\S*/)?pip3? install)\b", p)]
        if any(re.search(r"\bpytest\b", p) for p in parts):
            return None
        if parts:
            kept.append(" && ".join(parts))
    return "\n".join(kept) or None


def _outputs(text: str) -> list[str]:
    """The files and folders a shell block says it writes (its output options)."""
    named = []
    for command in text.replace("\\\n", " ").splitlines():
        try:
            words = shlex.split(command, comments=True)
        except ValueError:
            continue
        for option, value in zip(words, words[1:]):
            if option in OUTPUT_OPTIONS and not value.startswith("-"):
                named.append(value)
    return named


@pytest.fixture(scope="module")
def venv_bin() -> Path:
    return Path(sys.executable).parent


def _copy_checkout(destination: Path) -> Path:
    """The checkout's tracked files (as a fresh clone has them), with
    ../shared beside the copy when the real one is there."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True)
    root = destination / "checkout"
    for name in listed.stdout.decode().split("\0"):
        if name and (REPO / name).is_file():
            target = root / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, target)
    shared = SHARED_MODELS.parent
    if shared.is_dir():
        (destination / "shared").symlink_to(shared.resolve(), target_is_directory=True)
    return root


def _environment(venv_bin: Path, root: Path) -> dict[str, str]:
    environment = dict(os.environ)
    environment["PATH"] = f"{venv_bin}{os.pathsep}{environment.get('PATH', '')}"
    # The copy, not the checkout the venv's editable install points at.
    environment["PYTHONPATH"] = str(root)
    environment["MPLBACKEND"] = "Agg"
    return environment


def _run(block: Block, root: Path, venv_bin: Path) -> subprocess.CompletedProcess:
    environment = _environment(venv_bin, root)
    if block.kind == "python":
        return subprocess.run([str(venv_bin / "python"), "-c", block.text], cwd=root,
                              env=environment, capture_output=True, text=True, timeout=900)
    script = block.text.replace(".venv/bin/", f"{venv_bin}/")
    return subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=root,
                          env=environment, capture_output=True, text=True, timeout=900)


def _runnable(document: str) -> list[Block]:
    return [b for b in blocks(document) if b.kind != "text"]


@pytest.mark.parametrize("document", DOCUMENTS)
def test_every_command_of_the_document_runs_as_printed(document, tmp_path, venv_bin):
    root = _copy_checkout(tmp_path)
    ran = 0
    for block in _runnable(document):
        if block.skip is not None:
            continue
        text = _install_free(block.text) if block.kind == "shell" else block.text
        if text is None:
            continue
        if "../shared" in text and not SHARED_MODELS.is_dir():
            continue
        done = _run(Block(block.document, block.line, block.kind, text), root, venv_bin)
        where = f"{document}:{block.line}"
        assert done.returncode == block.exit_code, (
            f"{where} exited {done.returncode}, documented {block.exit_code}:\n{text}\n"
            f"--- stdout\n{done.stdout[-2000:]}\n--- stderr\n{done.stderr[-3000:]}")
        if block.kind == "shell":
            missing = [name for name in _outputs(text) if not (root / name).exists()]
            assert not missing, f"{where}: {missing} not written by\n{text}"
        ran += 1
    # README.md always has blocks to run; a document of templates only may have none.
    assert ran > 0 or document != "README.md"


def test_every_skipped_block_gives_its_reason():
    for document in DOCUMENTS:
        for block in _runnable(document):
            assert block.skip is None or block.skip not in ("", "marked"), \
                f"{document}:{block.line}: say why the block is not run"


def test_the_block_reader_finds_commands_and_their_outputs():
    """The reader itself: kinds, markers, install steps and named outputs."""
    assert _kind("muscleopt scale a b", None) == "shell"
    assert _kind("from muscleopt import x", None) == "python"
    assert _kind("F_o,new = F_o,ref", None) == "text"
    assert _kind("muscleopt: error: arm.urdf:232: ...", None) == "text"
    assert _kind('M=$(python -c "...")', None) == "shell"
    assert _kind("name: cohort", "yaml") == "text"
    assert _install_free("python3 -m venv .venv && .venv/bin/pip install -e . && "
                         ".venv/bin/muscleopt scale a b -o c") == ".venv/bin/muscleopt scale a b -o c"
    assert _install_free("python3 -m venv .venv && .venv/bin/pip install -e '.[test]' && "
                         ".venv/bin/python -m pytest -q") is None
    assert _outputs("muscleopt scale a b \\\n    -o x.osim --report r.csv --force") == \
        ["x.osim", "r.csv"]
    readme = blocks("README.md")
    assert any(b.kind == "shell" and b.text.startswith("python3 -m venv") for b in readme)
    # A block right under its marker is a block, and carries the marker.
    marked = [b for b in readme if b.skip is not None]
    assert any(b.text.startswith(".venv/bin/python benchmarks/bench_scale.py") for b in marked)
