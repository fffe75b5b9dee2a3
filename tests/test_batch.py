"""`muscleopt batch`: a cohort of scaled copies of the sample leg (plus broken
targets) gives, per target, exactly what `muscleopt scale` writes; failures
stay with their target; summary.csv, the JUnit file and the exit status say
which and why; a Dask LocalCluster gives the same files."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from xml.etree import ElementTree

import pandas as pd
import pytest

from conftest import REPO, SAMPLE_MODELS, sample_generator
from muscleopt.cli import entry

REFERENCE = SAMPLE_MODELS / "leg_reference.osim"
N_EVAL = "3"
# Non-uniform per segment and axis, as OpenSim's Scale tool scales; "tall" changes most.
COHORT = {
    "short": {"pelvis": (0.97, 0.95, 1.0), "femur_r": (0.94, 0.92, 0.96),
              "tibia_r": (0.95, 0.93, 0.97), "foot_r": (0.96, 0.95, 0.98)},
    "medium": {"pelvis": (1.02, 1.0, 1.03), "femur_r": (1.03, 1.05, 1.02),
               "tibia_r": (1.0, 1.04, 0.99), "foot_r": (1.02, 1.0, 1.01)},
    "tall": {"pelvis": (1.1, 1.12, 1.08), "femur_r": (1.15, 1.25, 1.1),
             "tibia_r": (1.12, 1.22, 1.1), "foot_r": (1.1, 1.12, 1.08)},
}


def run(capsys, *args):
    code = entry([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def write_cohort(folder, names=COHORT):
    folder.mkdir(parents=True, exist_ok=True)
    generator = sample_generator("make_sample_models")
    paths = []
    for name in names:
        path = folder / f"{name}.osim"
        path.write_text(generator.model_text(name, COHORT[name]))
        paths.append(path)
    return paths


def write_broken(folder):
    """A target that is not XML and one whose model has no muscles."""
    broken = folder / "broken.osim"
    broken.write_text((SAMPLE_MODELS / "leg_target.osim").read_text()[:5000])
    text = sample_generator("make_sample_models").model_text("bare", COHORT["medium"])
    bare = folder / "bare.osim"
    bare.write_text(re.sub(r'<ForceSet name="forceset">.*</ForceSet>',
                           '<ForceSet name="forceset"><objects /><groups /></ForceSet>',
                           text, flags=re.S))
    return broken, bare


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cohort")
    return write_cohort(folder), write_broken(folder)


@pytest.fixture(scope="module")
def scaled_one_by_one(cohort, tmp_path_factory):
    """What `muscleopt scale` writes for each good target."""
    folder = tmp_path_factory.mktemp("scale")
    expected = {}
    for target in cohort[0]:
        output, report = folder / f"{target.stem}.osim", folder / f"{target.stem}.csv"
        assert entry(["-q", "scale", str(REFERENCE), str(target), "-o", str(output), "--report",
                      str(report), "--n-eval", N_EVAL, "--no-cache"]) == 0
        expected[target.stem] = (output.read_bytes(), report.read_bytes())
    return expected


def junit_cases(path):
    suite = ElementTree.parse(path).getroot()
    assert suite.tag == "testsuite"
    return suite, {case.get("name"): case for case in suite.findall("testcase")}


def test_cohort_equals_scale_and_a_broken_target_fails_alone(cohort, scaled_one_by_one,
                                                             tmp_path, capsys):
    good, (broken, bare) = cohort
    missing = tmp_path / "missing.osim"
    out, junit = tmp_path / "out", tmp_path / "junit.xml"
    code, stdout, err = run(capsys, "batch", REFERENCE, *good, broken, bare, missing,
                            "--out-dir", out, "--n-eval", N_EVAL, "--workers", "2",
                            "--junit", junit)
    assert code == 1, err
    for target in good:
        model, report = scaled_one_by_one[target.stem]
        assert (out / f"{target.stem}_opt.osim").read_bytes() == model
        assert (out / f"{target.stem}_report.csv").read_bytes() == report
    # Nothing at all for the failed ones, and no temporary files.
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["summary.csv"] + [f"{t.stem}_{kind}" for t in good for kind in ("opt.osim", "report.csv")])
    summary = pd.read_csv(out / "summary.csv", keep_default_na=False).set_index("id")
    assert list(summary.index) == ["short", "medium", "tall", "broken", "bare", "missing"]
    assert list(summary.status) == ["ok"] * 3 + ["failed"] * 3
    assert "not well-formed XML" in summary.message["broken"] and "broken.osim" in summary.message["broken"]
    assert "has no muscles" in summary.message["bare"]
    assert "no such file" in summary.message["missing"]
    assert summary.output["broken"] == "" and summary.output["short"] == str(out / "short_opt.osim")
    assert (summary.loc[["short", "medium", "tall"], "muscles_optimized"].astype(int) == 13).all()
    # The summary's numbers are those of the report.
    report = pd.read_csv(out / "tall_report.csv")
    assert float(summary.worst_rmse_mm["tall"]) == pytest.approx(report.rmse_mm.max(), rel=1e-12)
    assert float(summary.max_abs_change_percent_tendon_slack_length["tall"]) == pytest.approx(
        report.tendon_slack_length_change_percent.abs().max(), rel=1e-12)
    suite, cases = junit_cases(junit)
    assert (suite.get("tests"), suite.get("errors"), suite.get("failures")) == ("6", "3", "0")
    assert cases["short"].find("error") is None and cases["short"].find("failure") is None
    assert "not well-formed XML" in cases["broken"].find("error").get("message")
    assert "has no muscles" in cases["bare"].find("error").text
    assert re.search(r"broken\s+failed\s+.*broken\.osim", stdout)


def test_a_target_over_a_gate_is_gate_and_the_others_ok(cohort, tmp_path, capsys):
    good, _ = cohort
    out, junit = tmp_path / "out", tmp_path / "junit.xml"
    code, _, err = run(capsys, "batch", REFERENCE, *good, "--out-dir", out, "--n-eval", N_EVAL,
                       "--workers", "1", "--junit", junit, "--max-change-percent", "20")
    assert code == 1, err
    summary = pd.read_csv(out / "summary.csv", keep_default_na=False).set_index("id")
    assert dict(summary.status) == {"short": "ok", "medium": "ok", "tall": "gate"}
    changes = summary[["max_abs_change_percent_optimal_fiber_length",
                       "max_abs_change_percent_tendon_slack_length"]].astype(float)
    assert changes.loc["tall"].max() > 20 and changes.loc[["short", "medium"]].max().max() < 20
    # The message names the muscle that changes most (as the report shows it).
    match = re.fullmatch(r"(\w+): \|change of l_([os])\| ([\d.]+) % > 20 %(; .*)?",
                         summary.message["tall"])
    assert match, summary.message["tall"]
    report = pd.read_csv(out / "tall_report.csv").set_index("muscle")
    column = {"o": "optimal_fiber_length", "s": "tendon_slack_length"}[match.group(2)]
    changes_tall = report[f"{column}_change_percent"].abs()
    assert match.group(1) == changes_tall.idxmax()
    # Over a gate still writes its files: they are valid results, only not accepted.
    assert (out / "tall_opt.osim").exists()
    suite, cases = junit_cases(junit)
    assert (suite.get("errors"), suite.get("failures")) == ("0", "1")
    assert cases["tall"].find("failure").get("message") == summary.message["tall"]
    assert cases["medium"].find("failure") is None
    # Within every gate: exit 0.
    code, stdout, err = run(capsys, "batch", REFERENCE, *good, "--out-dir", out, "--n-eval",
                            N_EVAL, "--workers", "1", "--max-change-percent", "1000",
                            "--max-rmse-mm", "100", "--fail-on-fallback", "--fail-on-skip",
                            "--force", "--format", "json")
    assert code == 0, err
    document = json.loads(stdout, parse_constant=pytest.fail)  # strict JSON: no NaN
    assert document["counts"] == {"ok": 3, "gate": 0, "failed": 0, "not_run": 0}
    assert [row["status"] for row in document["targets"]] == ["ok"] * 3
    assert document["targets"][2]["muscles_optimized"] == 13 and document["targets"][2]["message"] is None
    # A tight rmse gate catches every target.
    code, _, err = run(capsys, "batch", REFERENCE, *good, "--out-dir", out, "--n-eval", N_EVAL,
                       "--workers", "1", "--max-rmse-mm", "0.001", "--force")
    assert code == 1
    assert set(pd.read_csv(out / "summary.csv").status) == {"gate"}


def test_manifest_ids_outputs_and_unknown_columns(cohort, tmp_path, capsys):
    good, _ = cohort
    (tmp_path / "models").mkdir()
    for target in good:
        (tmp_path / "models" / target.name).write_bytes(target.read_bytes())
    manifest = tmp_path / "cohort.csv"
    manifest.write_text("target,id,output,height,mass,notes\n"
                        "models/short.osim,S01,,1.62,58,first\n"
                        "models/medium.osim,,custom/medium_model.osim,,,\n"
                        "models/tall.osim,,,1.91,,\n")
    (tmp_path / "custom").mkdir()
    out = tmp_path / "out"
    code, _, err = run(capsys, "batch", REFERENCE, "--manifest", manifest, "--out-dir", out,
                       "--n-eval", N_EVAL, "--workers", "1")
    assert code == 0, err
    assert "ignoring unknown columns notes" in err
    assert (out / "S01_opt.osim").exists() and (out / "S01_report.csv").exists()
    assert (tmp_path / "custom" / "medium_model.osim").exists() and (out / "medium_report.csv").exists()
    summary = pd.read_csv(out / "summary.csv").set_index("id")
    assert list(summary.index) == ["S01", "medium", "tall"]
    assert summary.target["S01"] == str(tmp_path / "models" / "short.osim")
    from muscleopt.cohort.batch import jobs_from_manifest
    jobs = jobs_from_manifest(manifest, str(out))
    assert (jobs[0].height, jobs[0].mass, jobs[2].height, jobs[2].mass) == (1.62, 58.0, 1.91, None)


@pytest.mark.parametrize("content, expected", [
    ("", "empty"),
    ("model\nshort.osim\n", ":1: no 'target' column"),
    ("target,id\na.osim,x\nb.osim,x\n", ":3: id 'x' is already used on line 2"),
    ("target,height\na.osim,tall\n", ":2: height must be a positive number"),
    ("target,id\na.osim,../x\n", ":2: id '../x' cannot be part of a file name"),
    ("target\n", "no targets"),
    ("target,output\na.osim,a_opt.csv\n", ":2: output a_opt.csv is the optimized model, written "
                                          "in the format of a.osim; give a name ending in .osim"),
])
def test_bad_manifest_is_a_usage_error(tmp_path, capsys, content, expected):
    manifest = tmp_path / "cohort.csv"
    manifest.write_text(content)
    code, _, err = run(capsys, "batch", REFERENCE, "--manifest", manifest, "--out-dir",
                       tmp_path / "out")
    assert code == 2
    assert err.startswith(f"muscleopt: error: {manifest}") and expected in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("rows, expected", [
    ("a.osim,same.osim\nb.osim,same.osim\n", "{manifest}:3: output {folder}/same.osim is also "
                                            "the output of line 2"),
    # One file on macOS and Windows: the second target would replace the first's.
    ("a.osim,A.osim\nb.osim,a.osim\n", "{manifest}:3: output {folder}/a.osim and the output "
                                       "{folder}/A.osim of line 2 differ only in case (one file "
                                       "on macOS and Windows)"),
    ("a.osim,Out/B_OPT.osim\nb.osim,\n", "{manifest}:3: output {out}/b_opt.osim and the output "
                                         "{folder}/Out/B_OPT.osim of line 2 differ only in case "
                                         "(one file on macOS and Windows)"),
])
def test_two_targets_writing_one_file_is_a_usage_error(tmp_path, capsys, rows, expected):
    manifest = tmp_path / "cohort.csv"
    manifest.write_text("target,output\n" + rows)
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "batch", REFERENCE, "--manifest", manifest, "--out-dir", out)
    said = expected.format(manifest=manifest, folder=tmp_path, out=out)
    assert (code, stdout, err) == (2, "", f"muscleopt: error: {said}\n")
    assert not out.exists()


def test_outputs_that_differ_only_in_case_are_refused(cohort, tmp_path, capsys):
    """--junit out/SUMMARY.csv would be summary.csv on macOS and Windows."""
    out = tmp_path / "out"
    code, _, err = run(capsys, "batch", REFERENCE, *cohort[0], "--out-dir", out,
                       "--junit", out / "SUMMARY.csv")
    assert (code, err) == (2, f"muscleopt: error: {out / 'SUMMARY.csv'} and {out / 'summary.csv'} "
                              "differ only in case (one file on macOS and Windows): two outputs "
                              "would write it\n")


def test_usage_errors(cohort, tmp_path, capsys):
    good, _ = cohort
    out = tmp_path / "out"
    for args, expected in [
        ((tmp_path / "nothing.osim", *good), "nothing.osim"),  # a bad reference
        ((REFERENCE,), "no targets"),
        ((REFERENCE, tmp_path / "*.none"), "matches no file"),
        ((REFERENCE, *good, "--workers", "0"), "--workers must be at least 1"),
        ((REFERENCE, *good, "--n-eval", "1"), "--n-eval must be an integer of at least 2"),
        ((REFERENCE, *good, "--max-rmse-mm", "nan"), "--max-rmse-mm must be"),
    ]:
        code, _, err = run(capsys, "batch", *args, "--out-dir", out)
        assert code == 2, (args, err)
        assert expected in err and len(err.strip().splitlines()) == 1, err
    # Existing outputs are refused before any work, unless --force.
    out.mkdir()
    (out / "summary.csv").write_text("precious")
    code, _, err = run(capsys, "batch", REFERENCE, *good, "--out-dir", out)
    assert code == 2 and "exists (use --force" in err
    assert (out / "summary.csv").read_text() == "precious"


def test_globs_are_expanded_and_ids_made_unique(cohort, tmp_path, capsys):
    good, _ = cohort
    other = tmp_path / "other"
    other.mkdir()
    (other / "short.osim").write_bytes(good[0].read_bytes())
    out = tmp_path / "out"
    code, _, err = run(capsys, "batch", REFERENCE, good[0].parent / "s*.osim", other / "short.osim",
                       "--out-dir", out, "--n-eval", N_EVAL, "--workers", "1")
    assert code == 0, err
    assert list(pd.read_csv(out / "summary.csv").id) == ["short", "short-2"]
    assert (out / "short_opt.osim").read_bytes() == (out / "short-2_opt.osim").read_bytes()


def test_a_crashed_worker_fails_its_target_alone(cohort, monkeypatch):
    """A worker process that dies takes only its target down; the pool goes on."""
    import muscleopt.cohort.batch as batch
    from muscleopt.mapping.scale import plan_reference

    real = batch.process_target

    def dies_on_medium(plan, job):
        if job.target.endswith("medium.osim"):
            os._exit(3)  # as a segmentation fault or the out-of-memory killer would
        return real(plan, job)

    monkeypatch.setattr(batch, "process_target", dies_on_medium)  # inherited by forked workers
    good, _ = cohort
    jobs = batch.jobs_from_targets([str(t) for t in good * 2], "unused")
    plan = plan_reference(REFERENCE, n_eval=2)
    results = {r.job.id: r for r in batch.run_local(plan, jobs, workers=2)}
    assert sorted(results) == sorted(j.id for j in jobs)
    assert {i: r.status for i, r in results.items()} == {
        "short": "ok", "medium": "failed", "tall": "ok",
        "short-2": "ok", "medium-2": "failed", "tall-2": "ok"}
    assert "worker process died" in results["medium"].message


def test_without_distributed_dask_says_so(cohort, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    code, _, err = run(capsys, "batch", REFERENCE, *cohort[0], "--out-dir", tmp_path / "out",
                       "--dask", "tcp://127.0.0.1:1")
    assert code == 2
    assert err == "muscleopt: error: --dask needs dask.distributed: pip install 'muscleopt[dask]'\n"


def test_workers_with_dask_is_refused(cohort, tmp_path, capsys):
    """The scheduler's cluster has its own workers: --workers would change nothing."""
    code, out, err = run(capsys, "batch", REFERENCE, *cohort[0], "--out-dir", tmp_path / "out",
                         "--dask", "tcp://127.0.0.1:1", "--workers", "2")
    assert (code, out) == (2, "")
    assert err == ("muscleopt: error: --workers has no effect with --dask (the targets run on "
                   "the scheduler's workers); give one or the other\n")
    assert not (tmp_path / "out").exists()


def test_ctrl_c_keeps_finished_targets_and_lists_the_rest_as_not_run(tmp_path):
    folder = tmp_path / "cohort"
    # Enough targets that the SIGINT, sent as soon as the first is written,
    # always finds some not run (a target takes ~50 ms).
    targets = write_cohort(folder) * 20
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-c", "from muscleopt.cli import console; console()", "batch",
         str(REFERENCE), *map(str, targets), "--out-dir", str(out), "--n-eval", "4",
         "--workers", "1", "--no-cache"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONPATH": str(REPO)}, start_new_session=True)
    deadline = time.monotonic() + 120
    while not (out / "short_report.csv").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGINT)  # as a terminal does: to the workers too
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert b"interrupted" in err
    summary = pd.read_csv(out / "summary.csv", keep_default_na=False)
    assert len(summary) == len(targets) and summary.status.iloc[0] == "ok"
    assert "not_run" in set(summary.status)
    assert set(summary.status) <= {"ok", "not_run"}
    done = summary[summary.status == "ok"]
    written = sorted(p.name for p in out.iterdir())
    assert written == sorted(["summary.csv"] + [f"{i}_{kind}" for i in done.id
                                                for kind in ("opt.osim", "report.csv")])
    assert (summary[summary.status == "not_run"].message == "interrupted").all()


# -- the same batch on a dask.distributed LocalCluster ---------------------------------------------

@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed", reason="pip install -e '.[test]' for Dask")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host="127.0.0.1") as cluster:
        yield cluster


def test_dask_cluster_gives_the_same_files(cohort, dask_cluster, tmp_path, capsys):
    good, (broken, bare) = cohort
    local, remote = tmp_path / "local", tmp_path / "dask"
    for out, extra in ((local, ("--workers", "2")), (remote, ("--dask", dask_cluster.scheduler_address))):
        code, _, err = run(capsys, "batch", REFERENCE, *good, broken, "--out-dir", out,
                           "--n-eval", N_EVAL, "--junit", out / "junit.xml", *extra)
        assert code == 1, err
    names = sorted(p.name for p in local.iterdir())
    assert names == sorted(p.name for p in remote.iterdir())
    for name in names:
        if name not in ("summary.csv", "junit.xml"):
            assert (local / name).read_bytes() == (remote / name).read_bytes(), name
    columns = ["id", "status", "message", "worst_rmse_mm", "muscles_optimized"]
    assert (pd.read_csv(local / "summary.csv")[columns]
            .equals(pd.read_csv(remote / "summary.csv")[columns]))


def test_dask_workers_load_the_compiled_kernels_when_they_pay(cohort, tmp_path):
    """As the local pool: with 4 or more targets a worker, each dask worker
    loads numba's kernels before the targets (not with fewer), and the files
    are those of the local workers."""
    distributed = pytest.importorskip("distributed", reason="pip install -e '.[test]' for Dask")
    from muscleopt.cohort.batch import compiled_kernels_pay, jobs_from_targets, run_cohort
    from muscleopt.mapping.scale import plan_reference

    assert compiled_kernels_pay(8, 2) and not compiled_kernels_pay(7, 2)
    good, _ = cohort
    jobs = jobs_from_targets([str(t) for t in good * 3], "unused")[:8]
    plan = plan_reference(REFERENCE, n_eval=2)
    loaded = lambda: "numba" in sys.modules
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        few = {r.job.id: r.model for r in run_cohort(plan, jobs[:3], client=client)}
        assert set(client.run(loaded).values()) == {False}
        remote = {r.job.id: r.model for r in run_cohort(plan, jobs, client=client)}
        assert set(client.run(loaded).values()) == {True}
    local = {r.job.id: r.model for r in run_cohort(plan, jobs, workers=1)}
    assert remote == local and all(few[i] == local[i] for i in few) and len(local) == 8


def test_dask_library_yields_results_as_they_complete(cohort, dask_cluster):
    from distributed import Client

    from muscleopt.cohort.batch import jobs_from_targets, run_cohort
    from muscleopt.mapping.scale import plan_reference

    good, (broken, _) = cohort
    jobs = jobs_from_targets([str(t) for t in (*good, broken)], "unused")
    plan = plan_reference(REFERENCE, n_eval=2)
    with Client(dask_cluster.scheduler_address) as client:
        results = {r.job.id: r for r in run_cohort(plan, jobs, client=client)}
    assert {i: r.status for i, r in results.items()} == {
        "short": "ok", "medium": "ok", "tall": "ok", "broken": "failed"}
    assert results["tall"].metrics.optimized == 13
    assert results["tall"].model.startswith(b"<?xml")


def test_force_scaling_takes_each_subjects_mass_from_the_manifest(cohort, tmp_path, capsys):
    """--force-scaling mass: F_iso = F_ref (m / m_ref)^(2/3) with each row's mass, the same
    bytes as `muscleopt scale --force-scaling mass --mass m` on that target; a row without
    the mass its method needs is a usage error before any work."""
    from muscleopt.io import read_osim

    good, _ = cohort
    manifest = tmp_path / "cohort.csv"
    manifest.write_text(f"target,id,mass\n{good[0]},light,60\n{good[2]},heavy,95\n")
    out = tmp_path / "out"
    code, _, err = run(capsys, "batch", REFERENCE, "--manifest", manifest, "--out-dir", out,
                       "--n-eval", N_EVAL, "--workers", "1", "--force-scaling", "mass",
                       "--reference-mass", "75")
    assert code == 0, err
    reference = read_osim(REFERENCE)
    for name, target, mass in (("light", good[0], 60.0), ("heavy", good[2], 95.0)):
        written = read_osim(out / f"{name}_opt.osim")
        for muscle, before in reference.muscles.items():
            expected = before.max_isometric_force * (mass / 75.0) ** (2 / 3)
            assert written.muscles[muscle].max_isometric_force == pytest.approx(expected, rel=1e-12)
        single = tmp_path / f"{name}_scale.osim"
        assert entry(["-q", "scale", str(REFERENCE), str(target), "-o", str(single), "--n-eval",
                      N_EVAL, "--force-scaling", "mass", "--mass", str(mass),
                      "--reference-mass", "75"]) == 0
        assert single.read_bytes() == (out / f"{name}_opt.osim").read_bytes()
    manifest.write_text(f"target,id,mass\n{good[0]},light,60\n{good[2]},heavy,\n")
    code, _, err = run(capsys, "batch", REFERENCE, "--manifest", manifest, "--out-dir",
                       tmp_path / "out2", "--n-eval", N_EVAL, "--force-scaling", "mass",
                       "--reference-mass", "75")
    assert code == 2 and "target heavy: --force-scaling mass needs its mass" in err, err
    assert not (tmp_path / "out2").exists()


def test_assess_gates_fail_a_poor_mapping(cohort, tmp_path, capsys):
    """--assess: each optimized model assessed on the plan's poses; its worst RMSE and mean
    error equal `muscleopt assess` of the written model; --max-rmse below a target's worst
    makes it `gate`, the others stay ok."""
    from muscleopt.assess import assess_models
    from muscleopt.assess.metrics import ASSESSED

    good, _ = cohort
    out = tmp_path / "out"
    code, _, err = run(capsys, "batch", REFERENCE, *good, "--out-dir", out, "--n-eval", N_EVAL,
                       "--workers", "1", "--assess")
    assert code == 0, err
    summary = pd.read_csv(out / "summary.csv").set_index("id")
    for target in good:
        frame = assess_models(REFERENCE, [out / f"{target.stem}_opt.osim"],
                              n_error=int(N_EVAL)).report()
        assessed = frame[frame.status == ASSESSED]
        assert summary.worst_fiber_rmse[target.stem] == pytest.approx(assessed.rmse.max(), rel=1e-9)
        assert summary.worst_mean_error_percent[target.stem] == pytest.approx(
            assessed.mean_error_percent.max(), rel=1e-9)
    worst = summary.worst_fiber_rmse
    limit = (worst.max() + worst.min()) / 2  # between the best and the worst target
    code, _, err = run(capsys, "batch", REFERENCE, *good, "--out-dir", tmp_path / "gated",
                       "--n-eval", N_EVAL, "--workers", "1", "--max-rmse", f"{limit:.12g}")
    assert code == 1, err
    gated = pd.read_csv(tmp_path / "gated" / "summary.csv").set_index("id")
    for name in gated.index:
        expected = "gate" if worst[name] > limit else "ok"
        assert gated.status[name] == expected, (name, gated.message[name])
    assert "normalized fiber length rmse" in gated.message[worst.idxmax()]
    # The summary and the message name the worst muscle.
    muscle = gated.worst_fiber_rmse_muscle[worst.idxmax()]
    assert gated.message[worst.idxmax()].startswith(f"{muscle}: ")
    assessed = assess_models(REFERENCE, [tmp_path / "gated" / f"{worst.idxmax()}_opt.osim"],
                             n_error=int(N_EVAL)).report()
    assert muscle == assessed.set_index("muscle").rmse.idxmax()


def test_a_target_nothing_could_be_optimized_in_fails_as_scale_refuses_it(tmp_path, capsys):
    """`muscleopt scale` refuses a target none of whose muscles can be
    optimized (it would write an unchanged copy); batch gives each target what
    scale gives it, so that target fails, with scale's reason and no file,
    instead of an unchanged copy reported ok."""
    text = sample_generator("make_sample_models").model_text("medium", COHORT["medium"])
    renamed = tmp_path / "renamed.osim"  # every muscle under another name
    renamed.write_text(re.sub(r'(<\w+Muscle name=")', r"\1other_", text))
    good = write_cohort(tmp_path / "good", ["short"])[0]
    code, _, err = run(capsys, "-q", "scale", REFERENCE, renamed, "-o", tmp_path / "x.osim",
                       "--n-eval", N_EVAL, "--no-cache")
    assert code == 2 and "no muscle of the reference is in the target" in err, err
    out = tmp_path / "out"
    code, _, err = run(capsys, "-q", "batch", REFERENCE, renamed, good, "--out-dir", out,
                       "--n-eval", N_EVAL, "--workers", "1", "--no-cache")
    summary = pd.read_csv(out / "summary.csv").set_index("id")
    assert code == 1, err
    assert summary.status["renamed"] == "failed" and summary.status["short"] == "ok"
    assert "no muscle of the reference is in the target" in summary.message["renamed"]
    assert not (out / "renamed_opt.osim").exists() and not (out / "renamed_report.csv").exists()


def test_ids_that_differ_only_in_case_do_not_share_files(tmp_path):
    """On macOS and Windows, Sub_opt.osim and sub_opt.osim are one file: the
    second target would silently replace the first's outputs. Stems are made
    unique ignoring case; explicit ids that differ only in case are refused."""
    from muscleopt.cohort.batch import jobs_from_manifest, jobs_from_targets, unique_ids
    from muscleopt.errors import UserError

    assert unique_ids(["Sub", "sub", "SUB", "other"]) == ["Sub", "sub-2", "SUB-3", "other"]
    assert unique_ids(["s01"], reserved=["S01"]) == ["s01-2"]
    jobs = jobs_from_targets(["a/Sub.osim", "b/sub.osim"], str(tmp_path))
    assert len({job.output.lower() for job in jobs}) == 2
    manifest = tmp_path / "cohort.csv"
    manifest.write_text("target,id\na.osim,S01\nb.osim,s01\n")
    with pytest.raises(UserError, match=r":3: id 's01' is already used on line 2"):
        jobs_from_manifest(manifest, str(tmp_path))


def test_junit_file_stays_xml_whatever_the_messages_and_names_hold():
    """A target's name or error message may hold characters XML 1.0 cannot
    (a file name with an escape character, a control byte quoted from a
    broken file): the JUnit file must still parse, or CI loses every result."""
    from muscleopt.cohort.batch import FAILED, OK, Job, Outcome, junit_bytes

    job = Job("a\x1bb", "in\x01put.osim", "o.osim", "r.csv")
    outcomes = [Outcome(job, FAILED, "bad byte \x00 and \x0c in the file\nline two", 1.0),
                Outcome(Job("ok", "ok.osim", "o2.osim", "r2.csv"), OK, "", 2.0)]
    suite = ElementTree.fromstring(junit_bytes(outcomes, 3.0))
    first, second = suite.findall("testcase")
    assert first.get("name") == "a\ufffdb" and first.get("file") == "in\ufffdput.osim"
    assert first.find("error").text == "bad byte \ufffd and \ufffd in the file\nline two"
    assert second.get("name") == "ok" and suite.get("errors") == "1"


def test_a_file_another_run_writes_meanwhile_is_not_replaced_without_force(
        cohort, tmp_path, capsys, monkeypatch):
    """Outputs are checked before any work, but a run takes minutes: a file
    another run puts at a target's output name in the meantime is not
    replaced without --force (that target fails, saying so); the others are
    written."""
    import muscleopt.cohort.batch as batch_module

    good, _ = cohort
    out = tmp_path / "out"
    real = batch_module.run_cohort

    def with_a_rival(plan, jobs, **options):
        for result in real(plan, jobs, **options):
            if result.job.id == "short":
                os.makedirs(out, exist_ok=True)
                with open(result.job.output, "w") as stream:
                    stream.write("the other run's")
            yield result

    monkeypatch.setattr(batch_module, "run_cohort", with_a_rival)
    code, _, err = run(capsys, "-q", "batch", REFERENCE, *good[:2], "--out-dir", out,
                       "--n-eval", N_EVAL, "--workers", "1", "--no-cache")
    summary = pd.read_csv(out / "summary.csv").set_index("id")
    assert code == 1, err
    assert (out / "short_opt.osim").read_text() == "the other run's"
    assert summary.status["short"] == "failed" and "exists" in summary.message["short"]
    assert summary.status["medium"] == "ok" and (out / "medium_opt.osim").exists()


# -- the gates at their edges (issue 28) -------------------------------------------------------

def _scaled(cohort, name):
    from muscleopt.mapping.scale import scale
    return scale(REFERENCE, next(path for path in cohort[0] if path.stem == name),
                 n_eval=int(N_EVAL))


@pytest.fixture(scope="module")
def tall_result(cohort):
    return _scaled(cohort, "tall")


def test_a_target_exactly_at_a_limit_is_ok_and_just_over_it_is_gate(tall_result):
    """The help says 'worse than': a target whose worst muscle sits exactly at
    --max-rmse-mm or --max-change-percent passes; the next float below fails."""
    import math

    from muscleopt.cohort.batch import Gates, gate_breaches, metrics_of

    metrics = metrics_of(tall_result)
    # The worst rmse, recomputed from the fits themselves.
    worst, muscle = max((1000.0 * m.fit.rmse, m.muscle) for m in tall_result.optimized)
    assert (metrics.worst_rmse_mm, metrics.worst_rmse_muscle) == (worst, muscle) and worst > 0
    assert gate_breaches(metrics, Gates(max_rmse_mm=worst)) == []
    below = math.nextafter(worst, 0.0)
    assert gate_breaches(metrics, Gates(max_rmse_mm=below)) == [
        f"{muscle}: rmse {worst:.3g} mm > {below:g} mm"]
    change = max(abs(100.0 * (m.optimal_fiber_length - m.target_optimal_fiber_length_before)
                     / m.target_optimal_fiber_length_before) for m in tall_result.optimized)
    assert metrics.max_change_percent_optimal_fiber_length == pytest.approx(change, rel=1e-12)
    at_limit = max(metrics.max_change_percent_optimal_fiber_length,
                   metrics.max_change_percent_tendon_slack_length)
    assert gate_breaches(metrics, Gates(max_change_percent=at_limit)) == []
    assert len(gate_breaches(metrics, Gates(max_change_percent=math.nextafter(at_limit, 0)))) >= 1


def test_a_fit_without_a_finite_rmse_breaches_the_rmse_gate(tall_result):
    """A NaN rmse (no residual could be measured) is the worst, not skipped:
    it breaches --max-rmse-mm, and names its muscle."""
    import math
    from dataclasses import replace

    from muscleopt.cohort.batch import Gates, gate_breaches, metrics_of

    first = tall_result.optimized[-1]
    unmeasured = replace(first, fit=replace(first.fit, rmse=math.nan))
    result = replace(tall_result, muscles=tuple(unmeasured if m is first else m
                                                for m in tall_result.muscles))
    metrics = metrics_of(result)
    assert math.isnan(metrics.worst_rmse_mm) and metrics.worst_rmse_muscle == first.muscle
    assert gate_breaches(metrics, Gates(max_rmse_mm=1e9)) == [
        f"{first.muscle}: rmse nan mm > 1e+09 mm"]
    assert gate_breaches(metrics_of(tall_result), Gates(max_rmse_mm=1e9)) == []


def test_a_large_decrease_breaches_the_change_gate(cohort):
    """-45 % of l_o is a change of 45 %: over a 40 % gate, whatever its sign."""
    from dataclasses import replace

    from muscleopt.cohort.batch import Gates, gate_breaches, metrics_of

    short = _scaled(cohort, "short")
    assert gate_breaches(metrics_of(short), Gates(max_change_percent=20)) == []
    first = short.optimized[0]
    shrunk = replace(first, fit=replace(
        first.fit, optimal_fiber_length=0.55 * first.target_optimal_fiber_length_before))
    result = replace(short, muscles=tuple(shrunk if m is first else m for m in short.muscles))
    metrics = metrics_of(result)
    assert metrics.max_change_percent_optimal_fiber_length == pytest.approx(45.0, rel=1e-12)
    assert gate_breaches(metrics, Gates(max_change_percent=40)) == [
        f"{first.muscle}: |change of l_o| 45 % > 40 %"]


def test_a_nan_assessment_never_passes_the_assessment_gates(tall_result):
    """Nothing assessed (NaN) shows nothing passes: --max-rmse and
    --max-mean-error-percent breach; a finite value within them does not."""
    import math
    from dataclasses import replace

    from muscleopt.cohort.batch import Gates, gate_breaches, metrics_of

    metrics = metrics_of(tall_result)
    unassessed = replace(metrics, worst_fiber_rmse=math.nan, worst_mean_error_percent=math.nan)
    assert gate_breaches(unassessed, Gates(max_fiber_rmse=0.5)) == [
        "no muscle assessed: normalized fiber length rmse nan > 0.5"]
    assert gate_breaches(unassessed, Gates(max_mean_error_percent=50)) == [
        "no muscle assessed: mean fiber length error nan % > 50 %"]
    assessed = replace(metrics, worst_fiber_rmse=0.5, worst_mean_error_percent=50.0)
    assert gate_breaches(assessed, Gates(max_fiber_rmse=0.5, max_mean_error_percent=50)) == []


def test_a_skipped_muscle_or_a_fallback_breaches_only_its_gate(cohort):
    """--fail-on-skip counts the skipped muscles, --fail-on-fallback the
    muscles fitted by each fallback; neither gate sees the other's."""
    from dataclasses import replace

    from muscleopt.cohort.batch import Gates, gate_breaches, metrics_of
    from muscleopt.mapping.scale import SKIPPED

    short = _scaled(cohort, "short")
    both = Gates(fail_on_skip=True, fail_on_fallback=True)
    assert gate_breaches(metrics_of(short), both) == []
    first, second = short.optimized[:2]
    skipped = replace(first, status=SKIPPED, reason="for this test")
    fallback = replace(second, fit=replace(second.fit, method="tendon_fraction"))
    changed = {first.muscle: skipped, second.muscle: fallback}
    result = replace(short, muscles=tuple(changed.get(m.muscle, m) for m in short.muscles))
    metrics = metrics_of(result)
    assert (metrics.skipped, metrics.fallbacks["tendon_fraction"]) == (1, 1)
    assert gate_breaches(metrics, Gates(fail_on_skip=True)) == [f"1 muscles skipped ({first.muscle})"]
    assert gate_breaches(metrics, Gates(fail_on_fallback=True)) == [
        "1 muscles through the tendon_fraction fallback"]
    assert gate_breaches(metrics, Gates()) == []


def test_a_muscle_map_and_symmetric_fits_give_each_target_what_scale_gives(tmp_path, capsys):
    """batch --muscle-map and --symmetric/--mirror are scale's: each target's
    files equal `muscleopt scale` with the same options; a bad map is one line
    before any work, and a mirror that pairs no muscle of the reference one
    refusal (not a failure per target)."""
    folder = tmp_path / "renamed"
    folder.mkdir()
    targets = []
    for path in write_cohort(tmp_path / "cohort", ["short", "tall"]):
        renamed = folder / path.name
        renamed.write_text(path.read_text().replace('name="soleus_r"', 'name="SOL"'))
        targets.append(renamed)
    muscle_map = tmp_path / "map.csv"
    muscle_map.write_text("reference,target\nsoleus_r,SOL\n")
    out = tmp_path / "out"
    code, _, err = run(capsys, "-q", "batch", REFERENCE, *targets, "--out-dir", out,
                       "--n-eval", N_EVAL, "--muscle-map", muscle_map, "--no-cache")
    assert code == 0, err
    for target in targets:
        alone = tmp_path / f"{target.stem}_alone.osim"
        report = tmp_path / f"{target.stem}_alone.csv"
        assert entry(["-q", "scale", str(REFERENCE), str(target), "-o", str(alone), "--report",
                      str(report), "--n-eval", N_EVAL, "--no-cache",
                      "--muscle-map", str(muscle_map)]) == 0
        assert (out / f"{target.stem}_opt.osim").read_bytes() == alone.read_bytes()
        assert (out / f"{target.stem}_report.csv").read_bytes() == report.read_bytes()
        frame = pd.read_csv(report).set_index("muscle")
        assert frame.target_muscle["soleus_r"] == "SOL" and frame.status["soleus_r"] == "optimized"
    bad = tmp_path / "bad.csv"
    bad.write_text("reference,target\nsoleus_r\n")
    never = tmp_path / "never"
    code, _, err = run(capsys, "batch", REFERENCE, *targets, "--out-dir", never,
                       "--n-eval", N_EVAL, "--muscle-map", bad, "--no-cache")
    assert code == 2 and err.count("\n") == 1 and "bad.csv:2" in err and not never.exists()
    for options, words in ((["--symmetric"], "has no mirror"),
                           (["--mirror", "R_*,L_*"], "pairs no muscle")):
        code, _, err = run(capsys, "batch", REFERENCE, *targets, "--out-dir", never,
                           "--n-eval", N_EVAL, "--no-cache", *options)
        assert code == 2 and err.count("\n") == 1 and words in err, err
        assert not never.exists()


def test_symmetric_batch_fits_both_sides_as_scale_does(tmp_path, capsys):
    """On a bilateral model (Rajagopal2016 with one soleus moved): batch
    --symmetric gives the pair one value, and the files scale --symmetric writes."""
    from conftest import shared_model

    text = shared_model("opensim-models/Rajagopal2016.osim").read_text()
    start = text.index("<location>", text.index('<PathPoint name="soleus_l-P2">')) + 10
    end = text.index("</location>", start)
    moved = " ".join(repr(1.1 * float(v)) for v in text[start:end].split())
    target = tmp_path / "asymmetric.osim"
    target.write_text(text[:start] + moved + text[end:])
    reference = shared_model("opensim-models/Rajagopal2016.osim")
    options = ["--n-eval", "4", "--muscles", "soleus_r,soleus_l", "--no-cache", "--symmetric"]
    out = tmp_path / "out"
    code, _, err = run(capsys, "-q", "batch", reference, target, "--out-dir", out, *options)
    assert code == 0, err
    alone, report = tmp_path / "alone.osim", tmp_path / "alone.csv"
    assert entry(["-q", "scale", str(reference), str(target), "-o", str(alone), "--report",
                  str(report), *options]) == 0
    assert (out / "asymmetric_opt.osim").read_bytes() == alone.read_bytes()
    frame = pd.read_csv(out / "asymmetric_report.csv").set_index("muscle")
    assert frame.optimal_fiber_length["soleus_r"] == frame.optimal_fiber_length["soleus_l"]
    assert frame.tendon_slack_length["soleus_r"] == frame.tendon_slack_length["soleus_l"]
