"""The learner's caches of values recomputed from their keys stay bounded."""

import numpy as np

from rpdhmm import learner


def test_a_cache_empties_before_it_passes_its_byte_budget(monkeypatch):
    monkeypatch.setattr(learner, "_CACHE_BYTES", 10_000)
    c = learner._Cache()
    big = np.zeros(500)  # 4,000 bytes
    c.put(b"a", big)
    c.put(b"b", big)
    assert set(c) == {b"a", b"b"} and c.nbytes == 8_002
    c.put(b"c", big)  # would pass 10,000: emptied first
    assert set(c) == {b"c"} and c.nbytes == 4_001
    monkeypatch.setattr(learner, "_CACHE_ENTRIES", 2)
    c.put((b"d", b"e"), (big, None))
    assert len(c) == 2
    c.put(b"f", 1.0)
    assert set(c) == {b"f"}


def test_the_learners_scores_follow_a_model_edited_in_place():
    from rpdhmm.hmm import LeftToRightHMM

    rng = np.random.default_rng(0)
    seqs = [np.cumsum(rng.normal(size=(40, 6)), axis=0) for _ in range(3)]
    m = LeftToRightHMM(4, "full", n_threads=1).fit(np.concatenate(seqs), [40] * 3)
    before = learner.RPDHMM_BACKEND.scores(m, seqs)
    m.means_[0] += 5.0  # the same array, other values
    after = learner.RPDHMM_BACKEND.scores(m, seqs)
    np.testing.assert_array_equal(after, m.score_sequences(np.concatenate(seqs), [40] * 3))
    assert not np.array_equal(before, after)


def test_a_copied_fit_is_a_deep_copy_with_every_field():
    """learner._copy_fit gives what copy.deepcopy gives, EM result included
    (its log_space_esteps too), sharing no array with the original."""
    import copy
    import dataclasses

    from rpdhmm.hmm import EMResult, LeftToRightHMM

    rng = np.random.default_rng(1)
    seqs = [np.cumsum(rng.normal(size=(40, 6)), axis=0) for _ in range(3)]
    m = LeftToRightHMM(4, "full", n_threads=1).fit(np.concatenate(seqs), [40] * 3)
    m.em_result_ = dataclasses.replace(m.em_result_, log_space_esteps=7)
    a, b = learner._copy_fit(m), copy.deepcopy(m)
    assert a.__dict__.keys() == b.__dict__.keys()
    for k, v in b.__dict__.items():
        w = a.__dict__[k]
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(w, v)
            assert w is not m.__dict__[k]
        elif isinstance(v, EMResult):
            assert dataclasses.astuple(w)[1:] == dataclasses.astuple(v)[1:] == (
                m.em_result_.n_iter, m.em_result_.converged, 7)
            np.testing.assert_array_equal(w.log_likelihoods, v.log_likelihoods)
        else:
            assert w == v
