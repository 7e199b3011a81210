//! The stateless core of one estimate as one call: from the drum angles, the
//! potentiometers and q', q'' to the minimum-norm contact force (docs/model.md Sec. 6,
//! paper Eqs. 9-10 and 13-20).
//!
//! The same numbers as chaining `sea_forward_kinematics`, `q_from_x_tr`,
//! `dynamics_terms`, `spring_elongation`, `tensions`, `transmission_force`,
//! `DynTerms::contact_torque` and `contact_force_min_norm` (bit for bit,
//! tested), without the work the chain repeats: the cables' lengths and
//! directions once, no gimbal angles, `max_tilt` (an asin) once per model,
//! the near-singular flag without the tilt's atan2.
//!
//! [`ContactForceModel::estimate_lanes`] runs the same generic code on `L`
//! samples at once (SIMD lanes, `uhp_kin::F64s`): each result is
//! [`ContactForceModel::estimate`]'s bit for bit, errors included.
use nalgebra::{Matrix2, Matrix3x2, Vector2, Vector3};
use uhp_kin::{
    cable_geometry_g, elongations_from_lengths_g, q_from_x_tr_checked,
    sea_forward_kinematics_checked, F64s, KinError, LaneMask, Lanes, Model, Params,
};

use crate::pantograph::{contact_force_min_norm_g, dynamics_terms_impl, Tilt, TiltLimit};
use crate::sea::{tensions_g, transmission_force_g};

/// The lane width [`ContactForceModel::estimate_lanes`] runs fastest at:
/// measured (benches/pipeline.rs `cpu contact_force_estimate2/4/8`), 4 beats
/// 2 and 8 both in a portable (SSE2) and a `target-cpu=native` build.
pub const LANES: usize = 4;

/// One sample's inputs to the core (SI units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ContactForceInput {
    /// Drum angles q_m1, q_m2 (rad).
    pub q_m: Vector2<f64>,
    /// Potentiometer elongations d_A, d_B (m).
    pub d_ab: Vector2<f64>,
    /// q' and q'' (rad/s, rad/s^2).
    pub qd: Vector2<f64>,
    pub qdd: Vector2<f64>,
}

/// Checked parameters with what every call derives from them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForceModel {
    model: Model,
    tilt: TiltLimit,
}

/// Everything the core computes for one sample (SI units); with `V` lanes
/// (`uhp_kin::F64s`), for several samples side by side.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForceEstimate<V: Lanes = f64> {
    /// P_Tr from the SEA forward kinematics (Eqs. 1-8).
    pub x_tr: Vector3<V>,
    /// q = (alpha, beta) on the sphere of P_Tr.
    pub q: Vector2<V>,
    /// The handle's contact point x_Cn(q) and its Jacobians J_Tr, J_Cn.
    pub x_cn: Vector3<V>,
    pub j_tr: Matrix3x2<V>,
    pub j_cn: Matrix3x2<V>,
    /// Spring elongations d_A..d_D, cable tensions (Eq. 9) and slack flags.
    pub elongation: [V; 4],
    pub tension: [V; 4],
    pub slack: [V::Mask; 4],
    /// F_Tr (Eq. 10).
    pub f_tr: Vector3<V>,
    /// M(q), c(q, q'), g(q) (Eqs. 13-20).
    pub m: Matrix2<V>,
    pub c: Vector2<V>,
    pub g: Vector2<V>,
    /// tau_c = M q'' + c + g - J_Tr^T F_Tr.
    pub tau_c: Vector2<V>,
    /// The minimum-norm F_Cn = J_Cn (J_Cn^T J_Cn)^-1 tau_c and the unit
    /// normal of the plane the handle moves in (the unobservable direction).
    pub f_cn: Vector3<V>,
    pub normal: Vector3<V>,
    /// The bar is within `near_singular_margin` of its largest tilt.
    pub near_singular: V::Mask,
}

impl<const L: usize> ContactForceEstimate<F64s<L>> {
    /// Lane `k` written into one sample's estimate, field by field in place:
    /// building a whole estimate and moving it in costs a 384-byte copy per
    /// lane (7 % of the lanes' time, perf).
    #[inline(always)]
    fn write_lane(&self, k: usize, o: &mut ContactForceEstimate) {
        let v = |x: &F64s<L>| x.0[k];
        let m = |x: &LaneMask<L>| x.0[k];
        o.x_tr = self.x_tr.map(|x| v(&x));
        o.q = self.q.map(|x| v(&x));
        o.x_cn = self.x_cn.map(|x| v(&x));
        o.j_tr = self.j_tr.map(|x| v(&x));
        o.j_cn = self.j_cn.map(|x| v(&x));
        o.elongation = self.elongation.each_ref().map(v);
        o.tension = self.tension.each_ref().map(v);
        o.slack = self.slack.each_ref().map(m);
        o.f_tr = self.f_tr.map(|x| v(&x));
        o.m = self.m.map(|x| v(&x));
        o.c = self.c.map(|x| v(&x));
        o.g = self.g.map(|x| v(&x));
        o.tau_c = self.tau_c.map(|x| v(&x));
        o.f_cn = self.f_cn.map(|x| v(&x));
        o.normal = self.normal.map(|x| v(&x));
        o.near_singular = m(&self.near_singular);
    }
}

impl ContactForceEstimate {
    /// Every number zero, every flag false: a slot to write into.
    fn zero() -> Self {
        ContactForceEstimate {
            x_tr: Vector3::zeros(),
            q: Vector2::zeros(),
            x_cn: Vector3::zeros(),
            j_tr: Matrix3x2::zeros(),
            j_cn: Matrix3x2::zeros(),
            elongation: [0.0; 4],
            tension: [0.0; 4],
            slack: [false; 4],
            f_tr: Vector3::zeros(),
            m: Matrix2::zeros(),
            c: Vector2::zeros(),
            g: Vector2::zeros(),
            tau_c: Vector2::zeros(),
            f_cn: Vector3::zeros(),
            normal: Vector3::zeros(),
            near_singular: false,
        }
    }
}

impl ContactForceModel {
    pub fn new(model: Model) -> Self {
        ContactForceModel {
            tilt: TiltLimit::new(&model),
            model,
        }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn params(&self) -> &Params {
        self.model.params()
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
        let a = |v: &Vector2<f64>| [v[0], v[1]];
        self.estimate_g(a(q_m), a(d_ab), a(qd), a(qdd), &mut ())
    }

    /// [`Self::estimate`] for `L` samples at once, in SIMD lanes: `out[k]`
    /// becomes `estimate` of `inputs[k]` bit for bit, errors included (a
    /// lane that fails a check is recomputed alone, for its exact error).
    /// No heap, no panic. [`LANES`] is the width to use; the results are
    /// written in place (a returned array would be copied once more).
    pub fn estimate_lanes<const L: usize>(
        &self,
        inputs: &[ContactForceInput; L],
        out: &mut [Result<ContactForceEstimate, KinError>; L],
    ) {
        let (all, failed) = self.estimate_in_lanes(inputs);
        for (k, (out, x)) in out.iter_mut().zip(inputs).enumerate() {
            match &all {
                Ok(e) if !failed.0[k] => {
                    if out.is_err() {
                        *out = Ok(ContactForceEstimate::zero());
                    }
                    if let Ok(o) = out {
                        e.write_lane(k, o);
                    }
                }
                _ => *out = self.estimate(&x.q_m, &x.d_ab, &x.qd, &x.qdd),
            }
        }
    }

    /// The core on `L` samples side by side, and the lanes that failed a
    /// check: a lane not in the mask is [`Self::estimate`] of its input bit
    /// for bit; the numbers of a failed lane mean nothing (its error is
    /// `estimate` of that input). For callers that read the lanes straight
    /// into their own layout; [`Self::estimate_lanes`] gives per-sample
    /// results.
    #[inline(always)]
    pub fn estimate_in_lanes<const L: usize>(
        &self,
        inputs: &[ContactForceInput; L],
    ) -> (Result<ContactForceEstimate<F64s<L>>, KinError>, LaneMask<L>) {
        let lanes = |f: fn(&ContactForceInput) -> &Vector2<f64>| {
            [0, 1].map(|i| F64s(core::array::from_fn(|k| f(&inputs[k])[i])))
        };
        let mut failed = LaneMask::<L>::default();
        let all = self.estimate_g(
            lanes(|x| &x.q_m),
            lanes(|x| &x.d_ab),
            lanes(|x| &x.qd),
            lanes(|x| &x.qdd),
            &mut failed,
        );
        (all, failed)
    }

    /// The one implementation of the core, for one sample or for lanes
    /// (Eqs. 1-8, 9-10, 13-20; see the module doc).
    #[inline(always)]
    fn estimate_g<V: Lanes>(
        &self,
        q_m: [V; 2],
        d_ab: [V; 2],
        qd: [V; 2],
        qdd: [V; 2],
        failed: &mut V::Failed,
    ) -> Result<ContactForceEstimate<V>, KinError> {
        let p = &self.model;
        let finite = qdd[0].is_finite() & qdd[1].is_finite();
        V::check(failed, finite, KinError::NotFinite)?;
        let x_tr = sea_forward_kinematics_checked(p, q_m, d_ab, failed)?;
        let q = q_from_x_tr_checked(p, x_tr, failed)?;
        let t = dynamics_terms_impl(p, q, qd, Tilt::Flag(&self.tilt), false, failed)?;
        let (lengths, u) = cable_geometry_g(p, x_tr);
        let elongation = elongations_from_lengths_g(p, lengths, q_m);
        let (tension, slack) = tensions_g(p, &elongation);
        let f_tr = transmission_force_g(&u, &tension);
        let tau_c = t.contact_torque_g(qdd, f_tr);
        let (f_cn, normal) = contact_force_min_norm_g(&t.j_cn, tau_c, failed)?;
        Ok(ContactForceEstimate {
            x_tr: x_tr.na(),
            q: Vector2::new(q[0], q[1]),
            x_cn: t.x_cn,
            j_tr: t.j_tr,
            j_cn: t.j_cn,
            elongation,
            tension,
            slack,
            f_tr: f_tr.na(),
            m: t.m,
            c: t.c,
            g: t.g,
            tau_c: Vector2::new(tau_c[0], tau_c[1]),
            f_cn: f_cn.na(),
            normal: normal.na(),
            near_singular: t.near_singular,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pantograph::{contact_force_min_norm, dynamics_terms};
    use crate::sea::{tensions, transmission_force};
    use uhp_kin::{q_from_x_tr, sea_forward_kinematics, spring_elongation};

    /// Bit for bit the chain of public functions, over the workspace.
    #[test]
    fn equals_the_chain_of_model_functions() {
        let p = Params::default();
        let model = ContactForceModel::new(Model::new(p).unwrap());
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
                        assert_eq!(chain, Err(e), "at {q:?}");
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

    extern crate std;
    use std::vec::Vec;

    /// Every f64 of a result as bits (so 0.0 and -0.0 differ) with its flags.
    fn bits(r: &Result<ContactForceEstimate, KinError>) -> Result<(Vec<u64>, Vec<bool>), KinError> {
        let e = r.as_ref().map_err(|e| *e)?;
        let f: Vec<u64> = (e.x_tr.iter())
            .chain(e.q.iter())
            .chain(e.x_cn.iter())
            .chain(e.j_tr.iter())
            .chain(e.j_cn.iter())
            .chain(e.elongation.iter())
            .chain(e.tension.iter())
            .chain(e.f_tr.iter())
            .chain(e.m.iter())
            .chain(e.c.iter())
            .chain(e.g.iter())
            .chain(e.tau_c.iter())
            .chain(e.f_cn.iter())
            .chain(e.normal.iter())
            .map(|v| v.to_bits())
            .collect();
        let mut flags: Vec<bool> = e.slack.to_vec();
        flags.push(e.near_singular);
        Ok((f, flags))
    }

    /// What one comparison of lanes against the scalar core saw.
    #[derive(Default)]
    struct Seen {
        ok: usize,
        errors: Vec<KinError>,
        slack: usize,
        near_singular: usize,
        /// Groups with both a valid lane and a failed one.
        mixed: usize,
    }

    /// `estimate_lanes::<L>` against `estimate`, sample by sample, bit for bit.
    fn lanes_against_scalar<const L: usize>(
        model: &ContactForceModel,
        inputs: &[ContactForceInput],
        seen: &mut Seen,
    ) {
        // One buffer for every group: the lanes also overwrite earlier results.
        let mut got = [Err(KinError::NotFinite); L];
        for group in inputs.chunks_exact(L) {
            let group: &[ContactForceInput; L] = group.try_into().unwrap();
            model.estimate_lanes(group, &mut got);
            let (_, failed) = model.estimate_in_lanes(group);
            let mut kinds = [false; 2];
            for (k, (x, got)) in group.iter().zip(&got).enumerate() {
                let want = model.estimate(&x.q_m, &x.d_ab, &x.qd, &x.qdd);
                assert_eq!(bits(got), bits(&want), "lanes {L} at {x:?}");
                // A valid sample is served by the lanes, not by the fallback.
                assert_eq!(failed.0[k], want.is_err(), "lane mask at {x:?}");
                match want {
                    Ok(e) => {
                        seen.ok += 1;
                        seen.slack += e.slack.iter().any(|&s| s) as usize;
                        seen.near_singular += e.near_singular as usize;
                        kinds[0] = true;
                    }
                    Err(e) => {
                        seen.errors.push(e);
                        kinds[1] = true;
                    }
                }
            }
            seen.mixed += (kinds[0] && kinds[1]) as usize;
        }
    }

    /// The grid of `equals_the_chain_of_model_functions` in lanes of 2, 4, 8.
    #[test]
    fn lanes_equal_the_scalar_core_over_the_workspace() {
        let p = Params::default();
        let model = ContactForceModel::new(Model::new(p).unwrap());
        let mut inputs = Vec::new();
        for i in 0..16 {
            for j in 0..16 {
                let q = Vector2::new(-0.25 + 0.035 * i as f64, -0.25 + 0.035 * j as f64);
                let x = uhp_kin::x_tr_from_q(&p, &q);
                let q_m = Vector2::new(0.3 * q[0] - 0.1, 0.2 * q[1] + 0.05);
                inputs.push(ContactForceInput {
                    q_m,
                    d_ab: uhp_kin::sea_inverse_kinematics(&p, &x, &q_m),
                    qd: Vector2::new(0.7 - 0.1 * i as f64, 0.05 * j as f64 - 0.3),
                    qdd: Vector2::new(3.0 - 0.4 * j as f64, 0.2 * i as f64 - 1.5),
                });
            }
        }
        let mut seen = Seen::default();
        lanes_against_scalar::<LANES>(&model, &inputs, &mut seen);
        assert!(seen.ok > 150, "only {} poses inside the workspace", seen.ok);
        assert!(seen.near_singular > 0 && seen.mixed > 0);
        lanes_against_scalar::<2>(&model, &inputs, &mut Seen::default());
        lanes_against_scalar::<8>(&model, &inputs, &mut Seen::default());
    }

    /// The near-singular flag (a cross product's sign, the atan2 only
    /// within 1e-9 rad of the threshold) against `dynamics_terms`' atan2
    /// comparison, over tilts at 1e-13 .. 1e-6 rad from the threshold in
    /// several directions, one sample and in lanes: both flags, and the
    /// pose just inside and outside.
    #[test]
    fn near_singular_flag_equals_the_angle_test_at_the_threshold() {
        let p = Params::default();
        let model = ContactForceModel::new(Model::new(p).unwrap());
        let thr = p.max_tilt() - p.near_singular_margin;
        let (mut set, mut unset) = (0, 0);
        let mut inputs = Vec::new();
        for k in -60i32..=60 {
            let off = k.signum() as f64 * 1e-13 * 10f64.powf(k.unsigned_abs() as f64 / 10.0);
            for phi in [0.0, 0.7, 2.0, -2.6] {
                // q of the axis tilted by t towards phi.
                let t = thr + if k == 0 { 0.0 } else { off };
                let (st, ct) = (libm::sin(t), libm::cos(t));
                let u = uhp_kin::V3::new(st * libm::cos(phi), st * libm::sin(phi), ct);
                let (a, b) = uhp_kin::pantograph::gimbal_angles(u);
                let q = Vector2::new(a, b);
                let x = uhp_kin::x_tr_from_q(&p, &q);
                let q_m = Vector2::new(0.01, -0.02);
                let d_ab = uhp_kin::sea_inverse_kinematics(&p, &x, &q_m);
                let z = Vector2::zeros();
                let e = model.estimate(&q_m, &d_ab, &z, &z).unwrap();
                let want = dynamics_terms(&p, &e.q, &z).unwrap();
                assert_eq!(e.near_singular, want.near_singular, "tilt offset {off:e}");
                if e.near_singular {
                    set += 1
                } else {
                    unset += 1
                }
                inputs.push(ContactForceInput {
                    q_m,
                    d_ab,
                    qd: z,
                    qdd: z,
                });
            }
        }
        assert!(set > 100 && unset > 100, "{set} set, {unset} unset");
        for g in inputs.chunks_exact(4) {
            let g: &[ContactForceInput; 4] = g.try_into().unwrap();
            let mut got = [Err(KinError::NotFinite); 4];
            model.estimate_lanes(g, &mut got);
            for (x, r) in g.iter().zip(got) {
                let want = model.estimate(&x.q_m, &x.d_ab, &x.qd, &x.qdd).unwrap();
                assert_eq!(r.unwrap().near_singular, want.near_singular);
            }
        }
    }

    /// Random samples over and beyond the workspace, with slack cables,
    /// near-singular poses and bad values (NaN, infinity, stretched springs)
    /// mixed into the groups, so that the selects and the fallback both run.
    #[test]
    fn lanes_equal_the_scalar_core_on_random_and_bad_inputs() {
        let p = Params::default();
        let model = ContactForceModel::new(Model::new(p).unwrap());
        use proptest::prelude::Rng;
        use proptest::test_runner::{RngAlgorithm, TestRng};
        let mut rng = TestRng::deterministic_rng(RngAlgorithm::ChaCha);
        let mut u =
            |a: f64, b: f64| a + (b - a) * ((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64);
        let edge = p.max_tilt();
        let mut inputs = Vec::new();
        for _ in 0..4000 {
            // A tilt up to 5 % beyond the edge, in any direction.
            let (t, phi) = (edge * 1.05 * u(0.0, 1.0).sqrt(), u(-3.2, 3.2));
            let q = Vector2::new(t * libm::cos(phi), t * libm::sin(phi));
            let x = uhp_kin::x_tr_from_q(&p, &q);
            // Drum angles that take some springs below their pretension.
            let q_m = Vector2::new(u(-0.08, 0.08) / p.r_m[0], u(-0.08, 0.08) / p.r_m[1]);
            let mut s = ContactForceInput {
                q_m,
                d_ab: uhp_kin::sea_inverse_kinematics(&p, &x, &q_m),
                qd: Vector2::new(u(-3.0, 3.0), u(-3.0, 3.0)),
                qdd: Vector2::new(u(-30.0, 30.0), u(-30.0, 30.0)),
            };
            let bad = [f64::NAN, f64::INFINITY, -f64::INFINITY, 0.5, -0.5, 1e300];
            if u(0.0, 1.0) < 0.1 {
                let v = bad[(u(0.0, 6.0) as usize).min(5)];
                match (u(0.0, 8.0) as usize).min(7) {
                    0 => s.q_m[0] = v,
                    1 => s.q_m[1] = v,
                    2 => s.d_ab[0] = v,
                    3 => s.d_ab[1] = v,
                    4 => s.qd[0] = v,
                    5 => s.qd[1] = v,
                    6 => s.qdd[0] = v,
                    _ => s.qdd[1] = v,
                }
            }
            inputs.push(s);
        }
        let mut seen = Seen::default();
        lanes_against_scalar::<LANES>(&model, &inputs, &mut seen);
        assert!(seen.ok > 2000 && seen.slack > 100 && seen.near_singular > 100);
        assert!(seen.mixed > 100, "{} mixed groups", seen.mixed);
        for kind in [
            KinError::NotFinite,
            KinError::OutOfWorkspace,
            KinError::InvalidCableLength,
        ] {
            assert!(seen.errors.contains(&kind), "no {kind:?} among the errors");
        }
        lanes_against_scalar::<2>(&model, &inputs, &mut Seen::default());
        lanes_against_scalar::<8>(&model, &inputs, &mut Seen::default());
        // A group where every lane fails.
        let z = Vector2::zeros();
        let nan = Vector2::new(f64::NAN, 0.0);
        let all_bad = [ContactForceInput {
            qdd: nan,
            ..Default::default()
        }; LANES];
        let mut out = [Ok(model.estimate(&z, &z, &z, &z).unwrap()); LANES];
        model.estimate_lanes(&all_bad, &mut out);
        for r in out {
            assert_eq!(r, Err(KinError::NotFinite));
        }
    }

    #[test]
    fn bad_input_is_an_error() {
        let model = ContactForceModel::new(Model::default());
        let z = Vector2::zeros();
        let nan = Vector2::new(f64::NAN, 0.0);
        assert_eq!(model.estimate(&z, &z, &z, &nan), Err(KinError::NotFinite));
        assert_eq!(model.estimate(&nan, &z, &z, &z), Err(KinError::NotFinite));
        assert_eq!(model.estimate(&z, &z, &nan, &z), Err(KinError::NotFinite));
        // Springs stretched far beyond the workspace.
        let far = Vector2::new(0.5, -0.5);
        assert_eq!(model.estimate(&z, &far, &z, &z), Err(KinError::NoRealRoot));
        let p = Params {
            l3: -1.0,
            ..Default::default()
        };
        assert_eq!(Model::new(p), Err(uhp_kin::ParamError::NotPositive("l3")));
    }
}
