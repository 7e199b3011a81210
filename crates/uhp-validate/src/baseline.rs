//! The plain baseline of the validation: backward differences, a 2nd-order
//! Butterworth low-pass at 15 Hz, inverse dynamics with nominal parameters.
//! Written here, not in the estimator, so that the estimator's gain over
//! textbook signal processing is measured.
//!
//! The measured channels (pose, drum angles, motor torques, force sensor)
//! are used as measured; the low-pass is on the backward differences
//! (q' = LP(D q), q'' = LP(D q')), the textbook way to make derivatives
//! usable. (Low-passing the pose as well delays it by about 15 ms: 1.2 mm of
//! x_Cn on test 1, ten times the reference plain figure.) The filters run once
//! per received sample with their 1 kHz coefficients; the differences divide
//! by the real time step.
use nalgebra::{Vector2, Vector3};
use uhp_dyn::biquad::Biquad;
use uhp_dyn::pantograph::{
    contact_force_min_norm, dynamics_terms, f_tr_tangent, f_tr_tangent_from_contact,
};
use uhp_dyn::sea::{elongation_from_motor_torque, spring_torques, tensions, transmission_force};
use uhp_dyn::{Estimate, Flags, PoseSource, Sample};
use uhp_kin::{
    q_from_inclinometer, q_from_x_tr, sea_forward_kinematics, spring_elongation, Params,
};

/// Cut-off of the plain baseline's low-pass (Hz).
pub const CUTOFF_HZ: f64 = 15.0;

/// Backward difference, filter, backward difference, filter.
#[derive(Clone, Copy, Debug)]
struct Differentiator {
    lp: [Biquad; 2],
    last: Option<(f64, f64)>,
}

impl Differentiator {
    fn new(fs: f64) -> Self {
        Self {
            lp: [Biquad::butterworth(CUTOFF_HZ, fs); 2],
            last: None,
        }
    }

    /// (x, x', x'') for a sample x of time step dt.
    fn step(&mut self, x: f64, dt: f64) -> [f64; 3] {
        let (v, a) = match self.last {
            None => (self.lp[0].step(0.0), self.lp[1].step(0.0)),
            Some((x0, v0)) => {
                let v = self.lp[0].step((x - x0) / dt);
                (v, self.lp[1].step((v - v0) / dt))
            }
        };
        self.last = Some((x, v));
        [x, v, a]
    }
}

/// The plain estimator; its output uses the estimator's [`Estimate`] layout
/// (fields it does not compute stay NaN).
#[derive(Clone, Debug)]
pub struct PlainEstimator {
    params: Params,
    pose_source: PoseSource,
    /// Inverse-variance weights of the SEA and inclinometer poses when fused.
    sigma: [f64; 2],
    q: [Differentiator; 2],
    q_m: [Differentiator; 2],
    last_t: Option<f64>,
    nominal_dt: f64,
}

impl PlainEstimator {
    pub fn new(params: Params, pose_source: PoseSource, sigma_sea: f64, sigma_incl: f64) -> Self {
        let fs = 1000.0;
        Self {
            params,
            pose_source,
            sigma: [sigma_sea, sigma_incl],
            q: [Differentiator::new(fs); 2],
            q_m: [Differentiator::new(fs); 2],
            last_t: None,
            nominal_dt: 1.0 / fs,
        }
    }

    fn pose(&self, s: &Sample) -> Option<Vector2<f64>> {
        let p = &self.params;
        let sea = sea_forward_kinematics(p, &Vector2::from(s.q_m), &Vector2::from(s.d_ab))
            .and_then(|x| q_from_x_tr(p, &x))
            .ok();
        let inc = s
            .inclinometer
            .and_then(|v| q_from_inclinometer(&Vector2::from(v)).ok());
        match self.pose_source {
            PoseSource::Sea => sea,
            PoseSource::Inclinometer => inc,
            PoseSource::Fused => match (sea, inc) {
                (Some(a), Some(b)) => {
                    let (wa, wb) = (self.sigma[0].powi(-2), self.sigma[1].powi(-2));
                    Some((a * wa + b * wb) / (wa + wb))
                }
                (a, b) => a.or(b),
            },
        }
    }

    pub fn step(&mut self, s: &Sample) -> Estimate {
        let p = self.params;
        let dt = self.last_t.map_or(self.nominal_dt, |t0| s.t - t0);
        self.last_t = Some(s.t);
        let mut e = Estimate::invalid(s.t, Flags::empty());
        let Some(qm) = self.pose(s) else {
            e.flags = (Flags::OUT_OF_WORKSPACE | Flags::DYNAMICS_INVALID).0;
            return e;
        };
        let [qa, qb] = [self.q[0].step(qm[0], dt), self.q[1].step(qm[1], dt)];
        let [ma, mb] = [
            self.q_m[0].step(s.q_m[0], dt),
            self.q_m[1].step(s.q_m[1], dt),
        ];
        let q = Vector2::new(qa[0], qb[0]);
        let qd = Vector2::new(qa[1], qb[1]);
        let qdd = Vector2::new(qa[2], qb[2]);
        e.q = q.into();
        e.qd = qd.into();
        e.qdd = qdd.into();
        let Ok(terms) = dynamics_terms(&p, &q, &qd) else {
            e.flags = (Flags::OUT_OF_WORKSPACE | Flags::DYNAMICS_INVALID).0;
            return e;
        };
        e.x_tr = terms.x_tr.into();
        e.x_cn = terms.x_cn.into();
        e.x_cn_dot = terms.x_cn_dot.into();
        e.tilt = terms.tilt;
        let q_m = Vector2::new(ma[0], mb[0]);
        let elong = spring_elongation(&p, &terms.x_tr, &q_m);
        let (tension, _) = tensions(&p, &elong);
        let f_tr = transmission_force(&p, &terms.x_tr, &tension);
        e.elongation = elong;
        e.tension = tension;
        e.f_tr = f_tr.into();
        e.tau_s = spring_torques(&p, &tension).into();
        if let Ok(t) = f_tr_tangent(&terms.j_tr, &f_tr) {
            e.f_tr_tangent = t.into();
        }
        let tau_c = terms.contact_torque(&qdd, &f_tr);
        e.tau_c = tau_c.into();
        if let Ok((f, n)) = contact_force_min_norm(&terms.j_cn, &tau_c) {
            e.f_cn = f.into();
            e.f_cn_unobservable = n.into();
        }
        if let Some(tm) = s.tau_m {
            let tm = Vector2::from(tm);
            let qd_m = Vector2::new(ma[1], mb[1]);
            let qdd_m = Vector2::new(ma[2], mb[2]);
            if let Ok(d) = elongation_from_motor_torque(&p, &terms.x_tr, &tm, &qd_m, &qdd_m) {
                e.d_ab_from_torque = d.into();
            }
        }
        if let Some(f) = s.f_cn {
            let f = Vector3::from(f);
            if let Ok(t) = f_tr_tangent_from_contact(&terms, &qdd, &f) {
                e.f_tr_tangent_from_f_cn = t.into();
            }
        }
        e
    }
}
