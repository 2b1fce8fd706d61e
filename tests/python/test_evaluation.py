import numpy as np
import pytest

from rpdhmm.evaluation import generation_error, resample


def test_resample_keeps_end_points_and_lines():
    x = np.column_stack([np.linspace(0, 10, 11), np.linspace(5, -5, 11)])
    y = resample(x, 21)
    np.testing.assert_allclose(y[[0, -1]], x[[0, -1]])
    np.testing.assert_allclose(y[:, 0], np.linspace(0, 10, 21), atol=1e-12)


def test_generation_error_is_mean_euclidean_distance():
    demo = np.zeros((4, 2))
    gen = np.array([[3.0, 4.0]] * 4)
    assert generation_error(demo, gen) == pytest.approx(5.0)
    assert generation_error(demo, demo) == 0.0


def test_generation_error_resamples_the_generated_trajectory():
    demo = np.column_stack([np.linspace(0, 1, 50), np.zeros(50)])
    gen = np.column_stack([np.linspace(0, 1, 7), np.zeros(7)])
    assert generation_error(demo, gen) == pytest.approx(0.0, abs=1e-12)


def test_generation_error_refuses_mismatched_dimensions():
    with pytest.raises(ValueError, match="argument 'generated'"):
        generation_error(np.zeros((5, 2)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="n_frames"):
        resample(np.zeros((5, 2)), 0)
