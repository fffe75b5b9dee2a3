"""Shared test fixtures: the real models in ../shared/models and OpenSim."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
# MUSCLEOPT_SHARED_MODELS points elsewhere (a missing folder hides them: every
# test that needs them skips, as on a machine without ../shared).
SHARED_MODELS = Path(os.environ.get("MUSCLEOPT_SHARED_MODELS", REPO.parent / "shared" / "models"))
SAMPLE_MODELS = REPO / "sample_models"


def _script(folder: str, name: str):
    """A script of the repository's ``folder`` (sample_models, tools), imported once."""
    import importlib.util
    import sys

    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, REPO / folder / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def sample_generator(name: str):
    """A script of sample_models/ (e.g. "make_sample_urdf"), imported once."""
    return _script("sample_models", name)


# Models one folder deeper, in the real-model comparisons where they work
# (double_pendulum has no muscles).
MORE_MODELS = ("more/opensim-models/ToyLandingModel.osim",
               "more/opensim-models/SoccerKickingModel.osim",
               "more/opensim-models/wrist.osim")


def shared_model_paths() -> list[Path]:
    if not SHARED_MODELS.is_dir():
        return []
    more = [SHARED_MODELS / name for name in MORE_MODELS]
    return sorted(SHARED_MODELS.glob("*/*.osim")) + [path for path in more if path.exists()]


def shared_model(relative: str) -> Path:
    path = SHARED_MODELS / relative
    if not path.exists():
        pytest.skip(f"{path} is not here (the real models live in ../shared/models)")
    return path


def require_shared() -> None:
    if not SHARED_MODELS.is_dir():
        pytest.skip("../shared/models is not here: the real-model tests need it")


def opensim_or_skip():
    try:
        import opensim
    except ImportError:
        pytest.skip("opensim is not installed (pip install -e '.[test]')")
    opensim.Logger.setLevelString("error")
    return opensim


# Parametrize over the shared models; one explicit skip when they are absent.
SHARED_PARAMS = [pytest.param(p, id=p.name) for p in shared_model_paths()] or [
    pytest.param(None, id="no-shared-models",
                 marks=pytest.mark.skip(reason="../shared/models is not here"))]


@pytest.fixture
def rng():
    return np.random.default_rng(20161)


def run_cli(capsys, *args):
    """The CLI called in-process: (exit code, stdout, stderr)."""
    from muscleopt.cli import entry

    code = entry([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(autouse=True)
def _private_plan_cache(tmp_path_factory, monkeypatch):
    """Each test its own cache of reference plans (never the user's)."""
    monkeypatch.setenv("MUSCLEOPT_CACHE_DIR", str(tmp_path_factory.mktemp("plan-cache")))


# MuJoCo and MyoSuite's models (the test extra installs mujoco and myo-sim).
def mujoco_or_skip():
    try:
        import mujoco
    except ImportError:
        pytest.skip("mujoco is not installed (pip install -e '.[test]')")
    return mujoco


def tool_script(name: str):
    """A script of tools/ (e.g. "scale_mjcf", the MJCF model generator), imported once."""
    return _script("tools", name)


def myosim_model(relative: str) -> Path:
    """A model file of the installed myo-sim package, e.g.
    "legacy/elbow/myoelbow_2dof6muscles.xml"; skips without mujoco or myo-sim."""
    mujoco_or_skip()
    try:
        models = tool_script("scale_mjcf").myosim_models_dir()
    except ImportError:
        pytest.skip("myo-sim is not installed (pip install -e '.[test]'): MyoSuite's models")
    path = models / relative
    if not path.exists():
        pytest.skip(f"{path} is not in the installed myo-sim")
    return path


@pytest.fixture(scope="session")
def myosuite_models(tmp_path_factory):
    """Top-level files for MyoSuite's MyoLeg (80 muscles) and MyoArm (63), written once:
    {"myolegs": Path, "myoarm": Path} (benchmarks/scale_mjcf.write_myosuite_top_level)."""
    myosim_model("leg/assets/myolegs_chain.xml")
    scale_mjcf = tool_script("scale_mjcf")
    folder = tmp_path_factory.mktemp("myosuite")
    return {name: scale_mjcf.write_myosuite_top_level(name, folder)
            for name in scale_mjcf.MYOSUITE_MODELS}


@pytest.fixture
def sampling_calls(monkeypatch):
    """Counts calls of the reference sampling (what the plan cache saves):
    the muscles of each call."""
    from muscleopt.mapping import scale as scale_module

    calls = []
    real = scale_module.sample_reference

    def counted(*args, **kwargs):
        calls.append(args[2])
        return real(*args, **kwargs)

    monkeypatch.setattr(scale_module, "sample_reference", counted)
    return calls
