"""A short walking-like static optimization case on gait10dof18musc for the
tests: a synthetic motion, synthetic ground reaction forces on both calcanei
(ExternalLoads in a subfolder, its datafile beside it), a residual ForceSet
(PointActuator, TorqueActuator, CoordinateActuator) and an AnalyzeTool setup
— and OpenSim 4.6's own StaticOptimization of it."""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
from lxml import etree

# The muscle properties a Thelen2003Muscle shares with the model's Millard2012
# muscles (force sharing computes Thelen; the copy keeps paths and sizes).
_COMMON = ("appliesForce", "max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
           "pennation_angle_at_optimal", "max_contraction_velocity", "GeometryPath")

RESIDUALS = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <ForceSet name="residuals">
    <objects>
      <PointActuator name="FX">
        <body>pelvis</body><point>-0.034 0 0</point><point_is_global>false</point_is_global>
        <direction>1 0 0</direction><force_is_global>true</force_is_global>
        <optimal_force>5</optimal_force>
      </PointActuator>
      <PointActuator name="FY">
        <min_control>-Inf</min_control><max_control>Inf</max_control>
        <body>pelvis</body><point>-0.034 0.1 0.02</point><point_is_global>false</point_is_global>
        <direction>0.2 1 0</direction><force_is_global>false</force_is_global>
        <optimal_force>10</optimal_force>
      </PointActuator>
      <TorqueActuator name="MZ">
        <bodyA>pelvis</bodyA><bodyB>ground</bodyB><torque_is_global>true</torque_is_global>
        <axis>0 0 1</axis><optimal_force>5</optimal_force>
      </TorqueActuator>
      <CoordinateActuator name="hip_flexion_r_reserve">
        <min_control>-50</min_control><max_control>50</max_control>
        <coordinate>hip_flexion_r</coordinate><optimal_force>2</optimal_force>
      </CoordinateActuator>
      <CoordinateActuator name="knee_angle_l_reserve">
        <coordinate>knee_angle_l</coordinate><optimal_force>2</optimal_force>
      </CoordinateActuator>
    </objects>
  </ForceSet>
</OpenSimDocument>
"""

LOADS = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <ExternalLoads name="grf">
    <objects>
      <ExternalForce name="right">
        <applied_to_body>calcn_r</applied_to_body>
        <force_expressed_in_body>ground</force_expressed_in_body>
        <point_expressed_in_body>ground</point_expressed_in_body>
        <force_identifier>ground_force_v</force_identifier>
        <point_identifier>ground_force_p</point_identifier>
        <torque_identifier>ground_torque_</torque_identifier>
      </ExternalForce>
      <ExternalForce name="left">
        <applied_to_body>calcn_l</applied_to_body>
        <force_expressed_in_body>ground</force_expressed_in_body>
        <point_expressed_in_body>ground</point_expressed_in_body>
        <force_identifier>1_ground_force_v</force_identifier>
        <point_identifier>1_ground_force_p</point_identifier>
        <torque_identifier>1_ground_torque_</torque_identifier>
      </ExternalForce>
    </objects>
    <datafile>grf.mot</datafile>
  </ExternalLoads>
</OpenSimDocument>
"""


def write_table(path, time, labels, values, name=None):
    lines = [name or path.stem, "version=1", f"nRows={time.size}",
             f"nColumns={len(labels) + 1}", "inDegrees=no", "endheader",
             "\t".join(["time", *labels])]
    lines += ["\t".join(f"{v:.17g}" for v in row) for row in np.column_stack([time, values])]
    path.write_text("\n".join(lines) + "\n")


def thelen_copy(source: Path, target: Path, model_actuator: bool = True) -> Path:
    """The model with its Millard muscles as Thelen2003Muscle (same paths and
    sizes) and, in the middle of its force set, a CoordinateActuator
    ``lumbar_model_actuator`` (optimal force 100, controls -1..1), a
    CoordinateLimitForce ``knee_r_limit`` that acts beyond -20 degrees and a
    disabled CoordinateActuator first."""
    tree = etree.parse(str(source))
    objects = tree.getroot().find("Model/ForceSet/objects")
    for index, node in enumerate(list(objects)):
        if not isinstance(node.tag, str) or node.tag != "Millard2012EquilibriumMuscle":
            continue
        thelen = etree.Element("Thelen2003Muscle", name=node.get("name"))
        for tag in _COMMON:
            child = node.find(tag)
            if child is not None:
                thelen.append(copy.deepcopy(child))
        objects.replace(node, thelen)
    if model_actuator:
        actuator = etree.fromstring(
            "<CoordinateActuator name='lumbar_model_actuator'><min_control>-1</min_control>"
            "<max_control>1</max_control><coordinate>lumbar_extension</coordinate>"
            "<optimal_force>100</optimal_force></CoordinateActuator>")
        objects.insert(9, actuator)
        limit = etree.fromstring(
            "<CoordinateLimitForce name='knee_r_limit'><coordinate>knee_angle_r</coordinate>"
            "<upper_stiffness>4</upper_stiffness><upper_limit>-20</upper_limit>"
            "<lower_stiffness>3</lower_stiffness><lower_limit>-50</lower_limit>"
            "<damping>0.05</damping><transition>8</transition></CoordinateLimitForce>")
        objects.insert(4, limit)
        # A disabled actuator (left out by StaticOptimization) before any force
        # that is not an actuator: OpenSim 4.6 removes disabled actuators by
        # their index among the actuators from the whole force set, which fails
        # ("over-constrained system") when a non-actuator comes first.
        disabled = etree.fromstring(
            "<CoordinateActuator name='disabled_actuator'><appliesForce>false</appliesForce>"
            "<coordinate>knee_angle_r</coordinate><optimal_force>2</optimal_force>"
            "</CoordinateActuator>")
        objects.insert(0, disabled)
    tree.write(str(target))
    return target


def walking_motion(model, time):
    """Coordinates of a walking-like motion (radians, metres) at ``time``."""
    w = 2 * np.pi / 1.1  # a 1.1 s stride
    values = {
        "pelvis_tilt": -0.05 + 0.03 * np.sin(2 * w * time),
        "pelvis_tx": 1.2 * time,
        "pelvis_ty": 0.94 + 0.02 * np.cos(2 * w * time),
        "hip_flexion_r": 0.2 + 0.4 * np.sin(w * time),
        "hip_flexion_l": 0.2 - 0.4 * np.sin(w * time),
        "knee_angle_r": -0.5 - 0.45 * np.sin(w * time + 1.0),
        "knee_angle_l": -0.5 + 0.45 * np.sin(w * time + 1.0),
        "ankle_angle_r": 0.1 * np.sin(w * time + 0.5),
        "ankle_angle_l": -0.1 * np.sin(w * time + 0.5),
        "lumbar_extension": -0.1 + 0.05 * np.sin(2 * w * time),
    }
    names = [n for n in model.coordinates if n in values]
    return names, np.column_stack([values[n] for n in names])


def write_case(folder: Path, model_source: Path, cutoff: float = 6.0, start: float = 0.1,
               end: float = 0.3) -> dict:
    """Every file of the case in ``folder``; returns their paths."""
    from muscleopt.io import read_osim
    from muscleopt.kinematics.dynamics import body_placement
    from muscleopt.kinematics.skeleton import build_skeleton, configurations

    folder.mkdir(parents=True, exist_ok=True)
    model_path = thelen_copy(model_source, folder / "gait_thelen.osim")
    model = read_osim(model_path)
    time = np.round(np.arange(0, 41) * 0.01, 10)
    names, values = walking_motion(model, time)
    write_table(folder / "motion.mot", time, names, values)
    # Ground reaction forces: most of the weight on the right foot, the centre
    # of pressure moving forwards under each calcaneus.
    skeleton = build_skeleton(model)
    coordinates = np.array([[model.coordinates[c].default_value for c in skeleton.coordinate_names]]
                           ).repeat(time.size, 0)
    for j, name in enumerate(names):
        coordinates[:, skeleton.coordinate_names.index(name)] = values[:, j]
    q = configurations(skeleton, coordinates)
    columns, labels = [], []
    for prefix, body, share in (("", "calcn_r", 0.7), ("1_", "calcn_l", 0.35)):
        _, origin = body_placement(skeleton, q, body)
        vertical = share * 720 * (1 + 0.2 * np.sin(2 * np.pi * 3 * time))
        force = np.column_stack([0.15 * vertical * np.cos(2 * np.pi * 2 * time), vertical,
                                 10 * np.sin(2 * np.pi * time)])
        point = origin + np.column_stack([0.05 + 0.1 * time, -0.04 + 0 * time,
                                          0.01 * np.sin(2 * np.pi * time)])
        torque = np.column_stack([0 * time, 5 * np.sin(2 * np.pi * 2 * time), 0 * time])
        columns += [force, point, torque]
        labels += [f"{prefix}ground_force_v{a}" for a in "xyz"]
        labels += [f"{prefix}ground_force_p{a}" for a in "xyz"]
        labels += [f"{prefix}ground_torque_{a}" for a in "xyz"]
    (folder / "grf").mkdir(exist_ok=True)
    write_table(folder / "grf" / "grf.mot", time, labels, np.column_stack(columns))
    (folder / "grf" / "loads.xml").write_text(LOADS)
    (folder / "residuals.xml").write_text(RESIDUALS)
    setup = folder / "setup.xml"
    setup.write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000"><AnalyzeTool name="walk">
<model_file>gait_thelen.osim</model_file>
<replace_force_set>false</replace_force_set>
<force_set_files>residuals.xml</force_set_files>
<results_directory>opensim</results_directory>
<initial_time>{start}</initial_time><final_time>{end}</final_time>
<AnalysisSet name="Analyses"><objects>
<StaticOptimization name="StaticOptimization">
<use_model_force_set>true</use_model_force_set>
<activation_exponent>2</activation_exponent>
<use_muscle_physiology>true</use_muscle_physiology>
<optimizer_convergence_criterion>1e-8</optimizer_convergence_criterion>
<optimizer_max_iterations>1000</optimizer_max_iterations>
</StaticOptimization></objects></AnalysisSet>
<external_loads_file>grf/loads.xml</external_loads_file>
<coordinates_file>motion.mot</coordinates_file>
<lowpass_cutoff_frequency_for_coordinates>{cutoff}</lowpass_cutoff_frequency_for_coordinates>
</AnalyzeTool></OpenSimDocument>
""")
    return {"setup": setup, "model": model_path, "motion": folder / "motion.mot",
            "loads": folder / "grf" / "loads.xml", "residuals": folder / "residuals.xml"}


def run_opensim(setup: Path) -> Path:
    """OpenSim 4.6's AnalyzeTool on the setup, in a fresh process: OpenSim
    registers every model's <defaults> process-wide, and a model read by an
    earlier test would give these Thelen muscles its defaults. Returns the
    results folder."""
    import subprocess
    import sys

    (setup.parent / "opensim").mkdir(exist_ok=True)
    script = ("import opensim\n"
              "opensim.Logger.removeFileSink()\n"
              "opensim.Logger.setLevelString('error')\n"
              f"assert opensim.AnalyzeTool({str(setup)!r}).run()\n")
    done = subprocess.run([sys.executable, "-c", script], cwd=setup.parent, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return setup.parent / "opensim"


# OpenSim's results per set of input bytes, for this test run (the walk takes
# minutes under load): digest -> results folder.
_OPENSIM_RUNS: dict[str, Path] = {}
RESULTS = "opensim"  # the setups' results_directory


def input_digest(setup: Path) -> str:
    """SHA-256 over the name and bytes of every file in the setup's folder
    (its model, motion, loads, actuators and the setups), results left out."""
    import hashlib

    digest = hashlib.sha256(setup.name.encode())
    folder = setup.parent
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        relative = path.relative_to(folder)
        if relative.parts[0] == RESULTS:
            continue
        digest.update(str(relative).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def cached_opensim(setup: Path, store: Path) -> Path:
    """run_opensim on a copy of the setup's folder in ``store`` (a
    tmp_path_factory folder), once per test run for the same input bytes.
    Returns the results folder; treat it as read-only."""
    import shutil

    key = input_digest(setup)
    if key not in _OPENSIM_RUNS:
        copy = store / key[:16]
        if copy.exists():
            shutil.rmtree(copy)
        shutil.copytree(setup.parent, copy, ignore=shutil.ignore_patterns(RESULTS))
        _OPENSIM_RUNS[key] = run_opensim(copy / setup.name)
    return _OPENSIM_RUNS[key]
