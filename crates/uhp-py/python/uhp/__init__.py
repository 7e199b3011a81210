"""uhp: the Universal Haptic Pantograph (wrist mode) model in Python.

The model, estimator and simulator are the project's Rust crates (uhp-kin,
uhp-dyn) compiled into ``uhp._uhp``; this package re-exports them and adds
the pure-Python helpers (records to pandas, flag names).

Conventions of every model function:

* the first argument is a :class:`Params` (if the Rust function takes one);
* each array argument is one sample (shape ``(k,)``, e.g. ``(3,)`` for x_Tr)
  or N samples (shape ``(N, k)``); a single sample broadcasts against a
  batch; the loop over N runs in Rust with the GIL released;
* bad shapes, non-numeric dtypes, NaN or infinite inputs raise ValueError;
* a function whose Rust version can fail (``Result``) returns its value(s)
  followed by a boolean ``ok`` mask; rows the model cannot answer (out of
  workspace, off the sphere, no real root) are NaN with ``ok`` False;
* a batch of at least 4,096 samples is shared by ``get_num_threads()``
  threads (``UHP_NUM_THREADS`` at import, else every core;
  ``set_num_threads(n)`` changes it).
"""
from __future__ import annotations

from . import _uhp
from ._uhp import (
    __version__,
    CAN_FRAME_DTYPE,
    CYCLE_FLAGS,
    ESTIMATE_DTYPE,
    ESTIMATE_FIELDS,
    FLAG_NAMES,
    HEADER_DTYPE,
    HEADER_FIELDS,
    MESSAGE_DTYPE,
    Decoder,
    SimulatedRobot,
    identify,
    load_config,
    GRAVITY,
    SAMPLE_DTYPE,
    TRUTH_DTYPE,
    Estimator,
    MomentumObserver,
    Params,
    Simulator,
    cable_directions,
    cable_lengths,
    contact_force_estimate,
    contact_force_min_norm,
    contact_velocity,
    coriolis,
    coriolis_matrix,
    dynamics_terms,
    elongation_from_motor_torque,
    f_cn_observable,
    f_tr_tangent,
    f_tr_tangent_from_contact,
    forward_dynamics,
    get_num_threads,
    gravity,
    inclinometer_from_q,
    inverse_dynamics,
    jacobian_x,
    kinetic_energy,
    mass_matrix,
    mass_matrix_derivative,
    motor_torque,
    pose,
    potential_energy,
    q_from_inclinometer,
    q_from_x_tr,
    sea_forward_kinematics,
    sea_inverse_kinematics,
    set_num_threads,
    slider_d1,
    spring_elongation,
    spring_torque_from_motor,
    spring_torques,
    tensions,
    tilt,
    transmission_force,
    x_cn_from_q,
    x_cn_from_x_tr,
    x_tr_from_q,
)
from . import canbus, live, logs
from .canbus import decode, play, run
from .logs import McapLog, read_mcap
from .records import FLAGS, flag_names, to_dataframe

__all__ = [
    "__version__",
    "CAN_FRAME_DTYPE",
    "CYCLE_FLAGS",
    "Decoder",
    "HEADER_DTYPE",
    "HEADER_FIELDS",
    "MESSAGE_DTYPE",
    "McapLog",
    "SimulatedRobot",
    "canbus",
    "decode",
    "identify",
    "live",
    "load_config",
    "example_config",
    "logs",
    "play",
    "read_mcap",
    "run",
    "ESTIMATE_DTYPE",
    "ESTIMATE_FIELDS",
    "FLAGS",
    "FLAG_NAMES",
    "GRAVITY",
    "SAMPLE_DTYPE",
    "TRUTH_DTYPE",
    "Estimator",
    "MomentumObserver",
    "Params",
    "Simulator",
    "cable_directions",
    "cable_lengths",
    "contact_force_estimate",
    "contact_force_min_norm",
    "contact_velocity",
    "coriolis",
    "coriolis_matrix",
    "dynamics_terms",
    "elongation_from_motor_torque",
    "f_cn_observable",
    "f_tr_tangent",
    "f_tr_tangent_from_contact",
    "flag_names",
    "forward_dynamics",
    "get_num_threads",
    "gravity",
    "inclinometer_from_q",
    "inverse_dynamics",
    "jacobian_x",
    "kinetic_energy",
    "mass_matrix",
    "mass_matrix_derivative",
    "motor_torque",
    "pose",
    "potential_energy",
    "q_from_inclinometer",
    "q_from_x_tr",
    "sea_forward_kinematics",
    "sea_inverse_kinematics",
    "set_num_threads",
    "slider_d1",
    "spring_elongation",
    "spring_torque_from_motor",
    "spring_torques",
    "tensions",
    "tilt",
    "to_dataframe",
    "transmission_force",
    "x_cn_from_q",
    "x_cn_from_x_tr",
    "x_tr_from_q",
]


def example_config(directory=None):
    """The example daemon configuration the package carries (the simulated
    robot with a patient: ``sim.toml`` and its DBC ``uhp.dbc``, the
    repository's ``config/`` files), written into ``directory`` (default: a
    new temporary directory); returns the path of ``sim.toml``, e.g. for
    ``Params.from_toml`` or ``load_config``."""
    import pathlib
    import tempfile

    if directory is None:
        directory = tempfile.mkdtemp(prefix="uhp-example-config-")
    return pathlib.Path(_uhp.write_example_config(directory))
