"""Type stubs of the extension module uhp._uhp (Rust, pyo3).

Shapes: a "vector" argument is one sample ``(k,)`` or N samples ``(N, k)``;
results follow (a single sample gives ``(k,)``, a scalar result a float).
Functions whose Rust version returns a Result also return an ``ok`` mask
(a bool for one sample, a bool array for N).

tests/python/test_stubs.py checks these stubs against the compiled module
(mypy's stubtest): pyo3 classes are final and built by ``__new__``; the
helper aliases are private (underscore) because the module does not have them.
"""
from __future__ import annotations

import os
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

_ArrayLike = npt.ArrayLike
_F64 = npt.NDArray[np.float64]
_Mask = Union[bool, npt.NDArray[np.bool_]]
_Scalar = Union[float, _F64]
_PathLike = Union[str, os.PathLike[str]]

__all__ = [
    "__version__",
    "Params",
    "Estimator",
    "MomentumObserver",
    "Simulator",
    "cable_lengths",
    "cable_directions",
    "spring_elongation",
    "sea_forward_kinematics",
    "sea_inverse_kinematics",
    "x_tr_from_q",
    "q_from_x_tr",
    "slider_d1",
    "x_cn_from_x_tr",
    "x_cn_from_q",
    "jacobian_x",
    "pose",
    "contact_velocity",
    "inclinometer_from_q",
    "q_from_inclinometer",
    "tilt",
    "tensions",
    "transmission_force",
    "spring_torques",
    "motor_torque",
    "spring_torque_from_motor",
    "elongation_from_motor_torque",
    "mass_matrix",
    "mass_matrix_derivative",
    "coriolis",
    "coriolis_matrix",
    "gravity",
    "kinetic_energy",
    "potential_energy",
    "inverse_dynamics",
    "forward_dynamics",
    "contact_force_min_norm",
    "f_tr_tangent",
    "f_cn_observable",
    "f_tr_tangent_from_contact",
    "dynamics_terms",
    "contact_force_estimate",
    "set_num_threads",
    "get_num_threads",
    "SAMPLE_DTYPE",
    "ESTIMATE_DTYPE",
    "ESTIMATE_FIELDS",
    "TRUTH_DTYPE",
    "GRAVITY",
    "FLAG_SLACK",
    "FLAG_NEAR_SINGULAR",
    "FLAG_OUT_OF_WORKSPACE",
    "FLAG_MISSING_INPUT",
    "FLAG_STALE_INPUT",
    "FLAG_SENSOR_DISAGREEMENT",
    "FLAG_PREDICTED_ONLY",
    "FLAG_TIME_JUMP",
    "FLAG_WARMING_UP",
    "FLAG_OUT_OF_RANGE",
    "FLAG_DYNAMICS_INVALID",
    "FLAG_INCOMPLETE_CYCLE",
    "FLAG_SENSOR_STUCK",
    "FLAG_PARAMS_MISMATCH",
    "FLAG_SLACK_A",
    "FLAG_SLACK_B",
    "FLAG_SLACK_C",
    "FLAG_SLACK_D",
    "FLAG_NAMES",
    "FLAG_UNTRUSTED",
    "Decoder",
    "SimulatedRobot",
    "Subscriber",
    "read_mcap_arrays",
    "read_log",
    "load_config",
    "write_example_config",
    "identify",
    "message_layout",
    "HEADER_DTYPE",
    "HEADER_FIELDS",
    "MESSAGE_DTYPE",
    "CAN_FRAME_DTYPE",
    "MESSAGE_TYPE_NAME",
    "LAYOUT_VERSION",
    "DEFAULT_DBC",
    "CYCLE_FLAGS",
]

__version__: str
SAMPLE_DTYPE: np.dtype[np.void]
ESTIMATE_DTYPE: np.dtype[np.void]
TRUTH_DTYPE: np.dtype[np.void]
HEADER_DTYPE: np.dtype[np.void]
MESSAGE_DTYPE: np.dtype[np.void]
CAN_FRAME_DTYPE: np.dtype[np.void]
MESSAGE_TYPE_NAME: str
LAYOUT_VERSION: int
DEFAULT_DBC: str
CYCLE_FLAGS: Dict[str, int]
GRAVITY: float
# (name, byte offset, numpy type name, element count, unit) of each field, in memory order.
ESTIMATE_FIELDS: List[Tuple[str, int, str, int, str]]
HEADER_FIELDS: List[Tuple[str, int, str, int, str]]
# Name -> bit of every single-bit Estimate flag, lowest first.
FLAG_NAMES: Dict[str, int]
FLAG_SLACK: int
FLAG_NEAR_SINGULAR: int
FLAG_OUT_OF_WORKSPACE: int
FLAG_MISSING_INPUT: int
FLAG_STALE_INPUT: int
FLAG_SENSOR_DISAGREEMENT: int
FLAG_PREDICTED_ONLY: int
FLAG_TIME_JUMP: int
FLAG_WARMING_UP: int
FLAG_OUT_OF_RANGE: int
FLAG_DYNAMICS_INVALID: int
FLAG_INCOMPLETE_CYCLE: int
FLAG_SENSOR_STUCK: int
FLAG_PARAMS_MISMATCH: int
FLAG_SLACK_A: int
FLAG_SLACK_B: int
FLAG_SLACK_C: int
FLAG_SLACK_D: int
FLAG_UNTRUSTED: int

@final
class Params:
    """Every parameter of the UHP wrist-mode model (docs/model.md Sec. 2), SI units.

    ``Params()`` is paper Table 1; keyword arguments override single values.
    Validated when made; immutable (``replace`` gives a modified copy).
    """

    l1: float
    l2: float
    l3: float
    l4: float
    l5: float
    l6: float
    l7: float
    l8: float
    l9: float
    l10: float
    r_p1: float
    r_p2: float
    r_m: List[float]
    i_m: List[float]
    b_m: List[float]
    f_c: List[float]
    beta: List[float]
    k_s: List[float]
    n0: List[float]
    m_e1: float
    m_e2: float
    m_e3: float
    m_et: float
    i_e1: Dict[str, float]
    i_e2: Dict[str, float]
    i_e3: Dict[str, float]
    i_et: Dict[str, float]
    c_e1: float
    c_e2: float
    c_e3: float
    c_et: float
    gravity: float
    near_singular_margin: float
    def __new__(cls, **changes: Any) -> Params: ...
    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> Params:
        """From a dict; missing keys take Table 1, unknown keys are a ValueError."""
    @staticmethod
    def from_toml(path: _PathLike) -> Params:
        """The ``[params]`` table of a daemon configuration file."""
    def to_dict(self) -> Dict[str, Any]:
        """Every parameter as a plain dict (a copy)."""
    def replace(self, **changes: Any) -> Params:
        """A validated copy with some parameters changed."""
    def max_tilt(self) -> float:
        """The largest tilt of the actuated bar (rad): asin(l6 / l10)."""
    def max_z_tr(self) -> float:
        """The workspace edge as the height of P_Tr (m)."""
    def __eq__(self, other: object, /) -> bool: ...

# ---- SEA kinematics -----------------------------------------------------------

def cable_lengths(params: Params, x_tr: _ArrayLike) -> _F64:
    """Cable lengths l_A..l_D (Eqs. 3, 7). (3,)|(N, 3) -> (4,)|(N, 4)."""

def cable_directions(params: Params, x_tr: _ArrayLike) -> _F64:
    """Unit vectors from P_Tr toward each anchor. (3,)|(N, 3) -> (4, 3)|(N, 4, 3)."""

def spring_elongation(params: Params, x_tr: _ArrayLike, q_m: _ArrayLike) -> _F64:
    """Spring elongations dA..dD (corrected lower-spring sign). -> (4,)|(N, 4)."""

def sea_forward_kinematics(params: Params, q_m: _ArrayLike, d_ab: _ArrayLike) -> Tuple[_F64, _Mask]:
    """Closed-form x_Tr from drum angles and dA, dB (Eqs. 5-6): (x_tr, ok)."""

def sea_inverse_kinematics(params: Params, x_tr: _ArrayLike, q_m: _ArrayLike) -> _F64:
    """The (dA, dB) the potentiometers read at x_Tr and q_m. -> (2,)|(N, 2)."""

# ---- pantograph kinematics ---------------------------------------------------------

def x_tr_from_q(params: Params, q: _ArrayLike) -> _F64:
    """x_Tr from q = (alpha, beta). (2,)|(N, 2) -> (3,)|(N, 3)."""

def q_from_x_tr(params: Params, x_tr: _ArrayLike) -> Tuple[_F64, _Mask]:
    """q from x_Tr on the sphere: (q, ok)."""

def slider_d1(params: Params, x_tr: _ArrayLike) -> Tuple[_Scalar, _Mask]:
    """The slider extension d1 (Eq. 16, minus branch): (d1, ok)."""

def x_cn_from_x_tr(params: Params, x_tr: _ArrayLike) -> Tuple[_F64, _Mask]:
    """x_Cn from x_Tr (Eq. 14): (x_cn, ok)."""

def jacobian_x(params: Params, x_tr: _ArrayLike) -> Tuple[_F64, _Mask]:
    """J_x = d x_Cn / d x_Tr, 3x3 (Eq. 17): (J (3, 3)|(N, 3, 3), ok)."""

def x_cn_from_q(params: Params, q: _ArrayLike) -> Tuple[_F64, _Mask]:
    """x_Cn for q: (x_cn, ok)."""

def pose(params: Params, q: _ArrayLike) -> Tuple[Dict[str, Any], _Mask]:
    """The pose with J_Tr and J_Cn: ({q, x_tr, d1, p_f, x_cn, gamma_delta, j_tr, j_cn, tilt, near_singular}, ok)."""

def contact_velocity(params: Params, q: _ArrayLike, qd: _ArrayLike) -> Tuple[_F64, _Mask]:
    """x_Cn' = J_Cn q': (x_cn_dot, ok)."""

def inclinometer_from_q(q: _ArrayLike) -> _F64:
    """What a gravity inclinometer on the bar reports: (roll, pitch)."""

def q_from_inclinometer(roll_pitch: _ArrayLike) -> Tuple[_F64, _Mask]:
    """The exact inverse of inclinometer_from_q: (q, ok)."""

def tilt(q: _ArrayLike) -> _Scalar:
    """The tilt of the actuated bar from vertical (rad)."""

# ---- SEA dynamics ---------------------------------------------------------------------

def tensions(params: Params, elongation: _ArrayLike) -> Tuple[_F64, npt.NDArray[np.bool_]]:
    """T_i = k_i (n0_i + d_i), zero when slack: (tension (4,), slack bool (4,))."""

def transmission_force(params: Params, x_tr: _ArrayLike, tension: _ArrayLike) -> _F64:
    """F_Tr = sum_i T_i u_i (Eqs. 9-10). -> (3,)|(N, 3)."""

def spring_torques(params: Params, tension: _ArrayLike) -> _F64:
    """tau_S1 = r_m1 (T_A - T_C), tau_S2 = r_m2 (T_B - T_D) (corrected Eq. 12)."""

def motor_torque(params: Params, qd_m: _ArrayLike, qdd_m: _ArrayLike, tau_s: _ArrayLike) -> _F64:
    """Eq. 11 forward: tau_m = tau_S + I q'' + B q' + F_c tanh(beta q')."""

def spring_torque_from_motor(params: Params, tau_m: _ArrayLike, qd_m: _ArrayLike, qdd_m: _ArrayLike) -> _F64:
    """Eq. 11 backward: tau_S = tau_m - I q'' - B q' - F_c tanh(beta q')."""

def elongation_from_motor_torque(
    params: Params, x_tr: _ArrayLike, tau_m: _ArrayLike, qd_m: _ArrayLike, qdd_m: _ArrayLike
) -> Tuple[_F64, _Mask]:
    """The paper's test-2 virtual sensor: (dA, dB) from motor torque: (d_ab, ok)."""

# ---- pantograph dynamics -----------------------------------------------------------------

def mass_matrix(params: Params, q: _ArrayLike) -> Tuple[_F64, _Mask]:
    """M(q): (M (2, 2)|(N, 2, 2), ok)."""

def mass_matrix_derivative(params: Params, q: _ArrayLike) -> Tuple[_F64, _Mask]:
    """dM/dq_k: (dM (2, 2, 2)|(N, 2, 2, 2) indexed [k, i, j], ok)."""

def coriolis(params: Params, q: _ArrayLike, qd: _ArrayLike) -> Tuple[_F64, _Mask]:
    """c(q, q'): (c, ok)."""

def coriolis_matrix(params: Params, q: _ArrayLike, qd: _ArrayLike) -> Tuple[_F64, _Mask]:
    """Christoffel-form C(q, q'): (C (2, 2), ok)."""

def gravity(params: Params, q: _ArrayLike) -> Tuple[_F64, _Mask]:
    """g(q) = dU/dq: (g, ok)."""

def kinetic_energy(params: Params, q: _ArrayLike, qd: _ArrayLike) -> Tuple[_Scalar, _Mask]:
    """T(q, q') (J): (T, ok)."""

def potential_energy(params: Params, q: _ArrayLike) -> Tuple[_Scalar, _Mask]:
    """U(q) (J): (U, ok)."""

def inverse_dynamics(
    params: Params, q: _ArrayLike, qd: _ArrayLike, qdd: _ArrayLike, f_tr: _ArrayLike
) -> Tuple[_F64, _Mask]:
    """tau_c = M q'' + c + g - J_Tr^T F_Tr: (tau_c, ok)."""

def forward_dynamics(
    params: Params, q: _ArrayLike, qd: _ArrayLike, f_tr: _ArrayLike, f_cn: _ArrayLike
) -> Tuple[_F64, _Mask]:
    """q'' = M^-1 (J_Tr^T F_Tr + J_Cn^T F_Cn - c - g): (qdd, ok)."""

def contact_force_min_norm(j_cn: _ArrayLike, tau_c: _ArrayLike) -> Tuple[_F64, _F64, _Mask]:
    """Minimum-norm F_Cn for tau_c and the unobservable direction: (f_cn, normal, ok)."""

def f_tr_tangent(j_tr: _ArrayLike, f_tr: _ArrayLike) -> Tuple[_F64, _Mask]:
    """The part of F_Tr tangent to the sphere: (f_tr_tangent, ok)."""

def f_cn_observable(j_cn: _ArrayLike, f_cn: _ArrayLike) -> Tuple[_F64, _Mask]:
    """The observable part of a contact force: (f_cn_observable, ok)."""

def f_tr_tangent_from_contact(
    params: Params, q: _ArrayLike, qd: _ArrayLike, qdd: _ArrayLike, f_cn: _ArrayLike
) -> Tuple[_F64, _Mask]:
    """Paper test 3, pantograph path: tangential F_Tr from motion and a measured F_Cn."""

def dynamics_terms(params: Params, q: _ArrayLike, qd: _ArrayLike) -> Tuple[Dict[str, Any], _Mask]:
    """Every term of the dynamics at (q, q') (the Rust DynTerms, plus
    observer_beta and momentum): (dict, ok)."""

def contact_force_estimate(params: Params, q_m: _ArrayLike, d_ab: _ArrayLike, qd: _ArrayLike, qdd: _ArrayLike) -> Tuple[Dict[str, Any], _Mask]:
    """The stateless core of one estimate in one call: x_tr, q, x_cn, j_tr, j_cn,
    elongation, tension, slack, f_tr, m, c, g, tau_c, f_cn, normal, near_singular: (dict, ok)."""

def set_num_threads(n: int) -> int:
    """Threads the batch functions use (>= 1); returns the previous number."""

def get_num_threads() -> int:
    """Threads the batch functions use (UHP_NUM_THREADS at import, else every core)."""

# ---- estimator, observer, simulator -----------------------------------------------------

_SampleLike = Union[Mapping[str, Any], np.void, np.ndarray]

@final
class Estimator:
    """The streaming estimator: one sample in, one estimate out."""

    def __new__(cls, params: Optional[Params] = None, config: Optional[Mapping[str, Any]] = None, **settings: Any) -> Estimator: ...
    def step(self, sample: _SampleLike) -> np.void:
        """Estimate from one sample: an ESTIMATE_DTYPE record."""
    def run(self, samples: _SampleLike) -> np.ndarray:
        """Estimate from N samples in order: an ESTIMATE_DTYPE array (N,)."""
    def reset(self) -> None:
        """Restart the filters and the observer."""
    @property
    def params(self) -> Params: ...
    @property
    def config(self) -> Dict[str, Any]: ...

@final
class MomentumObserver:
    """The generalized-momentum observer (De Luca)."""

    def __new__(cls, gain: Union[float, Sequence[float], None] = None) -> MomentumObserver: ...
    @property
    def gain(self) -> Tuple[float, float]: ...
    def reset(self) -> None: ...
    def residual(self) -> _F64: ...
    def step(self, dt: _ArrayLike, p: _ArrayLike, tau_tr: _ArrayLike, beta: _ArrayLike) -> _F64:
        """One step (or N in order): r (2,)|(N, 2)."""

@final
class Simulator:
    """A deterministic simulator of the whole robot."""

    def __new__(cls, params: Optional[Params] = None, config: Optional[Mapping[str, Any]] = None, **settings: Any) -> Simulator: ...
    def step(self) -> Tuple[np.void, np.void]:
        """One sample period: (SAMPLE_DTYPE record, TRUTH_DTYPE record)."""
    def run(self, n: int) -> Tuple[np.ndarray, np.ndarray]:
        """n sample periods: (samples SAMPLE_DTYPE, truth TRUTH_DTYPE)."""
    @property
    def time(self) -> float: ...
    @property
    def params(self) -> Params: ...
    @property
    def config(self) -> Dict[str, Any]: ...

# ---- the daemon's library ------------------------------------------------------------------

def load_config(path: _PathLike) -> Dict[str, Any]:
    """{"params": Params, "estimator": dict, "sim": dict} of a daemon configuration file."""

def write_example_config(directory: _PathLike) -> str:
    """Write the example configuration (sim.toml, uhp.dbc) into directory; the path of sim.toml."""

def identify(
    log: _PathLike,
    config: _PathLike,
    out: Optional[_PathLike] = ...,
    plot: Optional[_PathLike] = ...,
    hold: Optional[List[str]] = ...,
    threshold: Optional[float] = ...,
    holdout: Optional[float] = ...,
    write_anyway: bool = ...,
) -> Dict[str, Any]:
    """`uhp-daemon identify`: fit the parameters to a daemon MCAP log decoded with `config`
    (its [params] are the prior); {"params": Params, "parameters": [dict], "residuals": [dict],
    "held_out": dict, "samples": int, "seconds": float}. Writes the parameter file / PNG when
    `out` / `plot` given; writing is refused (ValueError) when the fit is worse than the prior on
    the held-out last `holdout` of the log, unless `write_anyway`."""

def read_mcap_arrays(path: _PathLike) -> Tuple[np.ndarray, np.ndarray, int, List[str]]:
    """(messages, frames, diagnostics count, problems) of daemon MCAP logs."""

def read_log(path: _PathLike) -> Dict[str, Any]:
    """One daemon log file whole: messages, diagnostics columns, metadata
    records, channels, library, profile, frames, complete, problem, skipped,
    bytes. Damaged chunks are skipped and reading resumes after them."""

def message_layout() -> List[Tuple[str, str, int, int]]:
    """The daemon's payload layout: (name, C type, count, offset)."""

@final
class Decoder:
    """CAN frames -> cycles -> samples and estimates, exactly as uhp-daemon."""

    def __new__(cls, config: Optional[_PathLike] = None) -> Decoder: ...
    def feed(self, frames: Any) -> Tuple[np.ndarray, np.ndarray]:
        """A can.Message, an iterable of them or a CAN_FRAME_DTYPE array: (samples, messages)."""
    def idle(self, now: Optional[float] = None) -> Tuple[np.ndarray, np.ndarray]:
        """No frame until ``now`` (s since the epoch): (samples, messages)."""
    def finish(self) -> Tuple[np.ndarray, np.ndarray]:
        """Close the open cycle: (samples, messages)."""
    @property
    def counters(self) -> Dict[str, int]: ...
    @property
    def params(self) -> Params: ...
    @property
    def estimator_config(self) -> Dict[str, Any]: ...

@final
class SimulatedRobot:
    """The simulated robot's CAN frames (uhp-daemon's sim source)."""

    def __new__(cls, config: Optional[_PathLike] = None, **sim: Any) -> SimulatedRobot: ...
    def frames(self, cycles: int) -> np.ndarray:
        """The frames of the next ``cycles`` samples: a CAN_FRAME_DTYPE array."""
    @property
    def frames_per_cycle(self) -> int: ...
    @property
    def encode_clamped(self) -> int: ...

@final
class Subscriber:
    """A subscriber to the daemon's iceoryx2 estimates (``root``: the daemon's
    ``outputs.iceoryx2_root``, e.g. ``/run/uhp-daemon/iceoryx2``; None: the shared /tmp root)."""

    def __new__(
        cls,
        service: str = ...,  # "uhp/estimate"
        subscriber_buffer: int = 1024,
        max_subscribers: int = 8,
        root: Optional[_PathLike] = None,
    ) -> Subscriber: ...
    def receive(self, timeout: float = 1.0, max: Optional[int] = None) -> np.ndarray:
        """Every message received so far (waiting up to ``timeout`` s): MESSAGE_DTYPE array."""
    @property
    def dropped(self) -> int: ...
    @property
    def service(self) -> str: ...
    def close(self) -> None: ...
    def __enter__(self) -> Subscriber: ...
    def __exit__(self, _a: Any, _b: Any, _c: Any) -> None: ...
