"""rpdhmm.experiments.behind: the demonstrator's rows over many seeds and
reach_target's folds, with their figures."""

from __future__ import annotations

import numpy as np
import pytest

from rpdhmm.experiments import figures
from rpdhmm.experiments.behind import (
    RPDHMM,
    _fold,
    best_peer,
    format_folds,
    format_seeds,
    run_seeds,
)
from rpdhmm.experiments.harness import DEFAULT_PEERS, RpdhmmMethod, demonstrator_experiment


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
