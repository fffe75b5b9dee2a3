"""Ctrl-C at the moments a user presses it (issue 26): while the command
line's modules import, during batch's reference step, while assess draws its
figures. Exit 130, one line, no traceback, nothing half-written.

No race with a loaded machine: each process sends SIGINT to itself at a
fixed point of its own work (the import of a module, the first call of a
function), through a hook the runner installs before muscleopt starts.
"""
from __future__ import annotations

import csv
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import hostile_inputs as make
from test_hostile import state

REPO = Path(__file__).resolve().parents[1]
TIMEOUT = 120

# The console script as pip installs it, run with a hook: SIGINT to itself when the module
# HOOK_IMPORT is first imported, or when HOOK_MODULE.HOOK_FUNCTION is first called.
RUNNER = """
import importlib, importlib.abc, os, signal, sys
module_name, function_name = sys.argv.pop(1).split(":")
imported, call = os.environ.get("HOOK_IMPORT"), os.environ.get("HOOK_CALL")

class Interrupt(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == imported:
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None

if imported:
    sys.meta_path.insert(0, Interrupt())
if call:
    owner, attribute = call.split(":")
    module = importlib.import_module(owner)
    real = getattr(module, attribute)
    def interrupted(*args, **kwargs):
        setattr(module, attribute, real)
        os.kill(os.getpid(), signal.SIGINT)
        return real(*args, **kwargs)
    setattr(module, attribute, interrupted)
sys.argv[0] = "muscleopt"
getattr(importlib.import_module(module_name), function_name)()
"""


def console_script() -> str:
    """The [project.scripts] entry pip installs as the ``muscleopt`` command."""
    with open(REPO / "pyproject.toml", "rb") as stream:
        return tomllib.load(stream)["project"]["scripts"]["muscleopt"]


def interrupted(*args, cwd, on_import=None, on_call=None):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p))
    env.pop("HOOK_IMPORT", None)
    env.pop("HOOK_CALL", None)
    if on_import:
        env["HOOK_IMPORT"] = on_import
    if on_call:
        env["HOOK_CALL"] = on_call
    return subprocess.run([sys.executable, "-c", RUNNER, console_script(), *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT)


def test_ctrl_c_while_the_modules_import(tmp_path):
    """numpy, click and lxml: the first half second of every command."""
    for module in ("click", "numpy", "lxml.etree"):
        result = interrupted("inspect", make.LEG_REFERENCE, cwd=tmp_path, on_import=module)
        assert result.returncode == 130, (module, result.stderr)
        # (click ends the terminal's "^C" line first, with an empty one)
        assert result.stderr.strip() == "muscleopt: interrupted", (module, result.stderr)
        assert result.stdout == ""


def test_the_hook_runs_a_normal_command(tmp_path):
    """Without a hook the runner is the plain command (so the tests above test it)."""
    result = interrupted("inspect", make.LEG_REFERENCE, cwd=tmp_path)
    assert result.returncode == 0 and "13 muscles" in result.stdout, result.stderr


def test_ctrl_c_during_batchs_reference_step_writes_the_summary(tmp_path):
    out = tmp_path / "out"
    result = interrupted("batch", make.LEG_REFERENCE, make.LEG_TARGET, make.LEG_TARGET,
                         "--out-dir", out, "--no-cache", "--n-eval", "2", "--junit",
                         tmp_path / "junit.xml", cwd=tmp_path,
                         on_call="muscleopt.mapping.scale:sample_reference")
    assert result.returncode == 130, result.stderr
    assert "Traceback" not in result.stderr
    assert "muscleopt: interrupted" in result.stderr
    with open(out / "summary.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [row["status"] for row in rows] == ["not_run", "not_run"]
    assert [row["id"] for row in rows] == ["leg_target", "leg_target-2"]
    assert sorted(p.name for p in out.iterdir()) == ["summary.csv"]
    junit = (tmp_path / "junit.xml").read_text()
    assert 'skipped="2"' in junit and 'tests="2"' in junit


def test_ctrl_c_while_assess_draws_leaves_nothing(tmp_path):
    figures = tmp_path / "figs"
    before = state(tmp_path)
    result = interrupted("assess", make.LEG_REFERENCE, make.LEG_TARGET, "--n-error", "2",
                         "--plots", figures, "--report", tmp_path / "r.csv", cwd=tmp_path,
                         on_call="muscleopt.assess.plots:png_bytes")
    assert result.returncode == 130, result.stderr
    assert result.stderr.splitlines()[-1] == "muscleopt: interrupted", result.stderr
    assert "Traceback" not in result.stderr
    assert state(tmp_path) == before  # no figs/, no report
