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
    m.add(
        "ESTIMATE_FIELDS",
        records::table_to_py(&uhp_dyn::Estimate::FIELDS),
    )?;
    m.add("TRUTH_DTYPE", records::truth_layout().dtype(py)?)?;
    m.add("GRAVITY", uhp_kin::GRAVITY)?;
    flags(m)?;
    daemon::add(m)?;
    Ok(())
}

/// The Estimate flag bits (uhp_dyn::FLAG_NAMES) as module constants FLAG_*
/// and the dict FLAG_NAMES; FLAG_UNTRUSTED is the mask of the untrusted ones.
fn flags(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let names = pyo3::types::PyDict::new(m.py());
    for (name, bit) in uhp_dyn::FLAG_NAMES {
        m.add(format!("FLAG_{name}").as_str(), bit)?;
        names.set_item(name, bit)?;
    }
    m.add("FLAG_NAMES", names)?;
    m.add("FLAG_UNTRUSTED", uhp_dyn::Flags::UNTRUSTED.0)?;
    Ok(())
}
