"""Mutated models read cleanly or fail cleanly: a fixed-seed fuzz over the
sample models and the small shared ones (benchmarks/fuzz.py runs more).

Each mutation (deleted elements, emptied, swapped, NaN, huge or negative
values, duplicate names, wrong types) must give a model that reads, whose
``inspect`` description builds and whose unwrapped muscles have finite
lengths, or a ``UserError`` (the CLI's one-line exit 2); any other exception
is a bug."""
from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import REPO, SAMPLE_MODELS
from muscleopt.errors import UserError
from muscleopt.io import read_osim
from muscleopt.kinematics.skeleton import build_skeleton, coordinate_values
from muscleopt.paths.length import musculotendon_lengths

MUTATIONS = 700
SEED = 20161


def fuzz_module():
    name = "muscleopt_benchmarks_fuzz"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / "fuzz.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return sys.modules[name]


def test_mutated_models_read_or_fail_cleanly(tmp_path):
    fuzz = fuzz_module()
    outcomes, bugs = fuzz.run(MUTATIONS, SEED, "small", folder=tmp_path)
    print(f"{MUTATIONS} mutations: {outcomes['valid']} valid, {outcomes['user_error']} clean "
          f"user errors, {outcomes['bug']} bugs")
    assert not bugs, "\n".join(bugs[:20])
    # The mutations are not all harmless nor all fatal: both outcomes are exercised.
    assert outcomes["valid"] > MUTATIONS // 5 and outcomes["user_error"] > MUTATIONS // 5


def test_fuzz_cases_are_reproducible():
    fuzz = fuzz_module()
    import random
    source = fuzz.Source(SAMPLE_MODELS / "leg_reference.osim")
    first = fuzz.mutate(source, random.Random("1/2"))
    second = fuzz.mutate(source, random.Random("1/2"))
    from lxml import etree
    assert first[1] == second[1] and etree.tostring(first[0]) == etree.tostring(second[0])


TEMPLATE = (SAMPLE_MODELS / "leg_reference.osim").read_text()
LOCATION = "<location>-0.024 -0.054 -0.019</location>"  # semimem_r's insertion on the tibia
TEXT = st.text(alphabet=st.sampled_from(list("0123456789.-+eEnaifINF x,")), max_size=30)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=st.one_of(TEXT, st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4)
                       .map(lambda v: " ".join(repr(x) for x in v))))
def test_any_location_text_reads_or_fails_cleanly(tmp_path, value):
    assert TEMPLATE.count(LOCATION) == 1
    path = tmp_path / "model.osim"
    path.write_text(TEMPLATE.replace(LOCATION, f"<location>{value}</location>"))
    try:
        model = read_osim(path)
    except UserError as error:
        assert "\n" not in str(error) and str(path) in str(error)
        return
    skeleton = build_skeleton(model)
    coordinates = coordinate_values(skeleton, {"knee_angle_r": np.linspace(-2, 0.1, 5)}, 5)
    lengths = musculotendon_lengths(skeleton, coordinates, ["semimem_r"])["semimem_r"]
    assert np.all(np.isfinite(lengths))


@pytest.mark.parametrize("tag, values", [
    ("max_isometric_force", ["nan", "-1", "0", "1e400", "", "x", "1 2"]),
    ("optimal_fiber_length", ["nan", "-0.1", "0", "inf"]),
    ("tendon_slack_length", ["NaN", "-0.2", "0", "-inf"]),
    ("pennation_angle_at_optimal", ["nan", "-0.1", "1.5708", "7"]),
    ("max_contraction_velocity", ["nan", "-10", "0"]),
])
def test_bad_muscle_parameters_are_user_errors(tmp_path, tag, values):
    start = TEMPLATE.index('<Thelen2003Muscle name="semimem_r">')
    opening = TEMPLATE.index(f"<{tag}>", start)
    closing = TEMPLATE.index(f"</{tag}>", opening)
    for value in values:
        path = tmp_path / "model.osim"
        path.write_text(TEMPLATE[:opening] + f"<{tag}>{value}" + TEMPLATE[closing:])
        with pytest.raises(UserError) as caught:
            read_osim(path)
        line = TEMPLATE[:opening].count("\n") + 1
        assert f"{path}:{line}: <{tag}>" in str(caught.value) or \
            (value == "" and "missing" in str(caught.value)), (value, str(caught.value))
