"""The reference-plan cache: plain data that maps exactly like the computed
plan, reused across runs, recomputed when the reference or a setting changes
or an entry is corrupt."""
from __future__ import annotations

import json
import multiprocessing
import zipfile

import numpy as np
import pytest

from conftest import SAMPLE_MODELS, shared_model
from muscleopt.cohort import cache
from muscleopt.cli import entry
from muscleopt.mapping.scale import map_onto
from muscleopt.mapping.settings import ScaleSettings
from muscleopt.mapping.report import report_bytes

LEG_REFERENCE, LEG_TARGET = SAMPLE_MODELS / "leg_reference.osim", SAMPLE_MODELS / "leg_target.osim"
ARM_REFERENCE, ARM_TARGET = SAMPLE_MODELS / "arm_reference.urdf", SAMPLE_MODELS / "arm_target.urdf"
SETTINGS = ScaleSettings(n_eval=4)


def mapped(plan, target):
    result = map_onto(plan, target)
    return result.model_bytes(), report_bytes(result, "report.csv"), report_bytes(result, "r.json")


@pytest.mark.parametrize("reference, target, settings", [
    (LEG_REFERENCE, LEG_TARGET, SETTINGS),
    (LEG_REFERENCE, LEG_TARGET, ScaleSettings(n_eval=3, fiber_range=(0.5, 1.5), activation=0.7,
                                              muscles=("vas*", "soleus*", "glut*"))),
    (ARM_REFERENCE, ARM_TARGET, SETTINGS),
])
def test_a_loaded_plan_maps_byte_identically(reference, target, settings, tmp_path):
    computed = cache.cached_plan(reference, settings, cache_dir=tmp_path)
    loaded = cache.cached_plan(reference, settings, cache_dir=tmp_path)
    assert loaded.spans == computed.spans and loaded.groups == computed.groups
    assert loaded.muscles == computed.muscles
    for name, sample in computed.samples.items():
        other = loaded.samples[name]
        np.testing.assert_array_equal(other.musculotendon_length, sample.musculotendon_length)
        np.testing.assert_array_equal(other.used, sample.used)
        assert other.used.dtype == bool
        for field in ("normalized_fiber_length", "fiber_on_tendon", "normalized_tendon_length",
                      "tendon_length"):
            np.testing.assert_array_equal(getattr(other, field), getattr(sample, field))
        np.testing.assert_array_equal(other.design.poses(), sample.design.poses())
        assert (other.design.kind, other.design.size) == (sample.design.kind, sample.design.size)
    first, second = mapped(computed, target), mapped(loaded, target)
    assert first[:2] == second[:2]
    # The JSON report differs only by the run's seconds.
    strip = lambda data: {k: v for k, v in json.loads(data).items() if k != "seconds"}
    assert strip(first[2]) == strip(second[2])


def test_rajagopal_plan_round_trips(tmp_path):
    reference = shared_model("opensim-models/Rajagopal2016.osim")
    # Wrapped muscles of both legs, spanning one to four coordinates.
    settings = ScaleSettings(n_eval=3, muscles=("gaslat_*", "glmax1_*", "vasint_r", "psoas_l"))
    computed = cache.cached_plan(reference, settings, cache_dir=tmp_path)
    loaded = cache.cached_plan(reference, settings, cache_dir=tmp_path)
    assert mapped(computed, reference)[:2] == mapped(loaded, reference)[:2]


def test_the_second_run_reuses_the_plan(tmp_path, sampling_calls):
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path)
    assert sampling_calls
    before = len(sampling_calls)
    notes = []
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path, note=notes.append)
    assert len(sampling_calls) == before
    assert notes and notes[0].startswith("reference plan loaded from the cache")
    # Without a cache it is sampled again.
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=None)
    assert len(sampling_calls) == 2 * before


def test_scale_and_batch_share_the_cache(tmp_path, sampling_calls, capsys):
    folder = tmp_path / "cache"
    args = ["scale", LEG_REFERENCE, LEG_TARGET, "--n-eval", "3", "--cache", folder, "--force"]
    assert entry([str(a) for a in args + ["-o", tmp_path / "a.osim"]]) == 0
    sampled = len(sampling_calls)
    assert sampled and len(cache.cache_entries(folder)) == 1
    assert entry([str(a) for a in args + ["-o", tmp_path / "b.osim"]]) == 0
    assert entry([str(a) for a in ["batch", LEG_REFERENCE, LEG_TARGET, "--n-eval", "3", "--cache",
                                   folder, "--out-dir", tmp_path / "out", "--workers", "1"]]) == 0
    assert len(sampling_calls) == sampled
    assert (tmp_path / "a.osim").read_bytes() == (tmp_path / "b.osim").read_bytes() == (
        tmp_path / "out" / "leg_target_opt.osim").read_bytes()
    # --no-cache neither reads nor writes.
    assert entry([str(a) for a in args + ["-o", tmp_path / "c.osim", "--no-cache"]]) == 0
    assert len(sampling_calls) == 2 * sampled and len(cache.cache_entries(folder)) == 1
    capsys.readouterr()


def test_the_default_cache_is_the_users(monkeypatch, tmp_path, sampling_calls):
    monkeypatch.delenv("MUSCLEOPT_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.default_cache_dir() == tmp_path / "xdg" / "muscleopt"
    assert entry(["-q", "scale", str(LEG_REFERENCE), str(LEG_TARGET), "--n-eval", "3",
                  "-o", str(tmp_path / "a.osim")]) == 0
    assert len(cache.cache_entries(tmp_path / "xdg" / "muscleopt")) == 1


def test_a_changed_reference_or_setting_recomputes(tmp_path, sampling_calls):
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path)
    once = len(sampling_calls)
    edited = tmp_path / "reference.osim"
    edited.write_text(LEG_REFERENCE.read_text().replace("<optimal_fiber_length>0.",
                                                        "<optimal_fiber_length>0.0", 1))
    cache.cached_plan(edited, SETTINGS, cache_dir=tmp_path)
    assert len(sampling_calls) == 2 * once
    for changed in (ScaleSettings(n_eval=5), ScaleSettings(n_eval=4, activation=0.5),
                    ScaleSettings(n_eval=4, min_increment=0.2),
                    ScaleSettings(n_eval=4, muscles=("vas*",))):
        calls = len(sampling_calls)
        cache.cached_plan(LEG_REFERENCE, changed, cache_dir=tmp_path)
        assert len(sampling_calls) > calls, changed
    assert len(cache.cache_entries(tmp_path)) == 6
    # A copy of the same content under another name is the same entry.
    copy = tmp_path / "copy.osim"
    copy.write_bytes(LEG_REFERENCE.read_bytes())
    calls = len(sampling_calls)
    cache.cached_plan(copy, SETTINGS, cache_dir=tmp_path)
    assert len(sampling_calls) == calls


def test_the_key_covers_every_setting_and_the_version(monkeypatch):
    base = cache.plan_key(LEG_REFERENCE, SETTINGS)
    keys = {base}
    for field, value in [("n_eval", 5), ("min_increment", 0.1), ("activation", 0.5),
                         ("muscles", ("a",)), ("coordinates", ("b",)), ("fiber_range", (0.5, 1.5)),
                         ("sampling", "sobol"), ("max_poses", 1024)]:
        keys.add(cache.plan_key(LEG_REFERENCE, ScaleSettings(**{field: value})))
    assert len(keys) == 9 == len(ScaleSettings.names()) + 1
    monkeypatch.setattr(cache, "__version__", "9.9.9")
    assert cache.plan_key(LEG_REFERENCE, SETTINGS) != base


def _corrupt_truncated(path):
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])


def _corrupt_tampered(path):
    """Change one value and rewrite a valid npz, keeping the old checksum."""
    with np.load(path, allow_pickle=False) as stored:
        arrays = {name: stored[name] for name in stored.files}
    name = next(n for n in arrays if n.endswith("_musculotendon_length"))
    arrays[name] = arrays[name].copy()
    arrays[name][0] += 1e-3
    np.savez(path, **arrays)


def _corrupt_object_array(path):
    """An entry that would need pickle to load: never trusted."""
    with np.load(path, allow_pickle=False) as stored:
        arrays = {name: stored[name] for name in stored.files}
    name = next(n for n in arrays if n.endswith("_used"))
    arrays[name] = np.array([object()] * 3, dtype=object)
    np.savez(path, **arrays)


def _corrupt_garbage(path):
    path.write_bytes(b"PK\x03\x04" + b"\x00" * 100)


@pytest.mark.parametrize("corrupt", [_corrupt_truncated, _corrupt_tampered, _corrupt_object_array,
                                     _corrupt_garbage])
def test_a_corrupt_entry_is_recomputed_with_a_warning(tmp_path, sampling_calls, corrupt):
    computed = cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path)
    (path,) = cache.cache_entries(tmp_path)
    corrupt(path)
    once = len(sampling_calls)
    warnings = []
    plan = cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path, warn=warnings.append)
    assert len(sampling_calls) == 2 * once
    assert len(warnings) == 1 and "is corrupt" in warnings[0] and "recomputing" in warnings[0]
    assert mapped(plan, LEG_TARGET)[:2] == mapped(computed, LEG_TARGET)[:2]
    # The entry was rewritten: the next run loads it without a warning.
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path, warn=warnings.append)
    assert len(sampling_calls) == 2 * once and len(warnings) == 1


def test_a_corrupt_entry_warns_on_the_command_line(tmp_path, capsys):
    folder = tmp_path / "cache"
    args = ["scale", str(LEG_REFERENCE), str(LEG_TARGET), "--n-eval", "3", "--cache", str(folder),
            "-o", str(tmp_path / "a.osim"), "--force"]
    assert entry(args) == 0
    _corrupt_truncated(cache.cache_entries(folder)[0])
    capsys.readouterr()
    assert entry(args) == 0
    err = capsys.readouterr().err
    assert "warning: cache entry" in err and "is corrupt" in err


def test_entries_are_plain_data(tmp_path):
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=tmp_path)
    (path,) = cache.cache_entries(tmp_path)
    with zipfile.ZipFile(path) as archive:
        assert all(name.endswith(".npy") for name in archive.namelist())
    with np.load(path, allow_pickle=False) as stored:
        assert all(stored[name].dtype != object for name in stored.files)
        meta = json.loads(stored["__meta__"].tobytes())
    assert meta["reference"] == str(LEG_REFERENCE) and meta["settings"]["n_eval"] == 4
    assert "model" not in meta  # the description is read again, never stored


def test_an_unwritable_cache_warns_and_the_run_goes_on(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    code = entry(["scale", str(LEG_REFERENCE), str(LEG_TARGET), "--n-eval", "3", "--cache",
                  str(blocker / "cache"), "-o", str(tmp_path / "a.osim")])
    err = capsys.readouterr().err
    assert code == 0 and "warning: cannot store the reference plan in the cache" in err
    assert (tmp_path / "a.osim").exists()


def _write_same_entry(folder):
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=folder)


def test_concurrent_writers_leave_one_valid_entry(tmp_path):
    context = multiprocessing.get_context("fork")
    processes = [context.Process(target=_write_same_entry, args=(tmp_path,)) for _ in range(4)]
    for process in processes:
        process.start()
    for process in processes:
        process.join(60)
        assert process.exitcode == 0
    (path,) = cache.cache_entries(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no temporary left
    cache.read_entry(path, cache.plan_key(LEG_REFERENCE, SETTINGS))


def test_cache_info_and_clear(tmp_path, capsys):
    folder = tmp_path / "cache"
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=folder)
    cache.cached_plan(ARM_REFERENCE, SETTINGS, cache_dir=folder)
    capsys.readouterr()
    assert entry(["cache", "info", "--cache", str(folder), "--format", "json"]) == 0
    described = json.loads(capsys.readouterr().out)
    assert described["directory"] == str(folder) and len(described["entries"]) == 2
    assert {e["reference"] for e in described["entries"]} == {str(LEG_REFERENCE), str(ARM_REFERENCE)}
    assert described["bytes"] == sum(p.stat().st_size for p in folder.iterdir())
    _corrupt_truncated(cache.cache_entries(folder)[0])
    assert entry(["cache", "info", "--cache", str(folder)]) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"{folder}: 2 entries") and "corrupt" in text
    assert entry(["cache", "clear", "--cache", str(folder)]) == 0
    assert "removed 2 entries" in capsys.readouterr().err
    assert list(folder.iterdir()) == []


def _cli(capsys, *args):
    code = entry([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_clear_removes_only_cache_entries(tmp_path, capsys):
    """Beside two real entries: a file named plan-*.npz that is not an
    entry's name, a folder and a link with an entry's name, a stale
    temporary file. Only the entries and the temporary file go."""
    folder = tmp_path / "cache"
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=folder)
    cache.cached_plan(ARM_REFERENCE, SETTINGS, cache_dir=folder)
    entries = sorted(p.name for p in folder.iterdir())
    (folder / "plan-notes.npz").write_text("mine")
    (folder / "notes.txt").write_text("mine")
    (folder / f"plan-{'b' * 64}.npz").mkdir()
    (tmp_path / "precious").write_text("mine")
    (folder / f"plan-{'c' * 64}.npz").symlink_to(tmp_path / "precious")
    (folder / f".plan-{'d' * 64}.npz.x1y2.tmp").write_text("stale")
    assert [p.name for p in cache.cache_entries(folder)] == entries
    assert _cli(capsys, "cache", "clear", "--cache", folder) == (
        0, "", f"removed 2 entries from {folder}\n")
    assert sorted(p.name for p in folder.iterdir()) == sorted([
        "notes.txt", "plan-notes.npz", f"plan-{'b' * 64}.npz", f"plan-{'c' * 64}.npz"])
    assert (tmp_path / "precious").read_text() == "mine"


def test_clear_and_info_on_an_odd_folder_say_so_in_one_line(tmp_path, capsys, monkeypatch):
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    for command in ("clear", "info"):
        assert _cli(capsys, "cache", command, "--cache", a_file) == (
            2, "", f"muscleopt: error: {a_file}: not a cache folder (a file)\n")
    assert a_file.read_text() == "mine"
    # A folder that holds no entry is not a cache: nothing in it is touched.
    documents = tmp_path / "documents"
    (documents / "plan-x.npz").mkdir(parents=True)
    (documents / "notes.txt").write_text("mine")
    assert _cli(capsys, "cache", "clear", "--cache", documents) == (
        2, "", f"muscleopt: error: {documents}: not a muscleopt cache (no cache entries, "
               "2 other items); nothing removed\n")
    assert sorted(p.name for p in documents.iterdir()) == ["notes.txt", "plan-x.npz"]
    # Nothing there yet: nothing to remove, no error.
    assert _cli(capsys, "cache", "clear", "--cache", tmp_path / "new") == (
        0, "", f"removed 0 entries from {tmp_path / 'new'}\n")
    # A folder or an entry the user may not read or remove (root may anyway: simulated).
    folder = tmp_path / "cache"
    cache.cached_plan(LEG_REFERENCE, SETTINGS, cache_dir=folder)
    (path,) = cache.cache_entries(folder)

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    with monkeypatch.context() as patched:
        patched.setattr(cache.Path, "unlink", refused)
        assert _cli(capsys, "cache", "clear", "--cache", folder) == (
            2, "", f"muscleopt: error: {path}: cannot remove this cache file "
                   "(Permission denied)\n")
    with monkeypatch.context() as patched:
        patched.setattr(cache.os, "scandir", refused)
        for command in ("clear", "info"):
            assert _cli(capsys, "cache", command, "--cache", folder) == (
                2, "", f"muscleopt: error: {folder}: cannot read the cache folder "
                       "(Permission denied)\n")
    assert path.exists()
