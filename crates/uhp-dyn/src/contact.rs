//! The stateless core of one estimate as one call: from the drum angles, the
//! potentiometers and q', q'' to the minimum-norm contact force (spec Sec. 4,
//! paper Eqs. 9-10 and 13-20).
//!
//! The same numbers as chaining `sea_forward_kinematics`, `q_from_x_tr`,
//! `dynamics_terms`, `spring_elongation`, `tensions`, `transmission_force`,
//! `DynTerms::contact_torque` and `contact_force_min_norm` (bit for bit,
//! tested), without the work the chain repeats: the cables' lengths and
//! directions once, no gimbal angles, `max_tilt` (an asin) once per model.
use nalgebra::{Matrix2, Matrix3x2, Vector2, Vector3};
use uhp_kin::{
    cable_geometry, q_from_x_tr, sea_forward_kinematics, spring_elongation_from_lengths, KinError,
    ParamError, Params,
};

use crate::pantograph::{contact_force_min_norm, dynamics_terms_lean};
use crate::sea::{tensions, transmission_force_from_directions};

/// Checked parameters with what every call derives from them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForceModel {
    params: Params,
    max_tilt: f64,
}

/// Everything the core computes for one sample (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForceEstimate {
    /// P_Tr from the SEA forward kinematics (Eqs. 1-8).
    pub x_tr: Vector3<f64>,
    /// q = (alpha, beta) on the sphere of P_Tr.
    pub q: Vector2<f64>,
    /// The handle's contact point x_Cn(q) and its Jacobians J_Tr, J_Cn.
    pub x_cn: Vector3<f64>,
    pub j_tr: Matrix3x2<f64>,
    pub j_cn: Matrix3x2<f64>,
    /// Spring elongations d_A..d_D, cable tensions (Eq. 9) and slack flags.
    pub elongation: [f64; 4],
    pub tension: [f64; 4],
    pub slack: [bool; 4],
    /// F_Tr (Eq. 10).
    pub f_tr: Vector3<f64>,
    /// M(q), c(q, q'), g(q) (Eqs. 13-20).
    pub m: Matrix2<f64>,
    pub c: Vector2<f64>,
    pub g: Vector2<f64>,
    /// tau_c = M q'' + c + g - J_Tr^T F_Tr.
    pub tau_c: Vector2<f64>,
    /// The minimum-norm F_Cn = J_Cn (J_Cn^T J_Cn)^-1 tau_c and the unit
    /// normal of the plane the handle moves in (the unobservable direction).
    pub f_cn: Vector3<f64>,
    pub normal: Vector3<f64>,
    /// The bar is within `near_singular_margin` of its largest tilt.
    pub near_singular: bool,
}

impl ContactForceModel {
    pub fn new(params: Params) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(ContactForceModel {
            max_tilt: params.max_tilt(),
            params,
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The core for drum angles q_m, potentiometers (d_A, d_B) and q', q''.
    /// A non-finite input or a pose outside the workspace is an error.
    pub fn estimate(
        &self,
        q_m: &Vector2<f64>,
        d_ab: &Vector2<f64>,
        qd: &Vector2<f64>,
        qdd: &Vector2<f64>,
    ) -> Result<ContactForceEstimate, KinError> {
        let p = &self.params;
        if !qdd.iter().all(|v| v.is_finite()) {
            return Err(KinError::NotFinite);
        }
        let x_tr = sea_forward_kinematics(p, q_m, d_ab)?;
        let q = q_from_x_tr(p, &x_tr)?;
        let t = dynamics_terms_lean(p, &q, qd, self.max_tilt)?;
        let (lengths, u) = cable_geometry(p, &x_tr);
        let elongation = spring_elongation_from_lengths(p, &lengths, q_m);
        let (tension, slack) = tensions(p, &elongation);
        let f_tr = transmission_force_from_directions(&u, &tension);
        let tau_c = t.contact_torque(qdd, &f_tr);
        let (f_cn, normal) = contact_force_min_norm(&t.j_cn, &tau_c)?;
        Ok(ContactForceEstimate {
            x_tr,
            q,
            x_cn: t.x_cn,
            j_tr: t.j_tr,
            j_cn: t.j_cn,
            elongation,
            tension,
            slack,
            f_tr,
            m: t.m,
            c: t.c,
            g: t.g,
            tau_c,
            f_cn,
            normal,
            near_singular: t.near_singular,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pantograph::dynamics_terms;
    use crate::sea::transmission_force;
    use uhp_kin::spring_elongation;

    /// Bit for bit the chain of public functions, over the workspace.
    #[test]
    fn equals_the_chain_of_model_functions() {
        let p = Params::default();
        let model = ContactForceModel::new(p).unwrap();
        let mut n = 0;
        for i in 0..15 {
            for j in 0..15 {
                let q = Vector2::new(-0.25 + 0.035 * i as f64, -0.25 + 0.035 * j as f64);
                let x = uhp_kin::x_tr_from_q(&p, &q);
                let q_m = Vector2::new(0.3 * q[0] - 0.1, 0.2 * q[1] + 0.05);
                let d_ab = uhp_kin::sea_inverse_kinematics(&p, &x, &q_m);
                let qd = Vector2::new(0.7 - 0.1 * i as f64, 0.05 * j as f64 - 0.3);
                let qdd = Vector2::new(3.0 - 0.4 * j as f64, 0.2 * i as f64 - 1.5);
                let got = match model.estimate(&q_m, &d_ab, &qd, &qdd) {
                    Ok(e) => e,
                    Err(e) => {
                        // Then the chain fails too.
                        let chain = sea_forward_kinematics(&p, &q_m, &d_ab)
                            .and_then(|x| q_from_x_tr(&p, &x))
                            .and_then(|q| dynamics_terms(&p, &q, &qd));
                        assert!(chain.is_err(), "{e:?} at {q:?}");
                        continue;
                    }
                };
                let x_tr = sea_forward_kinematics(&p, &q_m, &d_ab).unwrap();
                let q = q_from_x_tr(&p, &x_tr).unwrap();
                let t = dynamics_terms(&p, &q, &qd).unwrap();
                let elong = spring_elongation(&p, &x_tr, &q_m);
                let (tension, slack) = tensions(&p, &elong);
                let f_tr = transmission_force(&p, &x_tr, &tension);
                let tau_c = t.contact_torque(&qdd, &f_tr);
                let (f_cn, normal) = contact_force_min_norm(&t.j_cn, &tau_c).unwrap();
                let want = ContactForceEstimate {
                    x_tr,
                    q,
                    x_cn: t.x_cn,
                    j_tr: t.j_tr,
                    j_cn: t.j_cn,
                    elongation: elong,
                    tension,
                    slack,
                    f_tr,
                    m: t.m,
                    c: t.c,
                    g: t.g,
                    tau_c,
                    f_cn,
                    normal,
                    near_singular: t.near_singular,
                };
                assert_eq!(got, want);
                n += 1;
            }
        }
        assert!(n > 150, "only {n} poses inside the workspace");
    }

    #[test]
    fn bad_input_is_an_error() {
        let model = ContactForceModel::new(Params::default()).unwrap();
        let z = Vector2::zeros();
        let nan = Vector2::new(f64::NAN, 0.0);
        assert_eq!(model.estimate(&z, &z, &z, &nan), Err(KinError::NotFinite));
        assert_eq!(model.estimate(&nan, &z, &z, &z), Err(KinError::NotFinite));
        assert_eq!(model.estimate(&z, &z, &nan, &z), Err(KinError::NotFinite));
        // Springs stretched far beyond the workspace.
        let far = Vector2::new(0.5, -0.5);
        assert!(model.estimate(&z, &far, &z, &z).is_err());
        let mut p = Params::default();
        p.l3 = -1.0;
        assert!(ContactForceModel::new(p).is_err());
    }
}
