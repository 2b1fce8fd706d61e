"""Left-to-right Gaussian HMMs over feature frames (paper eq. 8-9).

Each verb is modelled by an N-state left-to-right HMM whose states emit one
Gaussian over the feature frame ``ξ_t`` (eq. 3; 3m entries, any D works).

Topology
    The path starts in state 1 (``startprob_ = (1, 0, ..., 0)``); from state i
    it may stay, move to i+1 or, with ``allow_skip``, jump to i+2; the last state
    only loops. Zeros of ``transmat_`` stay zero under EM. With
    ``end_in_last_state=True`` (the default) every likelihood, posterior and
    alignment counts only the paths that are in state N at the last frame:
    the score is ``log P(X, q_T = N | λ)``, without an exit probability. A
    sequence must then have enough frames to reach state N: N frames without
    skips, ``1 + N // 2`` with skips. With ``end_in_last_state=False`` paths may
    end anywhere (hmmlearn's convention).

Several sequences
    Always one concatenated ``X`` of shape ``(sum(lengths), D)`` and the
    ``lengths``; no padding. Sequences run in parallel (``n_threads``) with the
    GIL released; results do not depend on the number of threads.

Training (Baum-Welch)
    Initialised by uniform temporal segmentation (frame t of a T-frame
    sequence starts in state ``floor(t N / T)``), never by k-means, which leaves
    left-to-right states empty. The covariance floor is relative to each
    feature's variance over all training frames, ``v``: after every M-step,
    with ``S = diag(sqrt(v))``, the eigenvalues of ``S⁻¹ Σ_i S⁻¹`` are raised to at
    least ``covar_floor`` (for diagonal covariances, ``Σ_i[d, d] ≥ covar_floor
    · v[d]``). A covariance that already satisfies it is left unchanged. The
    floor is the constrained maximiser of the M-step, so the log-likelihood
    still never decreases, and every covariance stays positive definite even
    with 2 sequences and 18 states. A state with (almost) no occupancy keeps
    its parameters. Convergence is reported, not raised: ``em_result_``.

Generation state sequence (eq. 9)
    ``durations_`` holds the mean Viterbi duration of each state over the
    training sequences; :meth:`LeftToRightHMM.state_sequence` expands the
    rounded durations into ``q = (1, ..., 1, 2, ..., N, ..., N)``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from os import PathLike
from typing import Any, Union

import numpy as np

from . import _core
from ._inputs import InputFileError, loads_json, read_npz
from ._io import atomic_write
from ._validation import as_array, check_positive_int, fail

__all__ = ["FORMAT_VERSION", "EMResult", "LeftToRightHMM"]

#: Version of the file format written by :meth:`LeftToRightHMM.save`.
FORMAT_VERSION = 1
_FORMAT_NAME = "rpdhmm.LeftToRightHMM"
_PARAM_NAMES = (
    "n_states",
    "covariance_type",
    "allow_skip",
    "end_in_last_state",
    "n_iter",
    "tol",
    "covar_floor",
    "n_threads",
    "warm_start",
)
_COVARIANCE_TYPES = ("full", "diag")

PathType = Union[str, "PathLike[str]"]


@dataclass(frozen=True)
class EMResult:
    """Outcome of Baum-Welch.

    ``log_likelihoods[k]`` is the total log-likelihood of the training data
    under the parameters after k M-steps (k = 0: the initial parameters); the
    last entry is that of the fitted model. ``n_iter`` M-steps were done;
    ``converged`` tells whether the gain fell below ``tol`` nats per frame
    before ``n_iter`` was reached. ``log_space_esteps`` counts the sequence
    E-steps (one per sequence and pass, the passes of ``log_likelihoods``;
    for a :meth:`LeftToRightHMM.leave_one_out` model also the shared E-step
    of the other sequences) on which the scaled forward-backward did not
    stand and log space was used: long sequences, data far from the model
    (0 for a model read from a file that predates the count).
    """

    log_likelihoods: np.ndarray
    n_iter: int
    converged: bool
    log_space_esteps: int = 0


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"[:200]


def _check_tol(tol: Any, function: str) -> float:
    """An EM tolerance in nats per frame: a real number, -inf allowed, not NaN or +inf."""
    if isinstance(tol, (bool, np.bool_)) or not isinstance(
            tol, (int, float, np.integer, np.floating)):
        fail(function, "tol", "a real number", _describe(tol), TypeError)
    if np.isnan(tol) or tol == np.inf:
        fail(function, "tol", "a number (or -inf to run all iterations)", str(tol))
    return float(tol)


class LeftToRightHMM:
    """Left-to-right Gaussian HMM trained by EM (paper eq. 8), see the module doc.

    Parameters
    ----------
    n_states : int
        Number of states N >= 1.
    covariance_type : {"full", "diag"}
        Full or diagonal state covariances.
    allow_skip : bool
        Allow the transition i -> i+2.
    end_in_last_state : bool
        Count only the paths that end in state N.
    n_iter : int
        Maximum number of EM iterations (M-steps); 0 keeps the initial model.
    tol : float
        Stop when the log-likelihood gains less than ``tol`` nats per frame;
        ``-inf`` runs all ``n_iter`` iterations.
    covar_floor : float
        Covariance floor relative to each feature's global variance (>= 0).
    n_threads : int
        Threads over sequences (>= 1, or -1 for every core).
    warm_start : bool
        When already fitted, :meth:`fit` starts from the current parameters.

    Attributes (after :meth:`fit`)
    ------------------------------
    startprob_ : (N,) always (1, 0, ..., 0).
    transmat_ : (N, N) with non-zeros only on the diagonal, the first (and
        with skips the second) superdiagonal.
    means_ : (N, D).
    covars_ : (N, D, D) for "full", (N, D) variances for "diag".
    durations_ : (N,) mean Viterbi duration of each state on the training data (eq. 9).
    em_result_ : :class:`EMResult`.
    n_features_in_ : D.
    """

    def __init__(
        self,
        n_states: int = 10,
        covariance_type: str = "full",
        *,
        allow_skip: bool = False,
        end_in_last_state: bool = True,
        n_iter: int = 100,
        tol: float = 1e-4,
        covar_floor: float = 1e-3,
        n_threads: int = 1,
        warm_start: bool = False,
    ):
        self.n_states = n_states
        self.covariance_type = covariance_type
        self.allow_skip = allow_skip
        self.end_in_last_state = end_in_last_state
        self.n_iter = n_iter
        self.tol = tol
        self.covar_floor = covar_floor
        self.n_threads = n_threads
        self.warm_start = warm_start

    # ------------------------------------------------------------ estimator API
    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters (scikit-learn convention)."""
        return {name: getattr(self, name) for name in _PARAM_NAMES}

    def set_params(self, **params: Any) -> LeftToRightHMM:
        """Set constructor parameters (scikit-learn convention)."""
        for name, value in params.items():
            if name not in _PARAM_NAMES:
                fail("LeftToRightHMM.set_params", name,
                     "one of " + ", ".join(_PARAM_NAMES), "an unknown parameter")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        defaults = LeftToRightHMM().get_params()
        args = [repr(self.n_states)]
        for name in _PARAM_NAMES[1:]:
            value = getattr(self, name)
            if value != defaults[name] or type(value) is not type(defaults[name]):
                args.append(f"{name}={value!r}")
        return f"LeftToRightHMM({', '.join(args)})"

    @classmethod
    def from_params(
        cls,
        means: Any,
        covars: Any,
        transmat: Any,
        **params: Any,
    ) -> LeftToRightHMM:
        """A model with the given parameters, ready to score, decode or warm-start.

        ``n_states`` is taken from ``means``; other constructor parameters may
        be passed by keyword. ``durations_`` is not set (it needs data).
        """
        means_arr = as_array(means, "LeftToRightHMM.from_params", "means", ndim=2)
        if means_arr.shape[0] < 1 or means_arr.shape[1] < 1:
            fail("LeftToRightHMM.from_params", "means", "an (N, D) array with N >= 1 states "
                 "and D >= 1", f"shape {means_arr.shape}")
        model = cls(n_states=int(means_arr.shape[0]), **params)
        model._set_arrays(model._check_init(
            {"means": means_arr, "covars": covars, "transmat": transmat},
            "LeftToRightHMM.from_params", means_arr.shape[1]))
        return model

    # ------------------------------------------------------------ validation
    def _settings(self, function: str) -> tuple[int, str, bool, bool]:
        n = check_positive_int(self.n_states, function, "n_states")
        if self.covariance_type not in _COVARIANCE_TYPES:
            fail(function, "covariance_type", "'full' or 'diag'", _describe(self.covariance_type))
        for name in ("allow_skip", "end_in_last_state", "warm_start"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                fail(function, name, "a bool", _describe(getattr(self, name)), TypeError)
        return n, self.covariance_type, bool(self.allow_skip), bool(self.end_in_last_state)

    def _threads(self, function: str) -> int:
        n = self.n_threads
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
            fail(function, "n_threads", "an integer >= 1 or -1 (every core)", _describe(n),
                 TypeError)
        if n == -1:
            return 0
        if n < 1:
            fail(function, "n_threads", "an integer >= 1 or -1 (every core)", str(n))
        return int(n)

    def _em_settings(self, function: str) -> tuple[int, float, float]:
        n_iter = check_positive_int(self.n_iter, function, "n_iter", minimum=0)
        tol = _check_tol(self.tol, function)
        floor = self.covar_floor
        if isinstance(floor, (bool, np.bool_)) or not isinstance(
                floor, (int, float, np.integer, np.floating)):
            fail(function, "covar_floor", "a real number", _describe(floor), TypeError)
        if not np.isfinite(floor) or floor < 0:
            fail(function, "covar_floor", "a finite number >= 0", str(floor))
        return n_iter, tol, float(floor)

    def _sequences(self, X: Any, lengths: Any, function: str, dim: int | None,
                   min_length: int) -> tuple[np.ndarray, np.ndarray]:
        X = as_array(X, function, "X", ndim=2)
        if dim is not None and X.shape[1] != dim:
            fail(function, "X", f"a (T, {dim}) array of feature frames", f"shape {X.shape}")
        if X.shape[1] < 1 or X.shape[0] < 1:
            fail(function, "X", "a (T, D) array with T >= 1 and D >= 1", f"shape {X.shape}")
        if lengths is None:
            lengths = np.array([X.shape[0]], dtype=np.int64)
        else:
            raw = np.asarray(lengths)
            if raw.dtype == object or raw.dtype.kind not in "iu":
                if (raw.dtype.kind == "f" and raw.size and np.all(np.isfinite(raw))
                        and np.all(raw == np.round(raw))):
                    raw = raw.astype(np.int64)
                else:
                    fail(function, "lengths", "an array of integer sequence lengths",
                         f"an array of dtype {raw.dtype}", TypeError)
            if raw.ndim != 1 or raw.size == 0:
                fail(function, "lengths", "a non-empty 1-D array of sequence lengths",
                     f"shape {raw.shape}")
            lengths = np.ascontiguousarray(raw, dtype=np.int64)
            if lengths.min() < 1:
                bad = int(np.argmin(lengths))
                fail(function, "lengths", "positive lengths",
                     f"length {lengths[bad]} for sequence {bad}")
            # Each length is at most len(X) first, so the int64 sum cannot
            # overflow and wrap around to len(X).
            if lengths.max() > X.shape[0]:
                bad = int(np.argmax(lengths))
                fail(function, "lengths", f"lengths that sum to len(X) = {X.shape[0]}",
                     f"length {lengths[bad]} for sequence {bad}")
            total = int(lengths.sum())
            if total != X.shape[0]:
                fail(function, "lengths", f"lengths that sum to len(X) = {X.shape[0]}",
                     f"a sum of {total}")
        if lengths.min() < min_length:
            bad = int(np.argmin(lengths))
            fail(function, "lengths",
                 f"sequences of at least {min_length} frames (a path through all "
                 f"{self.n_states} states {'with' if self.allow_skip else 'without'} skips "
                 f"must end in the last state)",
                 f"{lengths[bad]} frames in sequence {bad}")
        return X, lengths

    def _check_init(self, init: Any, function: str, dim: int,
                    kernel_check: bool = True) -> dict[str, np.ndarray]:
        n, ctype, skip, end = self._settings(function)
        if isinstance(init, LeftToRightHMM):
            init._check_fitted(function)
            init = {"means": init.means_, "covars": init.covars_, "transmat": init.transmat_}
        if not isinstance(init, Mapping):
            fail(function, "init", "a LeftToRightHMM or a mapping with means, covars, transmat",
                 _describe(init), TypeError)
        missing = [k for k in ("means", "covars", "transmat") if k not in init]
        if missing:
            fail(function, "init", "keys means, covars, transmat", f"no {', '.join(missing)}")
        means = as_array(init["means"], function, "means", ndim=2)
        if means.shape != (n, dim):
            fail(function, "means", f"shape ({n}, {dim})", f"{means.shape}")
        want = (n, dim, dim) if ctype == "full" else (n, dim)
        covars = as_array(init["covars"], function, "covars", ndim=len(want))
        if covars.shape != want:
            fail(function, "covars", f"shape {want} for covariance_type={ctype!r}",
                 f"{covars.shape}")
        transmat = as_array(init["transmat"], function, "transmat", ndim=2)
        if transmat.shape != (n, n):
            fail(function, "transmat", f"shape ({n}, {n})", f"{transmat.shape}")
        allowed = np.eye(n, dtype=bool) | np.eye(n, k=1, dtype=bool)
        if skip:
            allowed |= np.eye(n, k=2, dtype=bool)
        if np.any(transmat[~allowed] != 0):
            i, j = np.argwhere((transmat != 0) & ~allowed)[0]
            fail(function, "transmat",
                 "zeros outside the left-to-right band (stay, next"
                 + (", skip" if skip else "") + ")",
                 f"transmat[{i}, {j}] = {transmat[i, j]}")
        if "startprob" in init:
            start = as_array(init["startprob"], function, "startprob", ndim=1)
            if start.shape != (n,) or start[0] != 1.0 or np.any(start[1:] != 0):
                fail(function, "startprob", "(1, 0, ..., 0): paths start in state 1",
                     np.array2string(start, threshold=8))
        arrays = {"means": means, "covars": covars, "transmat": transmat}
        if kernel_check:  # fit() leaves the values to the EM kernel, which checks them
            _params(means, covars, transmat, ctype, skip, end).check(function)
        return arrays

    def _check_fitted(self, function: str) -> None:
        if not hasattr(self, "means_"):
            raise AttributeError(
                f"rpdhmm.{function}: this LeftToRightHMM is not fitted yet; call fit() or "
                "build it with LeftToRightHMM.from_params()")

    def _set_arrays(self, arrays: Mapping[str, np.ndarray] | _core.HmmParams) -> None:
        if isinstance(arrays, _core.HmmParams):
            arrays = {"means": arrays.means, "covars": arrays.covars,
                      "transitions": arrays.transitions}
        n = arrays["means"].shape[0]
        self.startprob_ = np.zeros(n)
        self.startprob_[0] = 1.0
        self.means_ = np.array(arrays["means"], dtype=np.float64)
        self.covars_ = np.array(arrays["covars"], dtype=np.float64)
        if "transitions" in arrays:
            self.transmat_ = _dense(np.asarray(arrays["transitions"]))
        else:
            self.transmat_ = np.array(arrays["transmat"], dtype=np.float64)
        self.n_features_in_ = int(self.means_.shape[1])

    def _set_result(self, result: _core.EmResult) -> None:
        self._set_arrays(result.params)
        self.em_result_ = EMResult(
            log_likelihoods=np.asarray(result.log_likelihoods, dtype=np.float64),
            n_iter=int(result.n_iter),
            converged=bool(result.converged),
            log_space_esteps=int(result.log_space_esteps),
        )

    def _model_args(self, function: str) -> tuple[_core.HmmParams]:
        """The fitted model as the kernels take it: a 1-tuple with its
        :class:`rpdhmm._core.HmmParams` (to unpack into a kernel call)."""
        self._check_fitted(function)
        _, ctype, skip, end = self._settings(function)
        return (_params(self.means_, self.covars_, self.transmat_, ctype, skip, end),)

    def _min_length(self) -> int:
        n, _, skip, end = self._settings("LeftToRightHMM")
        return int(_core.hmm_min_sequence_length(n, skip, end))

    # ------------------------------------------------------------ fitting
    def fit(self, X: Any, lengths: Any = None, init: Any = None, *,
            durations: bool = True) -> LeftToRightHMM:
        """Baum-Welch on the sequences of ``X`` (eq. 8 in a fixed frame).

        ``init``: initial parameters, a fitted :class:`LeftToRightHMM` or a
        mapping with ``means``, ``covars``, ``transmat`` (as the attributes).
        Without it, the current parameters with ``warm_start`` on a fitted
        model, else uniform temporal segmentation (every sequence needs at
        least ``n_states`` frames). The floor is applied after every M-step.
        ``durations=False`` skips the Viterbi pass that sets ``durations_``
        (for fits that are only scored).
        """
        fn = "LeftToRightHMM.fit"
        n, ctype, skip, end = self._settings(fn)
        n_iter, tol, floor = self._em_settings(fn)
        threads = self._threads(fn)
        if init is None and self.warm_start and hasattr(self, "means_"):
            init = self
        X0 = as_array(X, fn, "X", ndim=2)
        if init is None:
            X, lengths = self._sequences(X0, lengths, fn, None, n)
            start = _core.hmm_uniform_segmentation(X, lengths, n, _COVARIANCE_ENUM[ctype], skip,
                                                   end, floor)
        else:
            a = self._check_init(init, fn, X0.shape[1], kernel_check=False)
            X, lengths = self._sequences(X0, lengths, fn, X0.shape[1], self._min_length())
            start = _params(a["means"], a["covars"], a["transmat"], ctype, skip, end)
        options = _core.EmOptions(n_iter=n_iter, tol=tol, covar_floor=floor, n_threads=threads)
        self._set_result(_core.hmm_fit_em(start, X, lengths, options))
        if durations:
            d = _core.hmm_viterbi(*self._model_args(fn), X, lengths, threads).durations
            self.durations_ = d.mean(axis=0)
        elif hasattr(self, "durations_"):
            del self.durations_
        return self

    def leave_one_out(self, X: Any, lengths: Any = None, *, n_iter: int = 0,
                      tol: float | None = None) -> list[LeftToRightHMM]:
        """Approximate leave-one-out models, one per sequence of ``X``.

        Model l is this model with sequence l's contribution removed: one
        E-step under this model gives every sequence's sufficient statistics,
        and the M-step on those of the *other* sequences (the covariance floor
        scaled by their feature variances) gives a model that has not seen
        sequence l; ``n_iter`` further EM iterations on the other sequences
        (stopping at ``tol`` nats per frame, default: this model's ``tol``)
        refine it. When this model was fitted on all the sequences, that is
        a cheap stand-in for refitting on every L-1 of them: one E-step and L
        M-steps instead of L fits. Each result has ``em_result_`` (of its
        refinement) but no ``durations_``.
        """
        fn = "LeftToRightHMM.leave_one_out"
        args = self._model_args(fn)
        _, tol_default, floor = self._em_settings(fn)
        n_iter = check_positive_int(n_iter, fn, "n_iter", minimum=0)
        tol = tol_default if tol is None else _check_tol(tol, fn)
        X, lengths = self._sequences(X, lengths, fn, self.means_.shape[1], self._min_length())
        if lengths.size < 2:
            fail(fn, "lengths", "at least 2 sequences (one is left out)",
                 f"{lengths.size} sequence")
        options = _core.EmOptions(n_iter=n_iter, tol=float(tol), covar_floor=floor,
                                  n_threads=self._threads(fn))
        models = []
        for out in _core.hmm_leave_one_out(*args, X, lengths, options):
            model = LeftToRightHMM(**self.get_params())
            model._set_result(out)
            models.append(model)
        return models

    # ------------------------------------------------------------ scoring
    def score_sequences(self, X: Any, lengths: Any = None, algorithm: str = "forward"
                        ) -> np.ndarray:
        """Log-likelihood of each sequence: ``"forward"`` (log P(X_l | λ), scaled
        recursion), ``"forward-log"`` (the same in log space) or ``"viterbi"``
        (log-probability of the best path). With ``end_in_last_state`` the paths
        end in state N. A sequence without an admissible path gets ``-inf``.

        This is the fast path for scoring many sequences in one call.
        ``"forward"`` redoes a sequence in log space where the scaled values
        may have lost precision (data far from the model, very long
        sequences), so both give the same numbers to rounding.
        """
        fn = "LeftToRightHMM.score_sequences"
        args = self._model_args(fn)
        X, lengths = self._sequences(X, lengths, fn, self.means_.shape[1], self._min_length())
        threads = self._threads(fn)
        if algorithm == "forward":
            return _core.hmm_log_likelihoods(*args, X, lengths, threads,
                                             _core.ForwardAlgorithm.scaled)
        if algorithm == "forward-log":
            return _core.hmm_log_likelihoods(*args, X, lengths, threads,
                                             _core.ForwardAlgorithm.log)
        if algorithm == "viterbi":
            return _core.hmm_viterbi(*args, X, lengths, threads).log_likelihoods
        fail(fn, "algorithm", "'forward', 'forward-log' or 'viterbi'", _describe(algorithm))

    def score(self, X: Any, lengths: Any = None) -> float:
        """Total forward log-likelihood of the sequences."""
        return float(np.sum(self.score_sequences(X, lengths)))

    def predict_proba(self, X: Any, lengths: Any = None) -> np.ndarray:
        """State posteriors ``P(q_t = i | X_l, λ)``, shape (len(X), N)."""
        fn = "LeftToRightHMM.predict_proba"
        args = self._model_args(fn)
        X, lengths = self._sequences(X, lengths, fn, self.means_.shape[1], self._min_length())
        return _core.hmm_posteriors(*args, X, lengths, self._threads(fn)).posteriors

    def decode(self, X: Any, lengths: Any = None) -> tuple[float, np.ndarray]:
        """Viterbi: (total log-probability of the best paths, 0-based states);
        the states of a sequence without an admissible path are -1 and the
        total is then -inf (see :meth:`predict`)."""
        fn = "LeftToRightHMM.decode"
        args = self._model_args(fn)
        X, lengths = self._sequences(X, lengths, fn, self.means_.shape[1], self._min_length())
        a = _core.hmm_viterbi(*args, X, lengths, self._threads(fn))
        return float(np.sum(a.log_likelihoods)), a.states

    def predict(self, X: Any, lengths: Any = None) -> np.ndarray:
        """Viterbi states (0-based), one per frame.

        A sequence that has no admissible path, i.e. whose Viterbi
        log-probability (:meth:`score_sequences` with ``algorithm="viterbi"``)
        is ``-inf``, gets the state ``-1`` at every one of its frames; the other
        sequences are unaffected. That happens when every path to the end has
        probability 0: with ``end_in_last_state`` a transition matrix whose
        zeros keep state N out of reach in the sequence's frames (a state that
        never leaves, as :meth:`from_params` allows), or frames so far from
        every state that their log-density is ``-inf``. :meth:`decode` returns
        the same states."""
        return self.decode(X, lengths)[1]

    def viterbi_durations(self, X: Any, lengths: Any = None) -> np.ndarray:
        """Frames spent in each state on the Viterbi path: (n_sequences, N) ints."""
        fn = "LeftToRightHMM.viterbi_durations"
        args = self._model_args(fn)
        X, lengths = self._sequences(X, lengths, fn, self.means_.shape[1], self._min_length())
        return _core.hmm_viterbi(*args, X, lengths, self._threads(fn)).durations

    # ------------------------------------------------------------ generation (eq. 9)
    def generation_durations(self) -> np.ndarray:
        """The durations d_i of eq. 9: ``durations_`` rounded half up to integers
        (with skips a rarely visited state may get 0 frames)."""
        if not hasattr(self, "durations_"):
            raise AttributeError(
                "rpdhmm.LeftToRightHMM.generation_durations: durations_ is not set; fit() "
                "computes it from the training sequences")
        return np.floor(self.durations_ + 0.5).astype(np.int64)

    def state_sequence(self) -> np.ndarray:
        """The generation state sequence q of eq. 9: state i (0-based) repeated d_i times."""
        d = self.generation_durations()
        return np.repeat(np.arange(d.size, dtype=np.int64), d)

    # ------------------------------------------------------------ persistence
    def save(self, path: PathType) -> None:
        """Write the model to an ``.npz`` file (format version :data:`FORMAT_VERSION`),
        atomically: a temporary file, then a rename. ``path`` is used as given."""
        self._check_fitted("LeftToRightHMM.save")
        arrays = {
            "format": np.array(_FORMAT_NAME),
            "format_version": np.array(FORMAT_VERSION),
            "params": np.array(json.dumps(self.get_params())),
            "startprob": self.startprob_,
            "transmat": self.transmat_,
            "means": self.means_,
            "covars": self.covars_,
        }
        if hasattr(self, "durations_"):
            arrays["durations"] = self.durations_
        if hasattr(self, "em_result_"):
            arrays["em_log_likelihoods"] = self.em_result_.log_likelihoods
            arrays["em_n_iter"] = np.array(self.em_result_.n_iter)
            arrays["em_converged"] = np.array(self.em_result_.converged)
            arrays["em_log_space_esteps"] = np.array(self.em_result_.log_space_esteps)
        with atomic_write(path) as f:
            np.savez(f, **arrays)

    @classmethod
    def load(cls, path: PathType) -> LeftToRightHMM:
        """Read a model written by :meth:`save`; refuses other or newer formats.

        A file that is not such a model (another format, a newer version, a
        truncated or corrupted file, missing or malformed arrays) raises
        ``ValueError`` naming the problem; a missing file ``FileNotFoundError``.
        """
        fn = "LeftToRightHMM.load"
        want = f"a file written by LeftToRightHMM.save (format {_FORMAT_NAME!r})"
        data = _read_npz(path, fn, want)
        name = _npz_text(data, "format") if "format" in data else None
        if name != _FORMAT_NAME:
            fail(fn, "path", want, f"format {name!r}")
        missing = [k for k in _NPZ_REQUIRED if k not in data]
        if missing:
            fail(fn, "path", f"the arrays {', '.join(_NPZ_REQUIRED)}",
                 f"a file without {', '.join(missing)}")
        version = _npz_int(data, "format_version", fn)
        if version > FORMAT_VERSION or version < 1:
            fail(fn, "path", f"format version 1 to {FORMAT_VERSION}",
                 f"version {version} (written by a newer rpdhmm: upgrade to read it)")
        try:
            params = loads_json(_npz_text(data, "params", fn))
            if not isinstance(params, dict):
                raise TypeError(f"a JSON {type(params).__name__}")
            model = cls(**params)
        except (ValueError, TypeError, RecursionError) as err:
            fail(fn, "params", "the JSON object of constructor parameters", f"{err}"[:200])
        means = as_array(data["means"], fn, "means", ndim=2)
        model._set_arrays(model._check_init(
            {"means": means, "covars": data["covars"], "transmat": data["transmat"],
             "startprob": data["startprob"]}, fn, int(means.shape[1])))
        if "durations" in data:
            durations = as_array(data["durations"], fn, "durations", ndim=1)
            if durations.shape != (means.shape[0],) or np.any(durations < 0):
                fail(fn, "durations", f"{means.shape[0]} durations >= 0 (one per state)",
                     np.array2string(durations, threshold=8))
            model.durations_ = durations
        if "em_log_likelihoods" in data:
            model.em_result_ = EMResult(
                log_likelihoods=as_array(data["em_log_likelihoods"], fn, "em_log_likelihoods",
                                         ndim=1, finite=False),
                n_iter=_npz_int(data, "em_n_iter", fn),
                converged=bool(_npz_int(data, "em_converged", fn)),
                log_space_esteps=(_npz_int(data, "em_log_space_esteps", fn)
                                  if "em_log_space_esteps" in data else 0),
            )
            if model.em_result_.log_space_esteps < 0:
                fail(fn, "em_log_space_esteps", "a count >= 0",
                     model.em_result_.log_space_esteps)
        return model


_NPZ_REQUIRED = ("format_version", "params", "startprob", "transmat", "means", "covars")


def _read_npz(path: PathType, function: str, want: str) -> dict[str, np.ndarray]:
    """Every array of an .npz file, read now; an unreadable file is a ValueError.

    The file must be regular and within :data:`rpdhmm.limits.MAX_INPUT_BYTES`,
    and every array's header must fit in the bytes the archive holds for it
    (checked before numpy allocates the array)."""
    import zipfile
    import zlib

    try:
        archive = read_npz(path, "HMM .npz")
        if isinstance(archive, dict):
            return archive
    except FileNotFoundError:
        raise
    except InputFileError as err:
        fail(function, "path", err.expected, f"{err.got} ({path})"[:300])
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error, ValueError) as err:
        fail(function, "path", want,
             f"a file that cannot be read as one ({type(err).__name__}: {err})"[:300])
    fail(function, "path", want, "a .npy array, not an .npz archive")


def _npz_text(data: Mapping[str, np.ndarray], key: str, function: str = "") -> str:
    a = data[key]
    if a.shape != () or a.dtype.kind != "U":
        if function:
            fail(function, key, "a text scalar", f"an array of dtype {a.dtype} and shape {a.shape}")
        return repr(a)[:80]
    return str(a)


def _npz_int(data: Mapping[str, np.ndarray], key: str, function: str) -> int:
    a = data[key]
    if a.shape != () or a.dtype.kind not in "iub":
        fail(function, key, "an integer scalar", f"an array of dtype {a.dtype} and shape {a.shape}")
    return int(a)


#: The kernels' covariance types by this module's names.
_COVARIANCE_ENUM = {"full": _core.CovarianceType.full, "diag": _core.CovarianceType.diag}


def _params(means: np.ndarray, covars: np.ndarray, transmat: np.ndarray, covariance_type: str,
            allow_skip: bool, end_in_last_state: bool) -> _core.HmmParams:
    """The model as the kernels take it (the (N, N) ``transmat`` as its band)."""
    return _core.HmmParams(means, covars, _band(transmat), _COVARIANCE_ENUM[covariance_type],
                           allow_skip, end_in_last_state)


def _band(transmat: np.ndarray) -> np.ndarray:
    """(N, N) left-to-right transition matrix -> (N, 3) [stay, next, skip]."""
    n = transmat.shape[0]
    band = np.zeros((n, 3))
    idx = np.arange(n)
    band[:, 0] = transmat[idx, idx]
    band[:-1, 1] = transmat[idx[:-1], idx[:-1] + 1]
    band[:-2, 2] = transmat[idx[:-2], idx[:-2] + 2]
    return band


def _dense(band: np.ndarray) -> np.ndarray:
    """(N, 3) [stay, next, skip] -> (N, N)."""
    n = band.shape[0]
    out = np.zeros((n, n))
    idx = np.arange(n)
    out[idx, idx] = band[:, 0]
    out[idx[:-1], idx[:-1] + 1] = band[:-1, 1]
    out[idx[:-2], idx[:-2] + 2] = band[:-2, 2]
    return out
