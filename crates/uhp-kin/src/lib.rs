//! # uhp-kin: kinematics of the Universal Haptic Pantograph (wrist mode)
//!
//! `#![no_std]`, no `alloc`. The model is the one `docs/model.md` documents
//! (section numbers in these docs are that page's): the SEA cable kinematics
//! (paper Eqs. 1-8 with the corrected lower-spring sign, Sec. 3) and the
//! pantograph linkage (Eqs. 13-17, Sec. 4) in the generalized coordinates
//! q = (alpha, beta).
//!
//! Every formula is written once, generic over [`Real`]; derivatives come
//! from evaluating it on [`Dual`] numbers.
#![no_std]
#![forbid(unsafe_code)]
// The negated comparisons (`!(x > y)`) reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod dual;
pub mod error;
pub mod model;
pub mod pantograph;
pub mod params;
pub mod real;
pub mod sea;
pub mod vec3;

pub use dual::Dual;
pub use error::KinError;
pub use model::Model;
pub use pantograph::{
    contact_velocity, inclinometer_from_q, inclinometer_from_x_tr, jacobian_x, linkage,
    linkage_checked, pose, q_and_axis_from_inclinometer, q_from_inclinometer, q_from_x_tr,
    q_from_x_tr_checked, slider_d1, tilt, x_cn_from_q, x_cn_from_x_tr, x_tr_from_axis, x_tr_from_q,
    Linkage, Pose,
};
pub use params::{Inertia, ParamError, Params, GRAVITY};
pub use real::{F64s, Failed, LaneMask, Lanes, Real, Single};
pub use sea::{
    cable_directions, cable_geometry, cable_geometry_g, cable_lengths, elongations_from_lengths_g,
    sea_forward_kinematics, sea_forward_kinematics_checked, sea_inverse_kinematics,
    spring_elongation, spring_elongation_from_lengths,
};
pub use vec3::V3;
