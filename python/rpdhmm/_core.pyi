"""
rpdhmm compiled kernels (private: use the rpdhmm package).
"""
from __future__ import annotations
import collections.abc
import enum
import numpy
import numpy.typing
import typing
__all__: list[str] = ['Alignment', 'CovarianceType', 'DeltaWindows', 'EmOptions', 'EmResult', 'ForwardAlgorithm', 'Frame', 'HmmParams', 'Posteriors', 'TrajectorySystem', 'build_info', 'candidate_features', 'candidate_frames', 'cholmod_mlpg', 'cholmod_mlpg_states', 'features_to_intrinsic', 'features_to_world', 'frame_reference_count', 'generation_input', 'has_cholmod', 'hmm_apply_covariance_floor', 'hmm_fit_em', 'hmm_leave_one_out', 'hmm_log_likelihoods', 'hmm_log_likelihoods_of', 'hmm_min_sequence_length', 'hmm_posteriors', 'hmm_uniform_segmentation', 'hmm_viterbi', 'make_frame', 'mlpg', 'mlpg_states', 'model_to_world', 'pin_start', 'to_intrinsic', 'to_world', 'with_start_frame']
class DeltaWindows:
    """
    An ordered list of odd-length delta windows (paper eq. 4-6).
    """
    @staticmethod
    def standard() -> DeltaWindows:
        """
        The paper's windows (1), (-1/2, 0, 1/2), (1/4, -1/2, 1/4) (eq. 5-6).
        """
    def __getstate__(self) -> tuple[list[list[float]]]:
        ...
    def __init__(self, windows: collections.abc.Sequence[collections.abc.Sequence[typing.SupportsFloat | typing.SupportsIndex]]) -> None:
        """
        Windows as lists of coefficients from tau = -L(k) to L(k); each of odd length.
        """
    def __repr__(self) -> str:
        ...
    def __setstate__(self, arg0: tuple) -> None:
        ...
    def features(self, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        Features xi = W x of a (T, m) trajectory: (T - 2L', K*m), row i is frame L' + i.
        """
    def half_width(self, k: typing.SupportsInt | typing.SupportsIndex) -> int:
        """
        L(k) of window k.
        """
    def num_feature_frames(self, T: typing.SupportsInt | typing.SupportsIndex) -> int:
        """
        F = T - 2L': frames where every window fits.
        """
    def transpose_apply(self, g: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        W^T g for a (T - 2L', K*m) array; returns (T, m).
        """
    @property
    def count(self) -> int:
        """
        Number of windows K.
        """
    @property
    def max_half_width(self) -> int:
        """
        L' = max_k L(k) (eq. 21).
        """
    @property
    def windows(self) -> list[list[float]]:
        """
        The windows' coefficients.
        """
class TrajectorySystem:
    """
    The system W^T P W x = W^T P mu of eq. 24, assembled and factored once (block-banded Cholesky).
    """
    @staticmethod
    def from_frames(windows: DeltaWindows, means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], precisions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], diagonal: bool, eq_index: typing.Any = None, eq_value: typing.Any = None, g_index: typing.Any = None, g_mean: typing.Any = None, g_precision: typing.Any = None, lin_position: typing.Any = None, lin_coef: typing.Any = None, lin_value: typing.Any = None, lin_curvature: typing.Any = None, lin_center: typing.Any = None) -> TrajectorySystem:
        """
        Per-frame input: means (F, K m); precisions (F, K m, K m), or (F, K m) with diagonal=True. Conditions: equalities eq_index (n, 3) [position, window, coordinate] with eq_value (n,); Gaussians g_index (g, 2) [position, window] with g_mean (g, m) and g_precision (g, m, m); linear conditions coef . x_t = value: lin_position (n,), lin_coef (n, m), lin_value (n,); optional lin_curvature (n, m, m) H and lin_center (n, m) c: the term 1/2 (x_t - c)^T H (x_t - c).
        """
    @staticmethod
    def from_states(windows: DeltaWindows, state_means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], state_precisions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], state_index: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], diagonal: bool, eq_index: typing.Any = None, eq_value: typing.Any = None, g_index: typing.Any = None, g_mean: typing.Any = None, g_precision: typing.Any = None, lin_position: typing.Any = None, lin_coef: typing.Any = None, lin_value: typing.Any = None, lin_curvature: typing.Any = None, lin_center: typing.Any = None) -> TrajectorySystem:
        """
        State-indexed input: state means (N, K m), precisions (N, K m, K m) or (N, K m), and the state of each feature frame (F,). Conditions as for from_frames.
        """
    @staticmethod
    def keep_clear_frames(windows: DeltaWindows, means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], precisions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], diagonal: bool, obstacle_center: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], obstacle_dim: numpy.ndarray, obstacle_radius: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], eq_index: typing.Any = None, eq_value: typing.Any = None, g_index: typing.Any = None, g_mean: typing.Any = None, g_precision: typing.Any = None, max_rounds: typing.SupportsInt | typing.SupportsIndex = 200, tolerance: typing.SupportsFloat | typing.SupportsIndex = 1e-09) -> tuple:
        """
        keep_clear_states on per-frame input.
        """
    @staticmethod
    def keep_clear_states(windows: DeltaWindows, state_means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], state_precisions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], state_index: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], diagonal: bool, obstacle_center: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], obstacle_dim: numpy.ndarray, obstacle_radius: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], eq_index: typing.Any = None, eq_value: typing.Any = None, g_index: typing.Any = None, g_mean: typing.Any = None, g_precision: typing.Any = None, max_rounds: typing.SupportsInt | typing.SupportsIndex = 200, tolerance: typing.SupportsFloat | typing.SupportsIndex = 1e-09) -> tuple:
        """
        TrajectorySystem::keep_clear on state-indexed input: obstacles as obstacle_center (n, m) of which the first obstacle_dim[j] entries count and obstacle_radius (n,); conditions as for from_states. Returns (system, rounds, held (h, 2) [obstacle, position]).
        """
    def covariance_blocks(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Diagonal m x m blocks of (W^T P W)^-1, (T, m, m).
        """
    def sample(self, n: typing.SupportsInt | typing.SupportsIndex, seed: typing.SupportsInt | typing.SupportsIndex) -> numpy.typing.NDArray[numpy.float64]:
        """
        n draws from N(x_hat, (W^T P W)^-1), (n, T, m); deterministic per seed.
        """
    @property
    def dim(self) -> int:
        """
        m.
        """
    @property
    def mean(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        x_hat, the solution of eq. 24, (T, m).
        """
    @property
    def multipliers(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Lagrange multipliers of the conditions met by the KKT correction (the equalities on non-static windows, in their order; eliminated conditions have none).
        """
    @property
    def num_positions(self) -> int:
        """
        T = F + 2L'.
        """
class CovarianceType(enum.Enum):
    """
    Shape of the state covariances.
    """
    diag: typing.ClassVar[CovarianceType]
    full: typing.ClassVar[CovarianceType]
    @classmethod
    def __new__(cls, value):
        ...
class ForwardAlgorithm(enum.Enum):
    """
    How forward-backward is computed.
    """
    log: typing.ClassVar[ForwardAlgorithm]
    scaled: typing.ClassVar[ForwardAlgorithm]
    @classmethod
    def __new__(cls, value):
        ...
class HmmParams:
    """
    The parameters of a left-to-right Gaussian HMM (eq. 8): means (N, D), covars (N, D, D) or (N, D) diagonals, transitions (N, 3) [stay, next, skip] and the topology. Shapes are checked here, values by the kernels (or check()).
    """
    def __init__(self, means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], covars: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], transitions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], covariance_type: CovarianceType = ..., allow_skip: bool = False, end_in_last_state: bool = True) -> None:
        ...
    def __repr__(self) -> str:
        ...
    def check(self, function: str) -> None:
        """
        Raise ValueError (naming `function`) unless the parameters form a valid model.
        """
    @property
    def allow_skip(self) -> bool:
        """
        Whether a(i,i+2) may be non-zero.
        """
    @property
    def covariance_type(self) -> CovarianceType:
        ...
    @property
    def covars(self) -> typing.Any:
        """
        (N, D, D) for 'full', (N, D) variances for 'diag'.
        """
    @property
    def dim(self) -> int:
        """
        D.
        """
    @property
    def end_in_last_state(self) -> bool:
        """
        Whether paths must end in state N.
        """
    @property
    def means(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        (N, D); row i is mu_i.
        """
    @property
    def n_states(self) -> int:
        """
        N.
        """
    @property
    def transitions(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        (N, 3): a(i,i), a(i,i+1), a(i,i+2).
        """
class EmOptions:
    """
    Options of Baum-Welch.
    """
    def __init__(self, n_iter: typing.SupportsInt | typing.SupportsIndex = 100, tol: typing.SupportsFloat | typing.SupportsIndex = 0.0001, covar_floor: typing.SupportsFloat | typing.SupportsIndex = 0.001, n_threads: typing.SupportsInt | typing.SupportsIndex = 1, *, final_estep: bool = True) -> None:
        ...
    def __repr__(self) -> str:
        ...
    @property
    def covar_floor(self) -> float:
        """
        Relative covariance floor, applied after every M-step.
        """
    @covar_floor.setter
    def covar_floor(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def final_estep(self) -> bool:
        """
        Whether a run that reaches n_iter M-steps ends with the forward pass that only scores the returned parameters. False skips it: the same parameters, n_iter log-likelihoods (the last of the parameters before the last M-step), converged False. A run stopped by tol, or with n_iter = 0, is unaffected.
        """
    @final_estep.setter
    def final_estep(self, value: bool) -> None:
        ...
    @property
    def n_iter(self) -> int:
        """
        Maximum number of M-steps.
        """
    @n_iter.setter
    def n_iter(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def n_threads(self) -> int:
        """
        Threads over sequences; <= 0 uses every core.
        """
    @n_threads.setter
    def n_threads(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def tol(self) -> float:
        """
        Stop when the log-likelihood improves by less than tol nats per frame.
        """
    @tol.setter
    def tol(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class EmResult:
    """
    The outcome of Baum-Welch: convergence is a value, not an exception.
    """
    @property
    def converged(self) -> bool:
        """
        Whether the tolerance was met before n_iter M-steps.
        """
    @property
    def log_likelihoods(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        Total log-likelihood after k M-steps (k = 0: the initial model); the last is that of params, except after n_iter M-steps with EmOptions.final_estep False (then n_iter entries, params not scored).
        """
    @property
    def log_space_esteps(self) -> int:
        """
        Sequence E-steps (one per sequence and pass) that took log space: the scaled recursion did not stand on them; for a leave-one-out fold also those of the shared E-step's other sequences.
        """
    @property
    def n_iter(self) -> int:
        """
        M-steps performed.
        """
    @property
    def params(self) -> HmmParams:
        """
        The fitted parameters.
        """
class Posteriors:
    """
    State posteriors and per-sequence log-likelihoods.
    """
    @property
    def log_likelihoods(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        One per sequence.
        """
    @property
    def posteriors(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        (T, N); each row sums to one.
        """
    @property
    def recursions(self) -> numpy.typing.NDArray[numpy.int64]:
        """
        (L,) how each sequence was computed: 0 the scaled recursion, 1 log space (asked for, or the scaled recursion did not stand on that sequence).
        """
class Alignment:
    """
    The Viterbi path of every sequence.
    """
    @property
    def durations(self) -> numpy.typing.NDArray[numpy.int64]:
        """
        (L, N): frames spent in each state.
        """
    @property
    def log_likelihoods(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        log P(X_l, q*_l | lambda), one per sequence.
        """
    @property
    def states(self) -> numpy.typing.NDArray[numpy.int64]:
        """
        (T,) 0-based states, -1 for a sequence without an admissible path.
        """
class Frame:
    """
    An intrinsic coordinate system (paper Sec. III-B): p' = R^T (p - origin).
    """
    def __getstate__(self) -> tuple[str, typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], bool, str]:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, arg0: tuple) -> None:
        ...
    @property
    def R(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
        """
        (m, m) orthogonal matrix; column j is intrinsic axis j in world coordinates.
        """
    @property
    def dim(self) -> int:
        """
        m, the number of coordinates.
        """
    @property
    def origin(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
        """
        The origin o in world coordinates.
        """
    @property
    def type(self) -> str:
        """
        'C1' .. 'C6'.
        """
    @property
    def valid(self) -> bool:
        """
        False for a degenerate candidate (see why).
        """
    @property
    def why(self) -> str:
        """
        Why the candidate is degenerate, or ''.
        """
def build_info() -> dict:
    """
    How the compiled kernels were built: version, native (compiled for the build machine's CPU), simd (Eigen's instruction sets), fma, eigen (its version), cholmod.
    """
def candidate_features(type: str, features: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], x_first: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], candidates: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], center: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], windows: DeltaWindows, headings: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"] = ...) -> tuple[numpy.ndarray, numpy.typing.NDArray[numpy.bool], list[str]]:
    """
    Intrinsic features in every candidate frame: ((C, F, K*m), valid (C,), why [C]); headings empty or (C,), NaN for none.
    """
def candidate_frames(type: str, x_first: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], candidates: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], center: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], headings: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"] = ...) -> list[Frame]:
    """
    One frame per row of candidates (C, m; (C, 2m) pairs for C5, C6); headings empty or (C,), NaN for none.
    """
def cholmod_mlpg(windows: DeltaWindows, means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], precisions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], diagonal: bool) -> numpy.typing.NDArray[numpy.float64]:
    """
    Eq. 24 with per-frame input by CHOLMOD; returns (T, m).
    """
def cholmod_mlpg_states(windows: DeltaWindows, state_means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], state_precisions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], state_index: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], diagonal: bool) -> numpy.typing.NDArray[numpy.float64]:
    """
    Eq. 24 with state-indexed input by CHOLMOD; returns (T, m).
    """
def features_to_intrinsic(frame: Frame, features: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], windows: DeltaWindows) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
    """
    (F, K*m) features, world -> intrinsic: R^T (xi^(k) - c_k o).
    """
def features_to_world(frame: Frame, features: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], windows: DeltaWindows) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
    """
    (F, K*m) features, intrinsic -> world: R xi'^(k) + c_k o.
    """
def frame_reference_count(type: str) -> int:
    """
    How many estimated references a type has: 0 (C3, C4), 1 (C1, C2), 2 (C5, C6).
    """
def generation_input(type: str, x_traj: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], x_ref: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], center: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], means: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], covars: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], durations: typing.Annotated[numpy.typing.NDArray[numpy.int64], "[m, 1]"], windows: DeltaWindows, anchoring: str, pin: str, eps: typing.SupportsFloat | typing.SupportsIndex, start_means: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"] | None = None, start_covars: typing.Annotated[numpy.typing.ArrayLike, numpy.float64] | None = None, heading: typing.SupportsFloat | typing.SupportsIndex = ...) -> dict:
    """
    The generator's input in one call: make_frame(type, x_traj, x_ref, center, heading) (unused points empty), with_start_frame (with start_means (N, m) and start_covars (N, m, m)), model_to_world and pin_start (eq. 9, 12-15); a dict with the frame.
    """
def hmm_apply_covariance_floor(params: HmmParams, variances: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], floor: typing.SupportsFloat | typing.SupportsIndex) -> HmmParams:
    """
    A copy of the parameters with the relative covariance floor applied.
    """
def hmm_fit_em(params: HmmParams, X: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], lengths: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], options: EmOptions) -> EmResult:
    """
    Baum-Welch from the given parameters.
    """
def hmm_leave_one_out(params: HmmParams, X: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], lengths: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], options: EmOptions) -> list[EmResult]:
    """
    Approximate leave-one-out models: for each sequence, the M-step of the other sequences' statistics under the given model, then options.n_iter EM iterations on them; one EmResult per sequence.
    """
def hmm_log_likelihoods(params: HmmParams, X: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], lengths: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], n_threads: typing.SupportsInt | typing.SupportsIndex = 1, algorithm: ForwardAlgorithm = ...) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
    """
    Forward log-likelihood of every sequence (paths end in state N with end_in_last_state).
    """
def hmm_log_likelihoods_of(params: HmmParams, sequences: collections.abc.Sequence, n_threads: typing.SupportsInt | typing.SupportsIndex = 1, algorithm: ForwardAlgorithm = ...) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]:
    """
    hmm_log_likelihoods of sequences held apart (a list of (T, D) arrays): the same values, bit for bit, as for their concatenation, without making it.
    """
def hmm_min_sequence_length(n_states: typing.SupportsInt | typing.SupportsIndex, allow_skip: bool, end_in_last_state: bool) -> int:
    """
    Shortest sequence the topology can score.
    """
def hmm_posteriors(params: HmmParams, X: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], lengths: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], n_threads: typing.SupportsInt | typing.SupportsIndex = 1, algorithm: ForwardAlgorithm = ...) -> Posteriors:
    """
    Forward-backward posteriors of every frame and per-sequence log-likelihoods.
    """
def hmm_uniform_segmentation(X: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], lengths: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], n_states: typing.SupportsInt | typing.SupportsIndex, covariance_type: CovarianceType, allow_skip: bool, end_in_last_state: bool, covar_floor: typing.SupportsFloat | typing.SupportsIndex) -> HmmParams:
    """
    Initial parameters by uniform temporal segmentation.
    """
def hmm_viterbi(params: HmmParams, X: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], lengths: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], n_threads: typing.SupportsInt | typing.SupportsIndex = 1) -> Alignment:
    """
    Viterbi alignment of every sequence: states, log-likelihoods, durations.
    """
def make_frame(type: str, x_first: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], x_ref: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], center: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], heading: typing.SupportsFloat | typing.SupportsIndex = ...) -> Frame:
    """
    The frame of a type for x_first, x_ref (C1, C2; the pair x_a then x_b, 2m entries, for C5, C6) and center (C4); unused points empty. heading: the reference object's heading for C1 (radians; the yaw about z in 3-D, the angle in the image plane in 2-D), NaN for none.
    """
def mlpg(windows: DeltaWindows, means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], precisions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], diagonal: bool) -> numpy.typing.NDArray[numpy.float64]:
    """
    Eq. 24 with per-frame input, banded Cholesky; returns (T, m).
    """
def mlpg_states(windows: DeltaWindows, state_means: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], state_precisions: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], state_index: typing.Annotated[numpy.typing.ArrayLike, numpy.int64], diagonal: bool) -> numpy.typing.NDArray[numpy.float64]:
    """
    Eq. 24 with state-indexed input, banded Cholesky; returns (T, m).
    """
def model_to_world(frame: Frame, means: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], covars: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], windows: DeltaWindows, anchoring: str, x_traj: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], numpy.typing.NDArray[numpy.float64]]:
    """
    Model means (N, K*m) and covariances (N, K*m, K*m) to the world (eq. 12-14).
    """
def pin_start(means: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], covars: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], durations: typing.Annotated[numpy.typing.NDArray[numpy.int64], "[m, 1]"], x_traj: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], windows: DeltaWindows, pin: str, eps: typing.SupportsFloat | typing.SupportsIndex) -> dict:
    """
    State sequence (eq. 9) and start pin (eq. 15) of world state parameters.
    """
def to_intrinsic(frame: Frame, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
    """
    (T, m) positions, world -> intrinsic: (p - o)^T R.
    """
def to_world(frame: Frame, x: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"]:
    """
    (T, m) positions, intrinsic -> world: p'^T R^T + o^T.
    """
def with_start_frame(means: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], covars: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], start_means: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]", "flags.c_contiguous"], start_covars: typing.Annotated[numpy.typing.ArrayLike, numpy.float64], x_start: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"]) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], numpy.typing.NDArray[numpy.float64]]:
    """
    Each state's Gaussian times its position Gaussian relative to the start: (means (N, D), covars (N, D, D)).
    """
__version__: str = '0.1.0'
has_cholmod: bool = True
