"""Run a fixed set of muscleopt commands on the sample models (and the shared
models when ../shared is there) and keep every output in one folder, so that
two checkouts can be compared byte for byte (a refactor must change nothing):

    PYTHONPATH=OLD python tools/command_outputs.py before
    PYTHONPATH=NEW python tools/command_outputs.py after
    diff -r before after

Timings and the output folder's own path are the only things that differ
between runs: the ``seconds`` of batch's summary and of JSON reports, and the
"in N s" of messages, are blanked, and the folder's path reads OUT.
"""
from __future__ import annotations

import csv
import io
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "sample_models"
SHARED = REPO.parent / "shared" / "models"


def commands(out: Path) -> list[tuple[str, list[str]]]:
    leg_ref, leg_target = SAMPLES / "leg_reference.osim", SAMPLES / "leg_target.osim"
    arm_ref, arm_target = SAMPLES / "arm_reference.urdf", SAMPLES / "arm_target.urdf"
    poses = out / "poses.csv"
    poses.write_text("hip_flexion_r,knee_angle_r\n0.1,-0.5\n0.6,-1.2\n")
    jobs = [
        ("inspect_leg", ["inspect", str(leg_ref), "--format", "json"]),
        ("inspect_arm", ["inspect", str(arm_ref)]),
        ("scale_leg", ["scale", str(leg_ref), str(leg_target), "-o", str(out / "leg_opt.osim"),
                       "--report", str(out / "leg_report.csv"), "--no-cache", "--format", "json"]),
        ("scale_leg_force", ["scale", str(leg_ref), str(leg_target), "-o",
                             str(out / "leg_force.osim"), "--report", str(out / "leg_force.json"),
                             "--force-scaling", "mass", "--mass", "80", "--reference-mass", "75",
                             "--no-cache", "--write-setup", str(out / "leg_setup.xml")]),
        ("run_setup", ["run", str(out / "leg_setup.xml"), "--report", str(out / "run_report.csv"),
                       "--force"]),
        ("scale_arm", ["scale", str(arm_ref), str(arm_target), "-o", str(out / "arm_opt.urdf"),
                       "--report", str(out / "arm_report.csv"), "--no-cache", "--n-eval", "6"]),
        ("sample_leg", ["sample", str(leg_ref), "--poses", str(poses), "-o",
                        str(out / "sample.csv"), "--moment-arms"]),
        ("assess_leg", ["assess", str(leg_ref), str(leg_target), str(out / "leg_opt.osim"),
                        "--report", str(out / "assess.csv"), "--baseline", "scaletool",
                        "--n-error", "5"]),
        ("batch_leg", ["batch", str(leg_ref), str(leg_target), str(arm_target), "--out-dir",
                       str(out / "batch"), "--no-cache", "--workers", "1", "--n-eval", "5",
                       "--junit", str(out / "batch" / "junit.xml")]),
        ("usage_error", ["scale", str(leg_ref), str(out / "missing.osim")]),
    ]
    so = SHARED / "opensim-static-optimization" / "arm26_Setup_StaticOptimization.xml"
    if so.exists():
        jobs.append(("forces_arm26", ["forces", "--setup", str(so), "--results-dir",
                                      str(out / "so")]))
        (out / "so").mkdir(exist_ok=True)
        models = SHARED / "opensim-models"
        jobs.append(("scale_gait", ["scale", str(models / "gait10dof18musc.osim"),
                                    str(models / "gait10dof18musc_subject01.osim"), "-o",
                                    str(out / "gait_opt.osim"), "--report",
                                    str(out / "gait_report.csv"), "--no-cache"]))
        tests = SHARED / "MuscleParamOptimizer-tests"
        jobs.append(("scale_test2", ["scale", str(tests / "test2_reference.osim"),
                                     str(tests / "test2_target.osim"), "-o",
                                     str(out / "test2_opt.osim"), "--report",
                                     str(out / "test2_report.json"), "--no-cache"]))
    return jobs


def _blank_times(text: str) -> str:
    return re.sub(r"\b\d+(\.\d+)? s\b", "N s", text)


def _blank_seconds_column(path: Path) -> None:
    rows = list(csv.reader(io.StringIO(path.read_text())))
    if rows and "seconds" in rows[0]:
        column = rows[0].index("seconds")
        for row in rows[1:]:
            row[column] = ""
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows(rows)
        path.write_text(buffer.getvalue())


def main(folder: str) -> None:
    out = Path(folder).resolve()
    out.mkdir(parents=True)
    for name, arguments in commands(out):
        done = subprocess.run([sys.executable, "-m", "muscleopt", *arguments], capture_output=True,
                              text=True, cwd=out)
        text = f"exit {done.returncode}\n--- stdout\n{done.stdout}--- stderr\n{done.stderr}"
        (out / f"{name}.log").write_text(_blank_times(text.replace(str(out), "OUT")
                                                      .replace(str(REPO), "REPO")))
    summary = out / "batch" / "summary.csv"
    if summary.exists():
        _blank_seconds_column(summary)
    for path in out.rglob("*"):
        if path.suffix in (".csv", ".json", ".xml", ".sto", ".osim", ".urdf"):
            text = path.read_text().replace(str(out), "OUT")
            text = re.sub(r'"seconds": [0-9.e+-]+', '"seconds": null', text)
            path.write_text(re.sub(r'time="[^"]*"', 'time=""', text))


if __name__ == "__main__":
    main(sys.argv[1])
