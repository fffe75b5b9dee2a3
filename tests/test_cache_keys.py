"""The plan cache's key and checksum against ScaleSettings' own defaults
(issue 28): every setting alone, the muscles file, and an entry's arrays
read back with another dtype or shape, or under another key's name."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import SAMPLE_MODELS
from muscleopt.cohort import cache
from muscleopt.mapping.settings import ScaleSettings

REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
# One value other than the default for every ScaleSettings field.
OTHER = {"n_eval": 5, "min_increment": 0.1, "activation": 0.5, "muscles": ("a",),
         "coordinates": ("b",), "fiber_range": (0.5, 1.5), "sampling": "sobol",
         "max_poses": 1024}


def test_each_setting_alone_changes_the_key():
    assert set(OTHER) == set(ScaleSettings.names())
    default = ScaleSettings()
    base = cache.plan_key(REFERENCE, default)
    assert cache.plan_key(REFERENCE, ScaleSettings()) == base
    keys = {}
    for field, value in OTHER.items():
        assert getattr(default, field) != value
        keys[field] = cache.plan_key(REFERENCE, dataclasses.replace(default, **{field: value}))
        assert keys[field] != base, field
    assert len(set(keys.values())) == len(OTHER)


def test_the_muscles_file_and_its_content_are_in_the_key(tmp_path):
    settings = ScaleSettings()
    first, second = tmp_path / "a.xml", tmp_path / "b.xml"
    first.write_text("<muscles/>")
    second.write_text("<muscles> </muscles>")
    keys = [cache.plan_key(REFERENCE, settings),
            cache.plan_key(REFERENCE, settings, muscles_file=first),
            cache.plan_key(REFERENCE, settings, muscles_file=second)]
    assert len(set(keys)) == 3
    # The content, not the name: a copy of the first file keys as the first.
    copy = tmp_path / "c.xml"
    copy.write_bytes(first.read_bytes())
    assert cache.plan_key(REFERENCE, settings, muscles_file=copy) == keys[1]


def _rewritten(path, change):
    """The entry at ``path`` with its arrays changed by ``change`` and its
    stored document and checksum kept."""
    with np.load(path, allow_pickle=False) as stored:
        arrays = {name: stored[name] for name in stored.files}
    change(arrays)
    np.savez(path, **arrays)


@pytest.mark.parametrize("change", [
    lambda a: a.update(values=a["values"].reshape(2, 3)),  # the same bytes, another shape
    lambda a: a.update(values=a["values"].view(np.int64)),  # the same bytes, another dtype
], ids=["shape", "dtype"])
def test_the_checksum_covers_dtype_and_shape(tmp_path, change):
    path = tmp_path / "entry.npz"
    values = np.linspace(0.1, 0.6, 6)
    cache.write_entry(path, cache.entry_bytes("k", {"what": "test"}, {"values": values}))
    meta, arrays = cache.read_entry(path, "k")
    np.testing.assert_array_equal(arrays["values"], values)
    _rewritten(path, change)
    with pytest.raises(cache.CorruptEntry):
        cache.read_entry(path, "k")


def test_an_entry_under_another_keys_name_is_not_trusted(tmp_path):
    settings = ScaleSettings(n_eval=3)
    cache.cached_plan(REFERENCE, settings, cache_dir=tmp_path)
    other = dataclasses.replace(settings, activation=0.5)
    # The first plan's entry copied to where the other settings' entry would be.
    (entry,) = cache.cache_entries(tmp_path)
    target = cache.entry_path(tmp_path, cache.plan_key(REFERENCE, other))
    target.write_bytes(entry.read_bytes())
    with pytest.raises(cache.CorruptEntry, match="another key|checksum"):
        cache.read_entry(target, cache.plan_key(REFERENCE, other))
    warnings = []
    plan = cache.cached_plan(REFERENCE, other, cache_dir=tmp_path, warn=warnings.append)
    assert len(warnings) == 1 and "corrupt" in warnings[0]
    assert plan.settings.activation == 0.5
