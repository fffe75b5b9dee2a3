"""The package's import layers (pyproject.toml's import-linter contracts):
every import points down the pipeline, and no modules import each other in
a circle at any depth. .ci/run runs lint-imports too; this keeps the check in
a plain pytest run."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_every_import_points_down_and_none_circles():
    program = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if program is None:
        pytest.skip("import-linter is not installed (pip install -e '.[test]')")
    done = subprocess.run([program, "--no-cache"], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "2 kept, 0 broken" in done.stdout, done.stdout[-2000:]
