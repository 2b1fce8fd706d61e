"""The library's plots of 3-D results (rpdhmm.plotting); the 2-D plots are
checked with the report's figures in test_report.py."""

from __future__ import annotations

import os

import numpy as np
import pytest

import rpdhmm
from rpdhmm import plotting

pytest.importorskip("matplotlib")
import figure_checks

from rpdhmm.experiments.demonstrator import make_experiment


def _band(ax):
    return [a for a in (*ax.patches, *ax.collections) if a.get_label().startswith("1-σ band")]


def _straight_3d(T: int = 30):
    x = np.column_stack([np.linspace(0.1, 0.5, T), np.full(T, -0.2), np.full(T, 0.3)])
    sigma = np.array([0.01, 0.02, 0.04])
    cov = np.tile(np.diag(sigma**2), (T, 1, 1))
    samples = x[None] + np.array([[0.0, 0.01, -0.01]])[:, None, :]
    g = rpdhmm.Generated(x, cov, samples, verb="slide")
    scene = rpdhmm.Scene({"cup": x[0], "box": [0.3, 0.1, 0.0]}, [0.3, 0.0, 0.2])
    return g, scene, sigma



def _check_png(path):
    """A PNG was written (kept in $RPDHMM_KEEP_FIGURES when set, to look at)."""
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if os.environ.get("RPDHMM_KEEP_FIGURES"):
        import shutil

        shutil.copy(path, os.environ["RPDHMM_KEEP_FIGURES"])

def test_a_3d_trajectory_is_drawn_in_three_orthographic_views():
    g, scene, sigma = _straight_3d()
    fig = figure_checks.render(plotting.generated_trajectory(scene, g, "cup", "box"))
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == [v[0] for v in plotting.VIEWS_3D]
    assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in panels] == [
        ("x", "y"), ("x", "z (up)"), ("y", "z (up)")]
    for ax, (_, (i, j)) in zip(panels, plotting.VIEWS_3D):
        (band,) = _band(ax)
        assert band.get_label() == f"1-σ band (largest σ {max(sigma[i], sigma[j]):.3g})"
        ext = band.get_window_extent().transformed(ax.transData.inverted())
        # the band is the projected 1-σ ellipse: its half-height is the σ of the
        # vertical axis of the view, at the path's constant coordinate there
        assert (ext.y1 - ext.y0) / 2 == pytest.approx(sigma[j], rel=0.02)
        assert (ext.y0 + ext.y1) / 2 == pytest.approx(g.trajectory[0, j], abs=1e-3)
        if i == 0:  # the path runs along x: the band reaches σ_x past its ends
            assert ext.x0 == pytest.approx(g.trajectory[0, 0] - sigma[0], rel=0.02)
        # every object is drawn at its projected position
        drawn = {tuple(np.round(line.get_xydata()[0], 9)) for line in ax.lines
                 if line.get_marker() == "s"}
        for pos in scene.objects.values():
            assert tuple(np.round(np.asarray(pos)[[i, j]], 9)) in drawn
    assert figure_checks.untrue_legend_entries(fig) == []
    labels = figure_checks.legend_labels(fig)
    assert labels[0] == "slide (mean)" and "1 samples" in labels
    assert "1-σ band (largest σ 0.02)" in labels  # the top view's
    assert "px" not in " ".join(labels)
    assert "slide: trajector cup, reference box (30 frames)" in figure_checks.titles(fig)


@pytest.mark.parametrize("m", [1, 4])
def test_other_dimensions_are_refused(m):
    T = 5
    g = rpdhmm.Generated(np.zeros((T, m)), np.zeros((T, m, m)), np.zeros((0, T, m)))
    scene = rpdhmm.Scene({"cup": np.zeros(2)})
    with pytest.raises(ValueError, match=r"rpdhmm.plotting.generated_trajectory: argument 'g': "
                       rf"expected a 2-D or 3-D trajectory, got m = {m}"):
        plotting.generated_trajectory(scene, g, "cup")


def test_a_scene_of_another_dimension_is_refused():
    g, _, _ = _straight_3d()
    with pytest.raises(ValueError, match=r"argument 'scene': expected a 3-D scene like the "
                       r"trajectory, got m = 2"):
        plotting.generated_trajectory(rpdhmm.Scene({"cup": [1.0, 2.0]}), g, "cup")


def _lift(demo: rpdhmm.Demonstration, depth: float) -> rpdhmm.Demonstration:
    """The 2-D demonstration stood up in 3-D: image x lateral, image y up,
    at ``depth`` in front of the camera."""
    def up(p):
        p = np.asarray(p, dtype=float)
        return np.stack([p[..., 0], np.full(p.shape[:-1], depth), p[..., 1]], axis=-1)

    scene = rpdhmm.Scene({k: up(v) for k, v in demo.scene.objects.items()}, up(demo.scene.center))
    return rpdhmm.Demonstration(demo.verb, demo.trajector, up(demo.trajectory), scene,
                                id=demo.id)


def test_a_3d_model_generates_and_plots_from_the_command_line(tmp_path, capsys):
    from rpdhmm import cli

    rng = np.random.default_rng(3)
    demos = [_lift(d, float(rng.uniform(-20, 20)))
             for d in make_experiment(0).training(4) if d.verb == "place-on"]
    models, reports = rpdhmm.learn(demos, executor="serial")
    assert reports["place-on"].chosen_type in ("C1", "C2")  # a landmark verb
    rpdhmm.Model(models).save(tmp_path / "m.json")
    test = demos[0]
    rpdhmm.save_scene(tmp_path / "scene.json", test.scene)
    landmark = reports["place-on"].references[0]
    code = cli.main(["generate", str(tmp_path / "m.json"), "--scene", str(tmp_path / "scene.json"),
                     "--verb", "place-on", "--trajector", test.trajector, "--reference",
                     landmark, "-o", str(tmp_path / "t.csv"), "--plot", str(tmp_path / "t.png")])
    _, err = capsys.readouterr()
    assert code == 0, err
    _check_png(tmp_path / "t.png")
    traj = rpdhmm.read_trajectory_csv(tmp_path / "t.csv")
    assert traj.shape[1] == 3
    # place-on ends on top of the landmark where the demonstration ended, in its plane
    assert np.linalg.norm(traj[-1] - test.trajectory[-1]) < 8.0
    assert abs(traj[-1, 1] - test.scene[landmark][1]) < 1e-6


def test_a_3d_trajectory_with_clearance_draws_the_obstacles_and_via_points():
    """Under conditions the three views draw what the 2-D plot draws: each
    obstacle's ball as its circle (the projected centre, the radius), the
    via-points at their projected positions and the path without conditions;
    an obstacle of two coordinates only where both axes are its own."""
    from matplotlib.patches import Circle

    g, scene, _ = _straight_3d()
    free = rpdhmm.Generated(g.trajectory + [0.0, 0.0, -0.05], g.covariance, g.samples[:0])
    ball = rpdhmm.Obstacle([0.3, -0.15, 0.27], 0.04, name="box")
    post = rpdhmm.Obstacle([0.45, -0.3], 0.02, name="post")  # x, y only: a vertical post
    via = [rpdhmm.ViaPoint(10, [0.2, -0.18, 0.31]), rpdhmm.ViaPoint(-3, velocity=[0.0] * 3)]
    fig = figure_checks.render(plotting.generated_trajectory(
        scene, g, "cup", "box", free=free, obstacles=[ball, post], via=via))
    panels = [ax for ax in fig.axes if ax.get_visible()]
    for ax, (name, (i, j)) in zip(panels, plotting.VIEWS_3D):
        circles = [p for p in ax.patches if isinstance(p, Circle)]
        want = [(ball.center[[i, j]], ball.radius)]
        if j < 2:
            want.append((post.center[[i, j]], post.radius))
        assert len(circles) == len(want), name
        for c, (centre, r) in zip(circles, want):
            np.testing.assert_allclose(c.center, centre, atol=1e-12)
            assert c.radius == r and figure_checks.is_drawn(c, ax)
        # the via-point with a position, not the one with only a velocity
        crosses = [line for line in ax.lines if line.get_marker() == "x"]
        assert len(crosses) == 1
        np.testing.assert_allclose(crosses[0].get_xydata()[0], np.asarray(via[0].position)[[i, j]])
        (dashed,) = [line for line in ax.lines if line.get_linestyle() == "--"]
        np.testing.assert_allclose(dashed.get_xydata(), free.trajectory[:, [i, j]])
        # the limits take the circles in
        lo, hi = ball.center[[i, j]] - ball.radius, ball.center[[i, j]] + ball.radius
        assert ax.get_xlim()[0] <= lo[0] and ax.get_xlim()[1] >= hi[0]
        assert ax.get_ylim()[0] <= lo[1] and ax.get_ylim()[1] >= hi[1]
    labels = figure_checks.legend_labels(fig)
    for entry in ("clearance", "without conditions", "via-points"):
        assert labels.count(entry) == 1, labels
    assert labels[0] == "slide (mean)"
    assert figure_checks.untrue_legend_entries(fig) == []


def test_generate_plots_a_3d_path_with_clearance_and_via_points(tmp_path, capsys):
    """``generate --plot`` with --clearance and --via on a 3-D model: the
    figure is written, and the path keeps the radius from the other objects."""
    from rpdhmm import cli

    rng = np.random.default_rng(3)
    demos = [_lift(d, float(rng.uniform(-20, 20)))
             for d in make_experiment(0).training(4) if d.verb == "jump-over"]
    models, reports = rpdhmm.learn(demos, executor="serial")
    rpdhmm.Model(models).save(tmp_path / "m.json")
    test = demos[0]
    landmark = reports["jump-over"].references[0]
    free = models["jump-over"].generate(test.scene, test.trajector, landmark)
    T = len(free.trajectory)
    objects = dict(test.scene.objects)
    objects["blocker"] = free.trajectory[T // 2] + [3.0, 0.0, -6.0]  # in the path's plane
    scene = rpdhmm.Scene(objects, center=test.scene.center)
    rpdhmm.save_scene(tmp_path / "scene.json", scene)
    via = free.trajectory[T // 5] + [0.0, 0.0, 6.0]
    radius = 15.0
    code = cli.main(["generate", str(tmp_path / "m.json"), "--scene", str(tmp_path / "scene.json"),
                     "--verb", "jump-over", "--trajector", test.trajector, "--reference",
                     landmark, "--clearance", str(radius),
                     "--via", f"{T // 5}:" + ",".join(repr(float(v)) for v in via),
                     "-o", str(tmp_path / "t.csv"), "--plot", str(tmp_path / "t.png")])
    _, err = capsys.readouterr()
    assert code == 0, err
    _check_png(tmp_path / "t.png")
    traj = rpdhmm.read_trajectory_csv(tmp_path / "t.csv")
    np.testing.assert_allclose(traj[T // 5], via, atol=1e-6)
    for k, x in objects.items():
        if k not in (test.trajector, landmark):
            assert np.linalg.norm(traj - np.asarray(x), axis=1).min() >= radius - 1e-6, k
    # the blocker was in the way
    assert np.linalg.norm(free.trajectory - objects["blocker"], axis=1).min() < radius
