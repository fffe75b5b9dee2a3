"""Hostile cache entries (issue 26) and what the plan cache's key and checksum
must cover (issue 28): an entry is used only when it is exactly what its
name claims; anything else is recomputed with one warning, read in bounded
time and memory."""
from __future__ import annotations

import io
import json
import os
import signal
import stat
import zipfile

import numpy as np
import pytest

from muscleopt.cohort import cache
from muscleopt.mapping.scale import map_onto
from muscleopt.mapping.settings import ScaleSettings
from muscleopt.mapping.report import report_bytes
from test_hostile import muscleopt

from conftest import SAMPLE_MODELS

LEG_REFERENCE, LEG_TARGET = SAMPLE_MODELS / "leg_reference.osim", SAMPLE_MODELS / "leg_target.osim"
ARM_REFERENCE = SAMPLE_MODELS / "arm_reference.urdf"
SETTINGS = ScaleSettings(n_eval=3)


def mapped(plan):
    result = map_onto(plan, LEG_TARGET)
    return result.model_bytes(), report_bytes(result, "report.csv")


def raw_entry(path, key, meta_bytes: bytes, arrays) -> None:
    """An entry with these bytes and a checksum recomputed over them: what a
    crafted entry looks like (the checksum holds no secret)."""
    checksum = cache._checksum(key, meta_bytes, arrays)
    buffer = io.BytesIO()
    np.savez(buffer, __meta__=np.frombuffer(meta_bytes, dtype=np.uint8),
             __checksum__=np.frombuffer(checksum.encode(), dtype=np.uint8), **arrays)
    path.write_bytes(buffer.getvalue())


def crafted(path, key, change) -> None:
    meta, arrays = cache.read_entry(path, key)
    arrays = {name: np.array(value) for name, value in arrays.items()}
    change(meta, arrays)
    if isinstance(meta, dict):
        meta["key"] = key
    raw_entry(path, key, json.dumps(meta).encode() if not isinstance(meta, bytes) else meta,
              arrays)


def _kind_pickle(meta, arrays):
    meta["groups"][0]["design"]["kind"] = "pickle"


def _grid_as_strings(meta, arrays):
    arrays["grid_values"] = arrays["grid_values"].astype(str)


def _nan_lengths(meta, arrays):
    arrays["samples_normalized_fiber_length"][:] = np.nan


def _nan_tendon_lengths(meta, arrays):
    arrays["samples_musculotendon_length"][:] = np.nan


def _one_muscle(meta, arrays):
    meta["muscles"] = meta["muscles"][:1]


def _one_sample(meta, arrays):
    meta["samples"] = meta["samples"][:1]


def _bad_slices(meta, arrays):
    meta["samples"][0]["poses"] = [5, 2]


def _huge_slice(meta, arrays):
    meta["samples"][0]["poses"] = [0, 7 * 2 ** 50]


def _empty_list(meta, arrays):
    meta.clear()
    meta["__list__"] = True


def _float32(meta, arrays):
    arrays["samples_tendon_length"] = arrays["samples_tendon_length"].astype(np.float32)


def _used_everywhere(meta, arrays):
    arrays["samples_used"][:] = True
    arrays["samples_normalized_fiber_length"][:] = 0.01  # below every muscle's minimum


def _not_converged_negative(meta, arrays):
    meta["samples"][0]["not_converged"] = -1


def _grid_shifted(meta, arrays):
    arrays["grid_values"] = arrays["grid_values"] + 1e-9


@pytest.mark.parametrize("change", [_kind_pickle, _grid_as_strings, _nan_lengths,
                                    _nan_tendon_lengths, _one_muscle,
                                    _one_sample, _bad_slices, _huge_slice, _empty_list,
                                    _float32, _used_everywhere, _not_converged_negative,
                                    _grid_shifted])
def test_a_crafted_entry_with_a_valid_checksum_is_recomputed(tmp_path, sampling_calls, change):
    computed = cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path)
    key = cache.plan_key(LEG_REFERENCE, SETTINGS)
    path = cache.entry_path(tmp_path, key)
    if change is _empty_list:
        meta, arrays = cache.read_entry(path, key)
        raw_entry(path, key, b"[]", arrays)
    else:
        crafted(path, key, change)
    once = len(sampling_calls)
    warnings = []
    plan = cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path, warn=warnings.append)
    assert len(warnings) == 1 and "is corrupt" in warnings[0], warnings
    assert len(sampling_calls) == 2 * once
    assert mapped(plan) == mapped(computed)


def test_an_untouched_entry_passes_the_checks(tmp_path, sampling_calls):
    """The checks refuse nothing muscleopt writes (no warning, no sampling),
    for grid and Sobol designs, a fiber range and a URDF reference."""
    for reference, settings in ((LEG_REFERENCE, SETTINGS),
                                (LEG_REFERENCE, ScaleSettings(n_eval=3, sampling="sobol",
                                                              max_poses=64,
                                                              fiber_range=(0.6, 1.4))),
                                (ARM_REFERENCE, SETTINGS)):
        cache.cached_plan(reference, settings, cache_dir=tmp_path)
        calls, warnings = len(sampling_calls), []
        cache.cached_plan(reference, settings, cache_dir=tmp_path, warn=warnings.append)
        assert warnings == [] and len(sampling_calls) == calls


def test_deeply_nested_document(tmp_path, sampling_calls):
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path)
    key = cache.plan_key(LEG_REFERENCE, SETTINGS)
    path = cache.entry_path(tmp_path, key)
    _, arrays = cache.read_entry(path, key)
    raw_entry(path, key, b"[" * 200_000 + b"]" * 200_000, arrays)
    with pytest.raises(cache.CorruptEntry, match="unreadable document"):
        cache.read_entry(path, key)
    nested = {"key": key, "x": json.loads("[" * 11 + "]" * 11)}
    raw_entry(path, key, json.dumps(nested).encode(), arrays)
    with pytest.raises(cache.CorruptEntry, match="not a plan's"):
        cache.read_entry(path, key)


def test_an_entry_under_another_keys_name_is_not_trusted(tmp_path, sampling_calls):
    """A valid entry of other settings, copied to this key's name: its
    checksum covers the key it was made for."""
    other = ScaleSettings(n_eval=4)
    cache.cached_plan(LEG_REFERENCE, other, cache_dir=tmp_path)
    source = cache.entry_path(tmp_path, cache.plan_key(LEG_REFERENCE, other))
    key = cache.plan_key(LEG_REFERENCE, SETTINGS)
    cache.entry_path(tmp_path, key).write_bytes(source.read_bytes())
    with pytest.raises(cache.CorruptEntry, match="checksum mismatch"):
        cache.read_entry(cache.entry_path(tmp_path, key), key)
    # Even with its checksum recomputed for this key, the layout gives it away.
    meta, arrays = cache.read_entry(source, cache.plan_key(LEG_REFERENCE, other))
    meta["key"] = key
    raw_entry(cache.entry_path(tmp_path, key), key, json.dumps(meta).encode(), arrays)
    warnings = []
    plan = cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path, warn=warnings.append)
    assert len(warnings) == 1 and "are not those of the reference" in warnings[0]
    assert plan.designs[next(iter(plan.designs))].values[0].size == 3


def test_the_checksum_covers_dtype_shape_names_and_key():
    values = np.arange(8, dtype=np.float64)
    base = cache._checksum("k", b"{}", {"a": values})
    assert cache._checksum("k", b"{}", {"a": values.view(np.int64)}) != base
    assert cache._checksum("k", b"{}", {"a": values.view(np.uint8)}) != base
    assert cache._checksum("k", b"{}", {"a": values.reshape(2, 4)}) != base
    assert cache._checksum("k", b"{}", {"b": values}) != base
    assert cache._checksum("other", b"{}", {"a": values}) != base
    assert cache._checksum("k", b"{ }", {"a": values}) != base
    assert cache._checksum("k", b"{}", {"a": values.copy()}) == base


# Another valid value of every ScaleSettings field.
OTHER_VALUES = {"n_eval": 5, "min_increment": 0.1, "activation": 0.5, "muscles": ("a",),
                "coordinates": ("b",), "fiber_range": (0.5, 1.5), "sampling": "sobol",
                "max_poses": 1024}


def test_the_key_covers_each_setting_against_the_defaults():
    assert set(OTHER_VALUES) == set(ScaleSettings.names())
    defaults = ScaleSettings()
    base = cache.plan_key(LEG_REFERENCE, defaults)
    for field in ScaleSettings.names():
        changed = ScaleSettings(**{field: OTHER_VALUES[field]})
        assert getattr(changed, field) != getattr(defaults, field)
        assert cache.plan_key(LEG_REFERENCE, changed) != base, field
    assert cache.plan_key(LEG_REFERENCE, ScaleSettings()) == base


def test_the_key_covers_the_muscles_file_and_includes(tmp_path):
    first, second = tmp_path / "a.xml", tmp_path / "b.xml"
    first.write_text("<muscles/>")
    second.write_text("<muscles />")
    keys = {cache.plan_key(ARM_REFERENCE, SETTINGS),
            cache.plan_key(ARM_REFERENCE, SETTINGS, first),
            cache.plan_key(ARM_REFERENCE, SETTINGS, second)}
    assert len(keys) == 3
    copy = tmp_path / "copy.xml"
    copy.write_bytes(first.read_bytes())
    assert cache.plan_key(ARM_REFERENCE, SETTINGS, copy) in keys


@pytest.mark.parametrize("umask, mode", [(0o002, 0o664), (0o022, 0o644), (0o077, 0o600)])
def test_entries_get_their_mode_from_the_umask(tmp_path, umask, mode):
    previous = os.umask(umask)
    try:
        cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path)
    finally:
        os.umask(previous)
    (path,) = cache.cache_entries(tmp_path)
    assert stat.S_IMODE(os.stat(path).st_mode) == mode


def _compressed_bomb(path, inflated: int) -> None:
    """An entry-named zip whose one deflated member inflates to ``inflated`` bytes."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (inflated // 8,)})
    zeros = bytes(1 << 24)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        with archive.open("samples_used.npy", "w", force_zip64=True) as member:
            member.write(header.getvalue())
            for _ in range(inflated // len(zeros)):
                member.write(zeros)


def test_a_zip_bomb_is_not_inflated(tmp_path):
    """A 1 GiB deflated member (5 MB on disk): refused from its header,
    within the harness's memory limit, by cache info and by scale."""
    folder = tmp_path / "cache"
    folder.mkdir()
    key = cache.plan_key(LEG_REFERENCE, ScaleSettings(n_eval=2))
    bomb = cache.entry_path(folder, key)
    _compressed_bomb(bomb, 1024 ** 3)
    assert bomb.stat().st_size < 8 * 1024 ** 2
    with pytest.raises(cache.CorruptEntry, match="compressed"):
        cache.read_entry(bomb, key)
    rss = tmp_path / "rss"
    result = muscleopt("cache", "info", "--cache", folder, "--format", "json", cwd=tmp_path,
                       timeout=60, rss=rss)
    assert result.returncode == 0, result.stderr
    (row,) = json.loads(result.stdout)["entries"]
    assert "compressed" in row["corrupt"]
    assert int(rss.read_text()) < 700 * 1024  # KiB: inflating would pass 1.1 GiB
    result = muscleopt("scale", LEG_REFERENCE, LEG_TARGET, "--n-eval", "2", "--cache", folder,
                       "-o", tmp_path / "o.osim", "-q", cwd=tmp_path, timeout=60, rss=rss)
    assert result.returncode == 0, result.stderr
    assert result.stderr.count("\n") == 1 and "is corrupt" in result.stderr
    assert int(rss.read_text()) < 700 * 1024


def test_a_header_claiming_petabytes(tmp_path):
    key = cache.plan_key(LEG_REFERENCE, SETTINGS)
    path = cache.entry_path(tmp_path, key)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (7 * 2 ** 47,)})  # 7 PiB
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("samples_used.npy", header.getvalue() + bytes(64))
    with pytest.raises(cache.CorruptEntry, match="64 bytes for"):
        cache.read_entry(path, key)


@pytest.mark.parametrize("header", [
    {"descr": "|O", "fortran_order": False, "shape": (3,)},
    {"descr": "<f8", "fortran_order": False, "shape": (2, 2)},
    {"descr": ">f8", "fortran_order": False, "shape": (4,)},
])
def test_arrays_of_another_kind_are_refused_before_reading(tmp_path, header):
    path = tmp_path / "entry.npz"
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, header)
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("grid_values.npy", buffer.getvalue() + bytes(32))
    with pytest.raises(cache.CorruptEntry, match="array of shape"):
        cache.read_entry(path, "k")


def _no_hang(signum, frame):
    raise TimeoutError("read_entry blocked on a FIFO")


def test_a_fifo_at_an_entry_name(tmp_path):
    """Refused without blocking: scale computes with one warning and leaves the
    FIFO alone; cache info lists no entry."""
    folder = tmp_path / "cache"
    folder.mkdir()
    key = cache.plan_key(LEG_REFERENCE, ScaleSettings(n_eval=2))
    fifo = cache.entry_path(folder, key)
    os.mkfifo(fifo)
    previous = signal.signal(signal.SIGALRM, _no_hang)
    signal.alarm(60)  # a reader that opened the FIFO blocking would wait forever
    try:
        with pytest.raises(cache.CorruptEntry, match="FIFO"):
            cache.read_entry(fifo, key)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    result = muscleopt("scale", LEG_REFERENCE, LEG_TARGET, "--n-eval", "2", "--cache", folder,
                       "-o", tmp_path / "o.osim", "-q", cwd=tmp_path, timeout=60)
    assert result.returncode == 0, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and "is a FIFO, not a regular file" in lines[0], lines
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    result = muscleopt("cache", "info", "--cache", folder, cwd=tmp_path, timeout=60)
    assert result.returncode == 0 and "0 entries" in result.stdout, result.stderr
