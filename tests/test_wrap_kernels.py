"""The compiled wrap kernels (numba, muscleopt/paths/wrapping/_compiled.py) give
the numpy code's results bit for bit, and load only where they pay: a plain
`scale` of small models never imports numba, a big one does when it pays."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import shared_model
from muscleopt.paths.wrapping import _compiled, cylinder

numba = pytest.importorskip("numba", reason="numba is not installed: only the numpy path runs")

ROOT = Path(__file__).resolve().parents[1]
FIELDS = ("status", "r1", "r2", "length", "has_path")


def same_results(a, b) -> list[str]:
    """The fields of two WrapResults that differ in any bit (NaN equal to NaN)."""
    differ = [f for f in FIELDS if not np.array_equal(getattr(a, f), getattr(b, f),
                                                      equal_nan=f in ("r1", "r2", "length"))]
    signs = [f for f in ("r1", "r2", "length")
             if not np.array_equal(np.signbit(getattr(a, f)), np.signbit(getattr(b, f)))]
    return differ + signs


def cylinder_segments(seed: int, count: int = 4000, spread: float = 0.08):
    """Random segments around a cylinder of radius 0.03, with degenerate rows:
    parallel to the axis, zero and negative-zero coordinates, end points equal,
    an end point on the surface."""
    rng = np.random.default_rng(seed)
    p1 = rng.normal(size=(count, 3)) * spread
    p2 = rng.normal(size=(count, 3)) * spread
    p1[:200, :2] = p2[:200, :2]
    p1[200:400, 0] = 0.0
    p1[400:600, 1] = -0.0
    p2[600:800] = p1[600:800]
    p1[800:1000, :2] = [0.03, 0.0]
    return p1, p2


@pytest.mark.parametrize("quadrant", ["all", "x", "-x", "y", "-y", "z", "-z"])
@pytest.mark.parametrize("single_wrap", [True, False])
def test_the_compiled_cylinder_is_the_numpy_cylinder_bit_for_bit(monkeypatch, quadrant,
                                                                   single_wrap):
    wrapped = sliding = 0
    for seed, radius in ((1, 0.03), (2, 0.01)):
        p1, p2 = cylinder_segments(seed)
        monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
        theirs = cylinder.wrap_cylinder(p1, p2, radius, 0.2, quadrant, single_wrap)
        monkeypatch.setenv(_compiled.POLICY_VARIABLE, "compiled")
        ours = cylinder.wrap_cylinder(p1, p2, radius, 0.2, quadrant, single_wrap)
        assert same_results(theirs, ours) == [], (seed, radius)
        wrapped += int(ours.wrapped.sum())
        sliding += int((ours.has_path & (ours.length >= 2 * cylinder._SEGMENT)).sum())
    # The cases the comparison covers: wraps, and (several wraps) sliding.
    assert wrapped > 500 and sliding > 300
    assert set(np.unique(theirs.status)) >= {0, 1, 3}


def test_the_kernel_is_used_as_the_policy_says(monkeypatch):
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
    assert _compiled.kernel_module("_cylinder_kernel") is None
    assert not _compiled.load_compiled_kernels()
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "compiled")
    assert _compiled.kernel_module("_cylinder_kernel") is not None
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "auto")  # numba is imported by now
    assert _compiled.kernel_module("_cylinder_kernel") is not None


def test_rajagopal_lengths_are_the_same_with_the_compiled_kernels(monkeypatch):
    """Every muscle of a model full of cylinders (several wraps per path: the
    sliding), at random poses."""
    from muscleopt.io import read_osim
    from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
    from muscleopt.paths.length import musculotendon_lengths
    from muscleopt.paths.moment_arms import independent_coordinates

    model = read_osim(shared_model("opensim-models/Rajagopal2016.osim"))
    skeleton = build_skeleton(model)
    rng = np.random.default_rng(29)
    given = {c: rng.uniform(*model.coordinates[c].range, 300)
             for c in independent_coordinates(skeleton)}
    coordinates = coordinate_values(skeleton, given, 300)
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
    theirs = musculotendon_lengths(skeleton, coordinates)
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "compiled")
    ours = musculotendon_lengths(skeleton, coordinates)
    assert theirs.keys() == ours.keys()
    differ = [m for m in theirs if not np.array_equal(theirs[m], ours[m])]
    assert differ == []


def run_python(code: str, **env) -> str:
    return _run([sys.executable, "-c", code], env)


def run_script(script: Path, *arguments: str, **env) -> str:
    return _run([sys.executable, str(script), *arguments], env)


def _run(command: list[str], env) -> str:
    import os

    done = subprocess.run(command, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **env})
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_a_plain_scale_of_wrapped_models_imports_no_numba(tmp_path):
    """The sample models wrap over cylinders: the default policy keeps numpy
    (numba's start-up, ~0.5 s of CPU, would cost more than it saves)."""
    sample = ROOT / "sample_models"
    code = ("import sys\nfrom muscleopt.cli import console\n"
            f"sys.argv = ['muscleopt', '-q', 'scale', {str(sample / 'leg_reference.osim')!r}, "
            f"{str(sample / 'leg_target.osim')!r}, '-o', {str(tmp_path / 'out.osim')!r}]\n"
            "try:\n    console()\nexcept SystemExit as stop:\n    assert not stop.code, stop.code\n"
            "print('numba' in sys.modules)\n")
    assert run_python(code, MUSCLEOPT_WRAP_KERNELS="auto") == "False"


def test_loading_the_kernels_makes_auto_use_them():
    code = ("from muscleopt.paths.wrapping import _compiled, load_compiled_kernels\n"
            "before = _compiled.kernel_module('_cylinder_kernel') is None\n"
            "print(before, load_compiled_kernels(), "
            "_compiled.kernel_module('_cylinder_kernel') is not None)\n")
    assert run_python(code, MUSCLEOPT_WRAP_KERNELS="auto") == "True True True"


def test_a_job_loads_the_kernels_when_its_wraps_pay_their_start_up(tmp_path):
    """A scale whose predicted wrap savings exceed twice the start-up loads
    numba (here: the start-up made tiny); the parameters are the numpy
    code's, bit for bit; with the real start-up the sample models stay numpy."""
    sample = ROOT / "sample_models"
    code = ("import sys\nfrom muscleopt.paths.wrapping import _compiled\n"
            "from muscleopt.mapping.scale import scale\n"
            "if sys.argv[1] == 'tiny':\n"
            "    _compiled.START_UP_SECONDS = _compiled.FIRST_COMPILE_SECONDS = 1e-9\n"
            f"result = scale({str(sample / 'leg_reference.osim')!r}, "
            f"{str(sample / 'leg_target.osim')!r}, n_eval=4)\n"
            "values = [(m.muscle, m.optimal_fiber_length.hex(), m.tendon_slack_length.hex())\n"
            "          for m in result.optimized]\n"
            "print('numba' in sys.modules, values)\n")
    script = tmp_path / "job.py"
    script.write_text(code)
    runs = {how: run_script(script, how, MUSCLEOPT_WRAP_KERNELS=policy)
            for how, policy in (("tiny", "auto"), ("real", "auto"), ("numpy", "numpy"))}
    assert runs["tiny"].startswith("True [('")
    assert runs["real"].startswith("False [('") and runs["numpy"].startswith("False [('")
    assert runs["tiny"][4:] == runs["real"][5:] == runs["numpy"][5:]


def test_scale_and_assess_count_their_targets_and_map_onto_a_cached_plans(tmp_path):
    """`muscleopt scale` counts the target's wraps with the reference's (its
    plan through the cache's cached_plan, targets=1), and assess_models its
    models: with the start-up set between one and two models' savings, they
    load numba where a plan for no target does not; map_onto counts its
    target's wraps by itself (a plan from the cache counted none). The real
    start-up loads nothing here."""
    sample = ROOT / "sample_models"
    reference, target = sample / "leg_reference.osim", sample / "leg_target.osim"
    setup = ("import sys\nfrom muscleopt.paths.wrapping import _compiled\n"
             "from muscleopt.io import read_osim\n"
             "from muscleopt.mapping.scale import map_onto, plan_layout, plan_reference\n"
             "from muscleopt.mapping.settings import ScaleSettings\n"
             "from muscleopt.paths.length import compiled_wrap_savings\n"
             f"model = read_osim({str(reference)!r})\n"
             "layout = plan_layout(model, ScaleSettings(n_eval=4))\n"
             "saving = compiled_wrap_savings(model, {n: layout.designs[c].size\n"
             "                                       for c, names in layout.groups.items()\n"
             "                                       for n in names})\n"
             "assert saving > 0.0, saving\n"
             "_compiled._cached = lambda: True\n"
             "start_up = {'between': 0.75, 'quarter': 0.25, 'real': None}[sys.argv[1]]\n"
             "if start_up is not None:\n"
             "    _compiled.START_UP_SECONDS = start_up * saving\n")
    cli = setup + (
        "from muscleopt.cli import console\n"
        f"sys.argv = ['muscleopt', '-q', 'scale', {str(reference)!r}, {str(target)!r}, "
        f"'-o', {str(tmp_path / 'out.osim')!r}, '--force', '--n-eval', '4']\n"
        "try:\n    console()\nexcept SystemExit as stop:\n    assert not stop.code, stop.code\n"
        "print('numba' in sys.modules)\n")
    planning = setup + (f"plan_reference({str(reference)!r}, n_eval=4)\n"
                        "print('numba' in sys.modules)\n")
    mapping = setup + ("real = _compiled.START_UP_SECONDS\n"
                       "_compiled.START_UP_SECONDS = 1e9\n"
                       f"plan = plan_reference({str(reference)!r}, n_eval=4, targets=1)\n"
                       "planned = 'numba' in sys.modules\n"
                       "_compiled.START_UP_SECONDS = real\n"
                       f"map_onto(plan, {str(target)!r})\n"
                       "print(planned, 'numba' in sys.modules)\n")
    assessing = setup + ("from muscleopt.assess.metrics import assess_models\n"
                         f"assess_models({str(reference)!r}, [{str(target)!r}], n_error=4)\n"
                         "print('numba' in sys.modules)\n")
    runs = {}
    for name, code in (("cli", cli), ("planning", planning), ("mapping", mapping),
                       ("assessing", assessing)):
        (tmp_path / f"{name}.py").write_text(code)
        for how in ("between", "quarter", "real"):
            runs[name, how] = run_script(tmp_path / f"{name}.py", how,
                                         MUSCLEOPT_WRAP_KERNELS="auto")
    assert runs == {("cli", "between"): "True", ("cli", "quarter"): "True",
                    ("cli", "real"): "False",
                    ("planning", "between"): "False", ("planning", "quarter"): "True",
                    ("planning", "real"): "False",
                    ("mapping", "between"): "False False", ("mapping", "quarter"): "False True",
                    ("mapping", "real"): "False False",
                    ("assessing", "between"): "True", ("assessing", "quarter"): "True",
                    ("assessing", "real"): "False"}


def test_a_broken_numba_leaves_a_job_on_numpy(tmp_path):
    """A numba that fails to start (here: its import raises SystemError) costs
    a job that would load the kernels nothing but the try: it runs on numpy."""
    broken = tmp_path / "site" / "numba"
    broken.mkdir(parents=True)
    (broken / "__init__.py").write_text("raise SystemError('a broken numba')\n")
    sample = ROOT / "sample_models"
    code = ("import os, sys\nsys.path.insert(0, os.environ['BROKEN'])\n"
            "from muscleopt.paths.wrapping import _compiled\n"
            "_compiled.START_UP_SECONDS = _compiled.FIRST_COMPILE_SECONDS = 1e-9\n"
            "from muscleopt.mapping.scale import scale\n"
            f"result = scale({str(sample / 'leg_reference.osim')!r}, "
            f"{str(sample / 'leg_target.osim')!r}, n_eval=4)\n"
            "print(len(result.optimized) > 0, _compiled.kernel_module('_path_kernel'))\n")
    assert run_python(code, MUSCLEOPT_WRAP_KERNELS="auto",
                      BROKEN=str(tmp_path / "site")) == "True None"


def test_the_kernels_pay_at_twice_their_start_up_and_a_first_compile_too():
    code = ("import sys\nfrom muscleopt.paths.wrapping import _compiled as c\n"
            "c._cached = lambda: True\n"
            "warm = [c.kernels_would_pay(x * c.START_UP_SECONDS) for x in (1.9, 2.1)]\n"
            "c._cached = lambda: False\n"
            "cost = c.START_UP_SECONDS + c.FIRST_COMPILE_SECONDS\n"
            "cold = [c.kernels_would_pay(x * cost) for x in (1.9, 2.1)]\n"
            "print(warm, cold, 'numba' in sys.modules)\n")
    assert run_python(code, MUSCLEOPT_WRAP_KERNELS="auto") == "[False, True] [False, True] False"
    assert run_python(code, MUSCLEOPT_WRAP_KERNELS="numpy") == (
        "[False, False] [False, False] False")


def test_the_cache_is_predicted_warm_only_when_every_index_is_newer_than_its_sources(tmp_path):
    import os

    cache = tmp_path / "__pycache__"
    cache.mkdir()
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    for name in ("_cylinder_kernel", "_ellipsoid_kernel", "_sphere_kernel", "_path_kernel"):
        (tmp_path / f"{name}.py").write_text("")
        os.utime(tmp_path / f"{name}.py", (100.0, 100.0))
    indexes = {name: cache / f"{name}.entry-10.{tag}.nbi" for name in _compiled.KERNELS}
    for index in indexes.values():
        index.write_text("")
        os.utime(index, (200.0, 200.0))
    assert _compiled._cached(tmp_path)
    os.utime(tmp_path / "_sphere_kernel.py", (300.0, 300.0))  # compiled into the path kernel
    assert not _compiled._cached(tmp_path)
    os.utime(indexes["_path_kernel"], (400.0, 400.0))
    assert _compiled._cached(tmp_path)
    indexes["_ellipsoid_kernel"].unlink()
    assert not _compiled._cached(tmp_path)


def test_loading_the_kernels_leaves_scipy_linalg_out_and_numbas_dot_on_blas():
    """numba's BLAS probe would import scipy.linalg (0.2 s); after the load it
    is not in, numba's flag says BLAS, and a numba np.dot still computes
    numpy's dot (numba imports scipy.linalg for it then)."""
    code = ("import sys\nimport numpy as np\n"
            "from muscleopt.paths.wrapping import load_compiled_kernels\n"
            "loaded = load_compiled_kernels()\n"
            "import numba, numba.np.arraymath as arraymath\n"
            "state = ['scipy.linalg' in sys.modules, 'scipy.linalg.cython_blas' in sys.modules,\n"
            "         arraymath._HAVE_BLAS]\n"
            "dot = numba.njit(lambda a, b: np.dot(a, b))\n"
            "a, b = np.linspace(0.1, 2.0, 37), np.linspace(-1.0, 3.0, 37)\n"
            "print(loaded, state, dot(a, b) == np.dot(a, b), 'scipy.linalg' in sys.modules)\n")
    assert run_python(code, MUSCLEOPT_WRAP_KERNELS="auto") == "True [False, False, True] True True"


# -- the compiled path (_path_kernel.py) ----------------------------------------------

PATH_FIELDS = ("length", "wrapped", "r1", "r2", "wrap_length", "iterations", "sequence",
               "positions", "ground_positions")


def _cylinder(name, radius, quadrant, translation=(0.0, 0.0, 0.0)):
    from muscleopt.model.description import Source, Transform, WrapObject
    from muscleopt.paths.wrapping.cylinder import CylinderDimensions

    return WrapObject(name, "WrapCylinder", "ground",
                      Transform(np.eye(3), np.array(translation, float)), True, quadrant,
                      CylinderDimensions(radius, 0.2), Source("test"))


def _path_wrap(wrap_object, path_range=(-1, -1)):
    from muscleopt.model.description import PathWrap, Source

    return PathWrap(wrap_object.name, "hybrid", path_range, Source("test"))


def _rotations(rng, count, tilt):
    """Rotations (count, 3, 3) about random axes by up to ``tilt`` radians."""
    axis = rng.normal(size=(count, 3))
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    angle = rng.uniform(-tilt, tilt, count)
    k = np.zeros((count, 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
    k -= k.transpose(0, 2, 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _sphere(name, radius, quadrant, translation=(0.0, 0.0, 0.0)):
    from muscleopt.model.description import Source, Transform, WrapObject
    from muscleopt.paths.wrapping.sphere import SphereDimensions

    return WrapObject(name, "WrapSphere", "ground",
                      Transform(np.eye(3), np.array(translation, float)), True, quadrant,
                      SphereDimensions(radius), Source("test"))


_A = _cylinder("a", 0.015, "-x")
_B = _cylinder("b", 0.02, "all", (0.0, 0.01, 0.02))
_SMALL = _cylinder("small", 0.012, "+x")
_BIG = _cylinder("big", 0.05, "all", (0.03, 0.0, 0.0))
PATH_CASES = {
    "one": [(_A, _path_wrap(_A))],
    "one, range": [(_B, _path_wrap(_B, (2, 5)))],
    "two": [(_A, _path_wrap(_A)), (_B, _path_wrap(_B))],
    # The second often holds an end point (INSIDE_RADIUS): the first two swap.
    "swap": [(_SMALL, _path_wrap(_SMALL)), (_BIG, _path_wrap(_BIG))],
    # One object twice (no segment between its own points), and a range
    # (5, 6) often without an active point (the search ends for that pose).
    "three": [(_A, _path_wrap(_A, (1, 4))), (_B, _path_wrap(_B)), (_A, _path_wrap(_A, (5, 6)))],
}
_S = _sphere("s", 0.02, "all", (0.0, 0.01, 0.02))
_BIG_S = _sphere("big s", 0.05, "-y", (0.03, 0.0, 0.0))
PATH_CASES.update({
    "cylinder and sphere": [(_A, _path_wrap(_A)), (_S, _path_wrap(_S))],
    "sphere swap": [(_SMALL, _path_wrap(_SMALL)), (_BIG_S, _path_wrap(_BIG_S))],
})


@pytest.mark.parametrize("case", PATH_CASES)
@pytest.mark.parametrize("opensim_cache", [True, False])
def test_the_compiled_path_is_the_numpy_path_bit_for_bit(monkeypatch, case, opensim_cache):
    """Every field of compute_wrapped_path, with tilted frames per pose:
    passes, the swap, stale ground locations, ranges, inactive points."""
    from muscleopt.paths.wrapping.path import compute_wrapped_path

    rng = np.random.default_rng(29)
    P, K = 3000, 6
    side = np.where(np.arange(K) % 2, 1.0, -1.0)
    points = rng.uniform(-0.03, 0.03, (P, K, 3))
    points[..., 0] += side * 0.06
    points[..., 2] = np.linspace(-0.04, 0.04, K) + rng.uniform(-0.01, 0.01, (P, K))
    active = rng.uniform(size=(P, K)) > 0.2
    wraps = PATH_CASES[case]
    frames = [(_rotations(rng, P, 0.4), np.broadcast_to(w.placement.translation, (P, 3)))
              for w, _ in wraps]
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
    theirs = compute_wrapped_path(points, active, wraps, frames, opensim_cache)
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "compiled")
    ours = compute_wrapped_path(points, active, wraps, frames, opensim_cache)
    for field in PATH_FIELDS:
        a, b = getattr(theirs, field), getattr(ours, field)
        assert a.dtype == b.dtype and a.shape == b.shape, field
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), field
        if a.dtype.kind == "f":
            assert np.array_equal(np.signbit(a), np.signbit(b)), field
    # Not trivial: many poses wrap; with several wraps, several passes.
    assert theirs.wrapped.any(axis=1).mean() > 0.3
    if len(wraps) > 1:
        assert theirs.iterations.max() >= 3


def test_the_path_kernel_is_routed_only_with_compiled_surfaces(monkeypatch):
    from muscleopt.paths.wrapping import _path_kernel, path

    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "compiled")
    assert _path_kernel.surface_code(_A) == _path_kernel.CYLINDER
    assert {"WrapCylinder", "WrapSphere"} <= set(_path_kernel.COMPILED_SURFACES)
    points = np.zeros((2, 2, 3))
    points[:, 1] = 1.0
    frames = [(np.eye(3), np.zeros(3))]
    assert path._compiled_path(points, np.ones((2, 2), bool), PATH_CASES["one"], frames,
                               True) is not None
    monkeypatch.setitem(_path_kernel.COMPILED_SURFACES, "WrapCylinder", None)
    assert path._compiled_path(points, np.ones((2, 2), bool), PATH_CASES["one"], frames,
                               True) is None
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
    assert _compiled.kernel_module("_path_kernel") is None


def test_the_path_kernel_is_compiled_with_the_surface_kernels_here():
    """numba's cache sees only the kernel's own file: the fingerprint of the
    surface kernels compiled in must be today's."""
    from muscleopt.paths.wrapping import _path_kernel

    _path_kernel.warm_up()
    assert _path_kernel.built_with() == _path_kernel._FINGERPRINT


def test_the_compiled_path_takes_the_first_of_equal_changes(monkeypatch):
    """OpenSim keeps the first segment among equal path-length changes
    (strict <): the path A, B, A, B has two identical segments A->B, both a
    potential wrap (WRAPPED) of a +x cylinder with A, B on its -x side."""
    from muscleopt.paths.wrapping.path import compute_wrapped_path

    rng = np.random.default_rng(5)
    P = 500
    a = np.array([-0.05, -0.05, -0.03]) + rng.uniform(-0.01, 0.01, (P, 3))
    b = np.array([-0.05, 0.05, 0.03]) + rng.uniform(-0.01, 0.01, (P, 3))
    points = np.stack([a, b, a, b], axis=1)
    wrap = _cylinder("c", 0.02, "+x")
    wraps = [(wrap, _path_wrap(wrap))]
    frames = [(np.eye(3), np.zeros(3))]
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "numpy")
    theirs = compute_wrapped_path(points, np.ones((P, 4), bool), wraps, frames)
    monkeypatch.setenv(_compiled.POLICY_VARIABLE, "compiled")
    ours = compute_wrapped_path(points, np.ones((P, 4), bool), wraps, frames)
    assert np.array_equal(theirs.sequence, ours.sequence)
    assert np.array_equal(theirs.length, ours.length)
    # Many poses wrap the first A->B (the tangent points right after point 0).
    assert (theirs.sequence[:, 1] == 4).mean() > 0.3


@pytest.mark.parametrize("quadrant", ["all", "x", "-x", "y", "-y", "z", "-z"])
def test_the_compiled_sphere_is_the_numpy_sphere_bit_for_bit(quadrant):
    """_sphere_kernel.wrap_segment row by row against sphere.py, with lines
    through the centre (NaN points), zero and negative-zero coordinates, and
    equal end points."""
    from muscleopt.paths.wrapping import sphere
    from muscleopt.paths.wrapping._common import WrapResult, empty_result, parse_quadrant
    from muscleopt.paths.wrapping._sphere_kernel import wrap_segment

    axis, sign = parse_quadrant(quadrant)
    for seed in (1, 2):
        rng = np.random.default_rng(seed)
        p1, p2 = cylinder_segments(seed)
        p1[1000:1200] = -p2[1000:1200] * rng.uniform(0.5, 2.0, (200, 1))  # through the centre
        theirs = sphere.wrap_sphere(p1, p2, 0.03, quadrant)
        out = empty_result(p1.shape[0])
        for i in range(p1.shape[0]):
            status, r1, r2, length, has_path = wrap_segment(
                tuple(p1[i]), tuple(p2[i]), np.array([0.03]), axis, sign, 0, False)
            out["status"][i] = status
            if has_path:
                out["r1"][i], out["r2"][i], out["length"][i] = r1, r2, length
                out["has_path"][i] = True
        ours = WrapResult(**out)
        assert same_results(theirs, ours) == [], seed
        assert ours.wrapped.sum() > 300
    if sign:
        assert set(np.unique(theirs.status)) >= {0, 1, 2, 3}
