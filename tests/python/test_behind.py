"""rpdhmm.experiments.behind: the demonstrator's rows over many seeds,
reach_target's folds and the RoboTasks folds, with their figures."""

from __future__ import annotations

import numpy as np
import pytest

from rpdhmm.experiments import figures
from rpdhmm.experiments.behind import (
    RPDHMM,
    RoboTaskFolds,
    _fold,
    best_peer,
    format_folds,
    format_robottasks,
    format_seeds,
    run_robottasks,
    run_seeds,
)
from rpdhmm.experiments.harness import (
    DEFAULT_PEERS,
    DEFAULT_POSE_PEERS,
    RpdhmmMethod,
    demonstrator_experiment,
    pose_leave_one_out,
)


@pytest.fixture(scope="module")
def two_seeds():
    return run_seeds(2, verbs=("put-down", "move-away"))


def test_run_seeds_pools_every_seeds_test_placements(two_seeds):
    res = two_seeds
    assert list(res.rows) == ["put-down", "move-away"]
    assert list(res.rows["put-down"]) == [RPDHMM, *DEFAULT_PEERS]
    # seed 1's placements follow seed 0's, each as the single-seed experiment gives them
    seed1 = demonstrator_experiment(RpdhmmMethod, seed=1, verbs=("put-down",))["put-down"]
    got = res.rows["put-down"][RPDHMM]
    assert len(got) == 10
    np.testing.assert_array_equal(got[5:], seed1.errors)


def test_format_seeds_names_the_best_peer_and_the_paired_difference(two_seeds):
    text = format_seeds(two_seeds)
    row = next(ln for ln in text.splitlines() if ln.startswith("| move-away |"))
    best = best_peer(two_seeds.rows["move-away"])
    assert best in DEFAULT_PEERS and f"| {best} |" in row
    diff = np.subtract(two_seeds.rows["move-away"][RPDHMM], two_seeds.rows["move-away"][best])
    assert f"{diff.mean():+.2f} ±" in row
    assert "seeds 0-1: 10 test placements" in text


def test_run_seeds_refuses_no_seeds():
    with pytest.raises(ValueError, match="seeds >= 1, got 0"):
        run_seeds(0)


def test_seed_errors_draws_a_bar_per_method_and_verb(two_seeds):
    fig = figures.seed_errors(two_seeds.rows)
    (ax,) = fig.axes
    assert len(ax.patches) == 2 * (1 + len(DEFAULT_PEERS))
    with pytest.raises(ValueError, match="at least one verb"):
        figures.seed_errors({})


@pytest.mark.shared_data
def test_a_reach_target_fold_and_its_figure(shared_data_dir, tmp_path):
    fold = _fold(str(shared_data_dir), 0, "easy", 0)
    assert fold.type in ("C1", "C2") and set(fold.D) == {RPDHMM, "TP-GMM"}
    assert all(np.isfinite(v) and v > 0 for v in fold.D.values())
    text = format_folds([fold])
    assert f"| {fold.held_out} | {fold.type} | {fold.start_frame_axes} |" in text
    fig = figures.held_out_generations([fold.panel])
    path = figures.save(fig, tmp_path / "f.png")
    assert path.stat().st_size > 10_000
    with pytest.raises(ValueError, match="at least one panel"):
        figures.held_out_generations([])


def test_format_robottasks_pairs_the_folds():
    rows = {"openbox": {RPDHMM: [1.0, 2.0, 4.0], "TP-GMM": [2.0, 2.0, 2.0],
                        "mean": [3.0, 5.0, 4.0]}}
    text = format_robottasks(RoboTaskFolds(rows, 1.5))
    assert "3 folds per task" in text and text.endswith("1.5 s.")
    row = next(ln for ln in text.splitlines() if ln.startswith("| openbox |"))
    # the best peer is TP-GMM (mean 2.00): differences -1, 0, +2 -> +0.33 ± 0.88
    assert "| TP-GMM | +0.33 ± 0.88 | +0.4 |" in row
    assert "| 2.33 ± 0.88 |" in row


@pytest.mark.shared_data
def test_robottask_folds_and_their_figure(shared_data_dir, tmp_path):
    from rpdhmm.experiments.baselines import MeanMethod
    from rpdhmm.experiments.robottasks import load_robottask

    res = run_robottasks(shared_data_dir, tasks=("bottle2shelf",))
    assert list(res.rows) == ["bottle2shelf"]
    assert list(res.rows["bottle2shelf"]) == [RPDHMM, *DEFAULT_POSE_PEERS]
    assert all(len(e) == 9 and np.all(np.isfinite(e)) for e in res.rows["bottle2shelf"].values())
    # the folds are pose_leave_one_out's, in the order of the demonstrations
    task = load_robottask("bottle2shelf", shared_data_dir, placement="easy", seed=0)
    np.testing.assert_array_equal(res.rows["bottle2shelf"]["mean"],
                                  pose_leave_one_out(task, MeanMethod).position_errors)
    assert "| bottle2shelf |" in format_robottasks(res)
    fig = figures.paired_differences(res.rows, RPDHMM, unit="mm")
    assert fig.axes[0].get_ylabel() == "rpdhmm D − best peer D [mm]"
    assert figures.save(fig, tmp_path / "t.png").stat().st_size > 10_000


def test_paired_differences_marks_the_folds_and_refuses_what_it_cannot_pair():
    rows = {"a": {RPDHMM: [1.0, 2.0, 4.0], "TP-GMM": [2.0, 2.0, 2.0], "mean": [3.0, 5.0, 4.0]}}
    fig = figures.paired_differences(rows, RPDHMM)
    (ax,) = fig.axes
    dots = next(ln for ln in ax.lines if len(ln.get_ydata()) == 3)
    np.testing.assert_allclose(dots.get_ydata(), [-1.0, 0.0, 2.0])  # against TP-GMM
    assert [t.get_text() for t in ax.get_xticklabels()] == ["a\nvs TP-GMM"]
    with pytest.raises(ValueError, match="at least one row"):
        figures.paired_differences({}, RPDHMM)
    with pytest.raises(ValueError, match=r"row 'a': expected 'rpdhmm' and at least one other"):
        figures.paired_differences({"a": {RPDHMM: [1.0]}}, RPDHMM)
    with pytest.raises(ValueError, match=r"row 'a': expected the same number .* got "
                                         r"\{'rpdhmm': 2, 'mean': 1\}"):
        figures.paired_differences({"a": {RPDHMM: [1.0, 2.0], "mean": [1.0]}}, RPDHMM)


def test_the_paired_table_of_equal_values_has_no_ratio():
    rows = {"a": {RPDHMM: [1.0, 2.0], "mean": [1.0, 2.0]}}
    row = next(ln for ln in format_robottasks(RoboTaskFolds(rows, 0.1)).splitlines()
               if ln.startswith("| a |"))
    assert row.endswith("| mean | +0.00 ± 0.00 | — |")
