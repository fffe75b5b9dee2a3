"""Figures of a static optimization (``muscleopt forces --plots``): what is
drawn is the result (line data, groups, shaded infeasible frames), and the
figures are outputs like any other (checked before work, no clobbering)."""
from __future__ import annotations

import io

import numpy as np
import pytest

from conftest import run_cli, shared_model
from muscleopt.assess.plots import png_bytes
from muscleopt.forces.plots import activation_figure, figures, force_figure, muscle_groups
from muscleopt.forces.sharing import ForceSharing
from muscleopt.io.motion import read_motion

FOLDER = "opensim-static-optimization/"


def synthetic_sharing(muscles: int = 24, frames: int = 9, infeasible=(3, 4, 8)) -> ForceSharing:
    """Muscle m acts mostly about coordinate m % 3 (moment arm 0.05 m there,
    0.01 m about the next one); frames ``infeasible`` miss a moment about
    the second coordinate."""
    rng = np.random.default_rng(13)
    time = np.linspace(0.1, 0.5, frames)
    arms = np.zeros((frames, muscles, 3))
    for m in range(muscles):
        arms[:, m, m % 3] = 0.05
        arms[:, m, (m + 1) % 3] = -0.01
    activations = rng.uniform(0.01, 1.0, (frames, muscles))
    forces = activations * rng.uniform(100, 1000, muscles)
    feasible = np.ones(frames, dtype=bool)
    feasible[list(infeasible)] = False
    missing = np.zeros((frames, 3))
    missing[~feasible, 1] = [4.0, -2.5, 7.0][:len(infeasible)]
    missing[~feasible, 2] = 3e-14  # a bounded least-squares round-off, not a missing moment
    return ForceSharing(time, tuple(f"muscle{m:02d}" for m in range(muscles)),
                        ("hip_flexion", "knee_angle", "ankle_angle"), "activation-squared", 2.0,
                        activations, forces, np.zeros((frames, 3)), missing,
                        tuple("infeasible" if not f else "optimal" for f in feasible), feasible,
                        moment_arms=arms)


def muscle_lines(axes):
    return {line.get_gid(): line for line in axes.get_lines()
            if line.get_gid() and not line.get_gid().startswith("missing:")}


def test_many_muscles_are_grouped_by_the_coordinate_they_act_about():
    sharing = synthetic_sharing()
    groups = muscle_groups(sharing)
    assert list(groups) == ["hip_flexion", "knee_angle", "ankle_angle"]
    for c, (title, members) in enumerate(groups.items()):
        assert members == tuple(f"muscle{m:02d}" for m in range(24) if m % 3 == c)
    # Few muscles share one panel.
    few = synthetic_sharing(muscles=6)
    assert muscle_groups(few) == {"all muscles": few.muscles}


def test_actuators_get_a_panel_of_their_own():
    """Reserves and residuals are controls of any sign and size: they are
    drawn apart from the muscles, on their own axis."""
    from dataclasses import replace

    for muscles in (6, 24):
        sharing = synthetic_sharing(muscles=muscles)
        reserves = tuple(sharing.muscles[-2:])
        sharing = replace(sharing, actuators=reserves)
        sharing.activations[:, -2:] = [[-125.0, 30.0]]
        groups = muscle_groups(sharing)
        assert list(groups)[-1] == "actuators" and groups["actuators"] == reserves
        assert all(reserves[0] not in members for title, members in groups.items()
                   if title != "actuators")
        figure = activation_figure(sharing)
        panel = next(a for a in figure.axes if a.get_title(loc="left") == "actuators")
        assert panel.get_ylabel() == "control [-]"
        assert set(muscle_lines(panel)) == set(reserves)
        assert panel.get_ylim()[0] < -125.0
        muscle_panel = figure.axes[0]
        assert muscle_panel.get_ylabel() == "activation [-]"
        assert muscle_panel.get_ylim()[0] == 0.0  # the muscles' axis is not stretched
        force_panel = next(a for a in force_figure(sharing).axes
                           if a.get_title(loc="left") == "actuators")
        assert force_panel.get_ylabel() == "force [N] or torque [N m]"


def test_reserves_are_plotted_as_actuators(capsys, tmp_path):
    setup = shared_model(FOLDER + "arm26_Setup_StaticOptimization.xml")
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path,
                             "--reserves", "10")
    assert code == 0, err
    from muscleopt.forces.setup import read_static_optimization_setup, static_optimization

    sharing = static_optimization(read_static_optimization_setup(setup), reserves=10.0)
    assert sharing.actuators == ("r_shoulder_elev_reserve", "r_elbow_flex_reserve")
    assert list(muscle_groups(sharing)) == ["all muscles", "actuators"]


def test_activation_figure_draws_the_activations_and_marks_infeasible_frames():
    sharing = synthetic_sharing()
    figure = activation_figure(sharing)
    *panels, missing_panel = figure.axes
    assert [axes.get_title(loc="left") for axes in panels] == list(muscle_groups(sharing))
    drawn = {}
    for axes in panels:
        lines = muscle_lines(axes)
        drawn.update(lines)
        # Each panel's legend names exactly its muscles (plus the shading).
        legend = [text.get_text() for text in axes.get_legend().get_texts()]
        assert legend == list(lines) + ["infeasible frames"]
    assert set(drawn) == set(sharing.muscles)
    for m, name in enumerate(sharing.muscles):
        np.testing.assert_array_equal(drawn[name].get_xdata(), sharing.time)
        np.testing.assert_array_equal(drawn[name].get_ydata(), sharing.activations[:, m])
    # Frames 3-4 and 8 shaded: two bands from half-way to the neighbours.
    step = sharing.time[1] - sharing.time[0]
    bands = sorted({tuple(np.round(patch.get_path().get_extents(patch.get_patch_transform()
                                                                  ).intervalx, 12))
                    for patch in panels[0].patches if patch.get_gid() == "infeasible"})
    expected = [(sharing.time[3] - step / 2, sharing.time[4] + step / 2),
                (sharing.time[8] - step / 2, sharing.time[8] + step / 2)]
    np.testing.assert_allclose(bands, expected, atol=1e-12)
    # The missing moment, at the infeasible frames only, for the one coordinate missing it.
    (line,) = [line for line in missing_panel.get_lines() if line.get_gid()]
    assert line.get_gid() == "missing:knee_angle"
    values = line.get_ydata()
    np.testing.assert_array_equal(values[~sharing.feasible], [4.0, -2.5, 7.0])
    assert np.isnan(values[sharing.feasible]).all()
    assert "3 infeasible" in figure.get_suptitle()


def test_force_figure_draws_the_forces_and_no_missing_panel_when_feasible():
    sharing = synthetic_sharing(infeasible=())
    figure = force_figure(sharing)
    assert len(figure.axes) == 3 and "infeasible" not in figure.get_suptitle()
    for axes in figure.axes:
        for name, line in muscle_lines(axes).items():
            np.testing.assert_array_equal(line.get_ydata(),
                                          sharing.forces[:, sharing.muscles.index(name)])
        assert axes.get_ylim()[0] == 0.0 and axes.get_ylabel() == "force [N]"
        assert not [p for p in axes.patches if p.get_gid() == "infeasible"]
    assert [name for name, _ in figures(sharing)] == ["activations.png", "forces.png"]


def test_forty_muscles_have_legible_legends():
    """Every legend fits beside its panel, inside the figure: no label
    overlaps another (within a legend or across panels), none is cut off."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    sharing = synthetic_sharing(muscles=40, frames=30)
    figure = activation_figure(sharing)
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    renderer = canvas.get_renderer()
    page = figure.bbox
    legends = []
    for axes in figure.axes[:-1]:
        texts = axes.get_legend().get_texts()
        boxes = [text.get_window_extent(renderer) for text in texts]
        assert len(boxes) <= 15  # 40 muscles over 3 panels
        for i, first in enumerate(boxes):  # in rows and columns, none over another
            for second in boxes[i + 1:]:
                assert (min(first.x1, second.x1) - max(first.x0, second.x0) <= 0.5
                        or min(first.y1, second.y1) - max(first.y0, second.y0) <= 0.5)
        assert min(box.height for box in boxes) >= 8  # pixels: readable at 100 dpi
        legend = axes.get_legend().get_window_extent(renderer)
        assert page.x0 <= legend.x0 and legend.x1 <= page.x1
        assert page.y0 <= legend.y0 and legend.y1 <= page.y1
        assert legend.x0 >= axes.get_window_extent(renderer).x1  # beside, not over the lines
        legends.append(legend)
    for upper, lower in zip(legends, legends[1:]):
        assert upper.y0 >= lower.y1
    assert png_bytes(figure)[:8] == b"\x89PNG\r\n\x1a\n"


def test_forces_command_plots(capsys, tmp_path, monkeypatch):
    import matplotlib.image

    setup = shared_model(FOLDER + "arm26_Setup_StaticOptimization.xml")
    plots = tmp_path / "figures"
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path,
                             "--plots", plots)
    assert code == 0, err
    assert "2 figures in" in out
    assert sorted(p.name for p in plots.iterdir()) == ["activations.png", "forces.png"]
    for name in ("activations.png", "forces.png"):
        image = matplotlib.image.imread(io.BytesIO((plots / name).read_bytes()), format="png")
        assert image.shape[0] > 200 and image.shape[1] > 600
        # Not a blank canvas: lines in six colours drawn.
        assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 50
    # The figure draws what the .sto file holds.
    from muscleopt.forces.setup import read_static_optimization_setup, static_optimization

    sharing = static_optimization(read_static_optimization_setup(setup))
    written = read_motion(tmp_path / "arm26_StaticOptimization_activation.sto")
    lines = muscle_lines(activation_figure(sharing).axes[0])
    assert list(lines) == ["TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"]
    for name, line in lines.items():
        np.testing.assert_allclose(line.get_ydata(), written.column(name), rtol=0, atol=1e-15)

    # Existing figures are refused before any work, nothing rewritten (the
    # .sto files go elsewhere and must not appear either).
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    before = (plots / "forces.png").stat().st_mtime_ns
    import muscleopt.forces.setup as setup_module

    with monkeypatch.context() as patch:
        patch.setattr(setup_module, "static_optimization",
                      lambda *args: pytest.fail("the work ran before the outputs were checked"))
        code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", elsewhere,
                                 "--plots", plots)
    assert code == 2 and "forces.png" not in out and err.count("\n") == 1
    assert "activations.png: exists (use --force to overwrite)" in err
    assert list(elsewhere.iterdir()) == [] and (plots / "forces.png").stat().st_mtime_ns == before
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", elsewhere,
                             "--plots", plots, "--force")
    assert code == 0, err
    assert (plots / "forces.png").stat().st_mtime_ns != before


@pytest.mark.parametrize("case", ["file", "no parent"])
def test_forces_command_refuses_bad_plot_folders(capsys, tmp_path, case):
    setup = shared_model(FOLDER + "arm26_Setup_StaticOptimization.xml")
    if case == "file":
        target = tmp_path / "figures"
        target.write_text("not a folder")
        message = "--plots must be a folder"
    else:
        target = tmp_path / "missing" / "figures"
        message = "does not exist"
    code, _, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path,
                           "--plots", target)
    assert code == 2 and message in err and err.count("\n") == 1, err
    assert list(tmp_path.glob("*.sto")) == [] and not (tmp_path / "missing").exists()


def test_weak_muscles_warn_and_shade_the_frames_they_cannot_balance(capsys, tmp_path):
    """arm26 with every muscle 8 times weaker: the frames it cannot balance
    are warned about (naming only the coordinates that miss a moment) and
    shaded in both figures."""
    import re

    model = shared_model("opensim-models/arm26.osim")
    motion = shared_model(FOLDER + "arm26_InverseKinematics.mot")
    weak = re.sub(r"<max_isometric_force>\s*([0-9.eE+-]+)\s*</max_isometric_force>",
                  lambda m: f"<max_isometric_force>{float(m.group(1)) / 8!r}"
                            "</max_isometric_force>", model.read_text())
    (tmp_path / "weak.osim").write_text(weak)
    setup = tmp_path / "weak_Setup.xml"
    setup.write_text(
        "<OpenSimDocument Version='40000'><AnalyzeTool name='weak'>"
        "<model_file>weak.osim</model_file>"
        f"<coordinates_file>{motion}</coordinates_file>"
        "<initial_time>0.25</initial_time><final_time>0.75</final_time>"
        "<lowpass_cutoff_frequency_for_coordinates>6</lowpass_cutoff_frequency_for_coordinates>"
        "<AnalysisSet><objects><StaticOptimization name='StaticOptimization'>"
        "<activation_exponent>2</activation_exponent></StaticOptimization></objects>"
        "</AnalysisSet></AnalyzeTool></OpenSimDocument>\n")
    plots = tmp_path / "figures"
    code, out, err = run_cli(capsys, "forces", "--setup", setup, "--results-dir", tmp_path,
                             "--plots", plots)
    assert code == 0, err
    from muscleopt.forces.setup import read_static_optimization_setup, static_optimization

    sharing = static_optimization(read_static_optimization_setup(setup))
    count = len(sharing.infeasible_frames)
    assert 0 < count < len(sharing.time)
    assert f"61 frames, {count} infeasible" in out
    warnings = [line for line in err.splitlines() if line.startswith("warning: t = ")]
    assert len(warnings) == count
    mask = sharing.missing_mask()
    for line, f in zip(warnings, sharing.infeasible_frames):
        named = [part.split()[0] for part in line.split("missing ", 1)[1].split(", ")]
        assert named == [c for c, shown in zip(sharing.coordinates, mask[f]) if shown]
        for c, value in zip(sharing.coordinates, sharing.missing_moment[f]):
            if c in named:
                assert f"{c} {value:.6g}" in line
    for figure in (activation_figure(sharing), force_figure(sharing)):
        bands = [p for p in figure.axes[0].patches if p.get_gid() == "infeasible"]
        assert bands and f"{count} infeasible" in figure.get_suptitle()


def test_small_activations_are_not_squashed_and_the_first_colours_differ():
    """An axis from 0 to the data's top (not to 1 when every activation is
    below 0.2), and the first six line colours far apart (arm26's TRIlong and
    TRImed were alike)."""
    import matplotlib.colors

    from muscleopt.forces.plots import LINE_COLOURS

    sharing = synthetic_sharing(muscles=6)
    sharing.activations[:] = np.clip(sharing.activations, 0.0, 0.19)
    axes = activation_figure(sharing).axes[0]
    assert axes.get_ylim()[0] == 0.0 and axes.get_ylim()[1] < 0.25
    rgb = np.array([matplotlib.colors.to_rgb(c) for c in LINE_COLOURS[:6]])
    distance = np.linalg.norm(rgb[:, None] - rgb[None], axis=2)[np.triu_indices(6, 1)]
    assert distance.min() > 0.29
    # The first three (arm26's triceps heads) not two blue-greens.
    assert rgb[:3, 1].max() - rgb[:3, 1].min() > 0.15 and "#009E73" not in LINE_COLOURS[:3]
