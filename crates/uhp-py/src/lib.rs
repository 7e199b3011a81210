//! Python bindings of the uhp crates: the extension module `uhp._uhp`,
//! re-exported by the pure-Python package `uhp`.
//!
//! A thin layer: every model function is the Rust one, called in a loop over
//! the samples with the GIL released; inputs are checked here (shape, dtype,
//! NaN) so that the model sees only what it accepts.
use pyo3::prelude::*;

mod array;
mod convert;
mod daemon;
mod dynamics;
mod estimator;
mod kin;
mod params;
mod records;

/// The UHP wrist-mode model, estimator and simulator (Rust, via pyo3).
#[pymodule]
fn _uhp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    // The workspace version: the same as `uhp-daemon --version`, the MCAP
    // metadata record, the wheel and the Debian package.
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<params::PyParams>()?;
    m.add_class::<estimator::PyEstimator>()?;
    m.add_class::<estimator::PyObserver>()?;
    m.add_class::<estimator::PySimulator>()?;
    m.add_function(wrap_pyfunction!(kin::cable_lengths, m)?)?;
    m.add_function(wrap_pyfunction!(kin::cable_directions, m)?)?;
    m.add_function(wrap_pyfunction!(kin::spring_elongation, m)?)?;
    m.add_function(wrap_pyfunction!(kin::sea_forward_kinematics, m)?)?;
    m.add_function(wrap_pyfunction!(kin::sea_inverse_kinematics, m)?)?;
    m.add_function(wrap_pyfunction!(kin::x_tr_from_q, m)?)?;
    m.add_function(wrap_pyfunction!(kin::q_from_x_tr, m)?)?;
    m.add_function(wrap_pyfunction!(kin::slider_d1, m)?)?;
    m.add_function(wrap_pyfunction!(kin::x_cn_from_x_tr, m)?)?;
    m.add_function(wrap_pyfunction!(kin::x_cn_from_q, m)?)?;
    m.add_function(wrap_pyfunction!(kin::jacobian_x, m)?)?;
    m.add_function(wrap_pyfunction!(kin::pose, m)?)?;
    m.add_function(wrap_pyfunction!(kin::contact_velocity, m)?)?;
    m.add_function(wrap_pyfunction!(kin::inclinometer_from_q, m)?)?;
    m.add_function(wrap_pyfunction!(kin::q_from_inclinometer, m)?)?;
    m.add_function(wrap_pyfunction!(kin::tilt, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::tensions, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::transmission_force, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::spring_torques, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::motor_torque, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::spring_torque_from_motor, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::elongation_from_motor_torque, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::mass_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::mass_matrix_derivative, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::coriolis, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::coriolis_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::gravity, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::kinetic_energy, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::potential_energy, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::inverse_dynamics, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::forward_dynamics, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::contact_force_min_norm, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::f_tr_tangent, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::f_cn_observable, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::f_tr_tangent_from_contact, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::dynamics_terms, m)?)?;
    m.add_function(wrap_pyfunction!(dynamics::contact_force_estimate, m)?)?;
    m.add_function(wrap_pyfunction!(array::set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(array::get_num_threads, m)?)?;
    m.add("SAMPLE_DTYPE", records::sample_layout().dtype(py)?)?;
    m.add("ESTIMATE_DTYPE", records::estimate_layout().dtype(py)?)?;
    m.add("TRUTH_DTYPE", records::truth_layout().dtype(py)?)?;
    m.add("GRAVITY", uhp_kin::GRAVITY)?;
    flags(m)?;
    daemon::add(m)?;
    Ok(())
}

/// The Estimate flag bits (uhp_dyn::Flags) as module constants FLAG_*.
fn flags(m: &Bound<'_, PyModule>) -> PyResult<()> {
    use uhp_dyn::Flags as F;
    let all = [
        ("SLACK", F::SLACK),
        ("NEAR_SINGULAR", F::NEAR_SINGULAR),
        ("OUT_OF_WORKSPACE", F::OUT_OF_WORKSPACE),
        ("MISSING_INPUT", F::MISSING_INPUT),
        ("STALE_INPUT", F::STALE_INPUT),
        ("SENSOR_DISAGREEMENT", F::SENSOR_DISAGREEMENT),
        ("PREDICTED_ONLY", F::PREDICTED_ONLY),
        ("TIME_JUMP", F::TIME_JUMP),
        ("WARMING_UP", F::WARMING_UP),
        ("OUT_OF_RANGE", F::OUT_OF_RANGE),
        ("DYNAMICS_INVALID", F::DYNAMICS_INVALID),
        ("INCOMPLETE_CYCLE", F::INCOMPLETE_CYCLE),
        ("SENSOR_STUCK", F::SENSOR_STUCK),
        ("SLACK_A", F::slack(0)),
        ("SLACK_B", F::slack(1)),
        ("SLACK_C", F::slack(2)),
        ("SLACK_D", F::slack(3)),
        ("UNTRUSTED", F::UNTRUSTED),
    ];
    for (name, f) in all {
        m.add(format!("FLAG_{name}").as_str(), f.0)?;
    }
    Ok(())
}
