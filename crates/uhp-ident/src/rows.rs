//! The equations the fit uses, one row per (decimated) sample, built from
//! what a log holds (q_m, dA, dB, tau_m, F_Cn if present):
//!
//! - motor j, Eq. 11 with the corrected Eq. 12:
//!   tau_mj = r_j (T_up - T_low) + I_mj q_m'' + B_mj q_m' + F_cj tanh(beta_j q_m'),
//!   T_i = k_i (n0_i + d_i); the upper spring's d from the potentiometer, the
//!   lower one's from the geometry, d_C = l_C - l2 - r_m1 q_m1 (docs/model.md Sec. 3);
//! - the pantograph (docs/model.md Sec. 6): sum_i T_i J_Tr^T u_i + J_Cn^T F_Cn
//!   = M q'' + c + g. The right side is linear in each body's mass and
//!   quadratic in its mass centre, m_b (Y_b0 + c_b Y_b1 + c_b^2 Y_b2), plus
//!   a part from the (fixed) inertias: `uhp_dyn::regressor::pantograph`.
//!
//! Both are the regressor rows of `uhp_dyn::regressor`.
//!
//! Every channel is smoothed by the same zero-phase low-pass, so the two
//! sides of each equation see the same filter; the motor rows are filtered
//! once more column by column (so the Coulomb term's jump is smoothed
//! exactly as it is in the measured torque) and then decimated.

use super::signals::{derivatives, zero_phase};
use super::{IdentError, IdentOptions};
use nalgebra::{Vector2, Vector3};
use uhp_dyn::pantograph::dynamics_terms;
use uhp_dyn::{regressor, Sample};
use uhp_kin::sea::{C, D};
use uhp_kin::{cable_directions, cable_lengths, q_from_x_tr, sea_forward_kinematics, Params};

/// Springs (upper, lower) driven by motor j.
pub const PAIR: [(usize, usize); 2] = regressor::SPRINGS;

/// One row of a motor equation (filtered, at a decimated instant).
#[derive(Clone, Copy, Debug)]
pub struct MotorRow {
    pub j: usize,
    pub t: f64,
    /// Measured tau_mj (N m).
    pub tau: f64,
    pub qd: f64,
    pub qdd: f64,
    /// Filtered tanh(beta0 q_m') at the prior beta0.
    pub fric: f64,
    /// Filtered q_m' sech^2(beta0 q_m'): d fric / d beta.
    pub fric_dbeta: f64,
    /// Elongations of the upper and lower spring (m).
    pub d_up: f64,
    pub d_low: f64,
}

/// One pantograph equation (both coordinates) at a decimated instant.
#[derive(Clone, Copy, Debug)]
pub struct PantographRow {
    pub t: f64,
    /// J_Tr^T u_i for each spring (m).
    pub g: [[f64; 2]; 4],
    /// Spring elongations dA..dD (m).
    pub d: [f64; 4],
    /// J_Cn^T F_Cn (N m), zero without a force sensor.
    pub contact: [f64; 2],
    /// M q'' + c + g in the bodies' masses and mass centres.
    pub inertial: regressor::PantographRow,
}

/// What the rows were built from.
#[derive(Clone, Debug, Default)]
pub struct RowStats {
    pub samples: usize,
    pub segments: usize,
    pub seconds: f64,
    pub sample_rate: f64,
    pub contact_force_measured: bool,
    pub motor_rows_dropped_slow: usize,
    pub pantograph_rows_dropped: usize,
    /// Largest bar tilt (deg) and drum stroke (rad) seen.
    pub max_tilt_deg: f64,
    pub max_drum_stroke: [f64; 2],
}

pub struct Rows {
    pub motor: Vec<MotorRow>,
    pub pantograph: Vec<PantographRow>,
    pub stats: RowStats,
}

/// A stretch of equally spaced, complete samples.
struct Segment {
    t: Vec<f64>,
    q_m: [Vec<f64>; 2],
    d_ab: [Vec<f64>; 2],
    q: [Vec<f64>; 2],
    tau: [Vec<f64>; 2],
    f_cn: [Vec<f64>; 3],
}

impl Segment {
    fn new() -> Segment {
        Segment {
            t: vec![],
            q_m: [vec![], vec![]],
            d_ab: [vec![], vec![]],
            q: [vec![], vec![]],
            tau: [vec![], vec![]],
            f_cn: [vec![], vec![], vec![]],
        }
    }
    fn len(&self) -> usize {
        self.t.len()
    }
}

fn finite<const N: usize>(v: &[f64; N]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Split the samples into complete, evenly spaced segments.
fn segments(
    samples: &[Sample],
    p: &Params,
    min_len: usize,
) -> Result<(Vec<Segment>, f64, bool), IdentError> {
    if samples.is_empty() {
        return Err(IdentError::NoSamples);
    }
    if !samples.iter().any(|s| s.tau_m.is_some_and(|t| finite(&t))) {
        return Err(IdentError::MissingChannel("tau_m (motor torque)"));
    }
    let mut dts: Vec<f64> = samples
        .windows(2)
        .map(|w| w[1].t - w[0].t)
        .filter(|d| d.is_finite() && *d > 0.0)
        .collect();
    if dts.is_empty() {
        return Err(IdentError::TooShort {
            seconds: 0.0,
            needed: 0.0,
        });
    }
    dts.sort_by(f64::total_cmp);
    let dt = dts[dts.len() / 2];
    let contact = samples.iter().any(|s| s.f_cn.is_some_and(|f| finite(&f)));
    let mut out = Vec::new();
    let mut cur = Segment::new();
    let mut last_t = f64::NAN;
    let close = |cur: &mut Segment, out: &mut Vec<Segment>| {
        let s = std::mem::replace(cur, Segment::new());
        if s.len() >= min_len {
            out.push(s);
        }
    };
    for s in samples {
        let tau = s.tau_m.filter(finite);
        let f = if contact {
            s.f_cn.filter(finite)
        } else {
            Some([0.0; 3])
        };
        let pose = (finite(&s.q_m) && finite(&s.d_ab))
            .then(|| {
                sea_forward_kinematics(p, &Vector2::from(s.q_m), &Vector2::from(s.d_ab))
                    .and_then(|x| q_from_x_tr(p, &x))
                    .ok()
            })
            .flatten();
        let gap = cur.len() > 0 && !((s.t - last_t - dt).abs() <= 0.25 * dt);
        if gap || !s.t.is_finite() {
            close(&mut cur, &mut out);
        }
        let (Some(tau), Some(f), Some(q)) = (tau, f, pose) else {
            close(&mut cur, &mut out);
            last_t = s.t;
            continue;
        };
        cur.t.push(s.t);
        for j in 0..2 {
            cur.q_m[j].push(s.q_m[j]);
            cur.d_ab[j].push(s.d_ab[j]);
            cur.q[j].push(q[j]);
            cur.tau[j].push(tau[j]);
        }
        for (f_cn, f) in cur.f_cn.iter_mut().zip(f) {
            f_cn.push(f);
        }
        last_t = s.t;
    }
    close(&mut cur, &mut out);
    Ok((out, dt, contact))
}

/// Build every row from the samples with the prior's geometry.
pub fn build(samples: &[Sample], prior: &Params, o: &IdentOptions) -> Result<Rows, IdentError> {
    let fs_guess = 1000.0;
    let edge_guess = (o.edge_s * fs_guess).ceil() as usize;
    let (segs, dt, contact) = segments(samples, prior, 2 * edge_guess + 10)?;
    let fs = 1.0 / dt;
    if !(o.cutoff_hz < 0.4 * fs) {
        return Err(IdentError::Options(format!(
            "cutoff_hz {} must be below 0.4 x the sample rate {fs:.0} Hz",
            o.cutoff_hz
        )));
    }
    let edge = (o.edge_s * fs).ceil() as usize;
    let step = ((fs / (2.0 * o.cutoff_hz)).round() as usize).max(1);
    let span = (fs / (2.0 * o.cutoff_hz)).ceil() as usize;
    let usable: f64 = segs
        .iter()
        .map(|s| (s.len().saturating_sub(2 * edge)) as f64 * dt)
        .sum();
    if usable < o.min_seconds {
        return Err(IdentError::TooShort {
            seconds: usable,
            needed: o.min_seconds,
        });
    }
    let mut stats = RowStats {
        samples: segs.iter().map(Segment::len).sum(),
        segments: segs.len(),
        seconds: usable,
        sample_rate: fs,
        contact_force_measured: contact,
        ..Default::default()
    };
    let mut motor = Vec::new();
    let mut pantograph = Vec::new();
    let lp = |x: &[f64]| zero_phase(x, o.cutoff_hz, fs);
    for s in &segs {
        let n = s.len();
        let q_m = [lp(&s.q_m[0]), lp(&s.q_m[1])];
        let q = [lp(&s.q[0]), lp(&s.q[1])];
        let d_ab = [lp(&s.d_ab[0]), lp(&s.d_ab[1])];
        let tau = [lp(&s.tau[0]), lp(&s.tau[1])];
        let f_cn = [lp(&s.f_cn[0]), lp(&s.f_cn[1]), lp(&s.f_cn[2])];
        let (qd_m0, qdd_m0) = derivatives(&q_m[0], dt);
        let (qd_m1, qdd_m1) = derivatives(&q_m[1], dt);
        let (qd0, qdd0) = derivatives(&q[0], dt);
        let (qd1, qdd1) = derivatives(&q[1], dt);
        let (qd_m, qdd_m) = ([qd_m0, qd_m1], [qdd_m0, qdd_m1]);
        // Lower springs from the geometry of the smoothed pose.
        let mut d_low = [vec![0.0; n], vec![0.0; n]];
        for k in 0..n {
            let x = uhp_kin::x_tr_from_q(prior, &Vector2::new(q[0][k], q[1][k]));
            let l = cable_lengths(prior, &x);
            d_low[0][k] = l[C] - prior.l2 - prior.r_m[0] * q_m[0][k];
            d_low[1][k] = l[D] - prior.l2 - prior.r_m[1] * q_m[1][k];
            let tilt = uhp_kin::tilt(&Vector2::new(q[0][k], q[1][k])).to_degrees();
            stats.max_tilt_deg = stats.max_tilt_deg.max(tilt);
        }
        for (q_m, stroke) in q_m.iter().zip(stats.max_drum_stroke.iter_mut()) {
            let (lo, hi) = q_m[edge..n - edge]
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            *stroke = stroke.max(hi - lo);
        }
        // Motor rows: the Coulomb column filtered like the measured torque.
        for j in 0..2 {
            let beta = prior.beta[j];
            let th: Vec<f64> = qd_m[j].iter().map(|w| (beta * w).tanh()).collect();
            let sech: Vec<f64> = qd_m[j]
                .iter()
                .map(|w| {
                    let t = (beta * w).tanh();
                    w * (1.0 - t * t)
                })
                .collect();
            let (fric, dbeta) = (lp(&th), lp(&sech));
            let mut k = edge;
            while k < n - edge {
                let lo = k.saturating_sub(span);
                let hi = (k + span).min(n - 1);
                if qd_m[j][lo..=hi].iter().any(|w| w.abs() < o.min_drum_speed) {
                    stats.motor_rows_dropped_slow += 1;
                    k += step;
                    continue;
                }
                motor.push(MotorRow {
                    j,
                    t: s.t[k],
                    tau: tau[j][k],
                    qd: qd_m[j][k],
                    qdd: qdd_m[j][k],
                    fric: fric[k],
                    fric_dbeta: dbeta[k],
                    d_up: d_ab[j][k],
                    d_low: d_low[j][k],
                });
                k += step;
            }
        }
        // Pantograph rows at the decimated instants.
        let tilt_limit = prior.max_tilt() - prior.near_singular_margin;
        let mut k = edge;
        while k < n - edge {
            let qk = Vector2::new(q[0][k], q[1][k]);
            let qdk = Vector2::new(qd0[k], qd1[k]);
            let qddk = Vector2::new(qdd0[k], qdd1[k]);
            let d = [d_ab[0][k], d_ab[1][k], d_low[0][k], d_low[1][k]];
            let taut = (0..4).all(|i| prior.n0[i] + d[i] > o.min_tension_fraction * prior.n0[i]);
            let row = (uhp_kin::tilt(&qk) < tilt_limit && taut)
                .then(|| pantograph_row(s.t[k], &qk, &qdk, &qddk, d, &f_cn, k, prior))
                .flatten();
            match row {
                Some(r) => pantograph.push(r),
                None => stats.pantograph_rows_dropped += 1,
            }
            k += step;
        }
    }
    Ok(Rows {
        motor,
        pantograph,
        stats,
    })
}

#[allow(clippy::too_many_arguments)]
fn pantograph_row(
    t: f64,
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
    qdd: &Vector2<f64>,
    d: [f64; 4],
    f_cn: &[Vec<f64>; 3],
    k: usize,
    prior: &Params,
) -> Option<PantographRow> {
    let terms = dynamics_terms(prior, q, qd).ok()?;
    let u = cable_directions(prior, &terms.x_tr);
    let jt = terms.j_tr.transpose();
    let g = u.map(|ui| {
        let v = jt * ui;
        [v[0], v[1]]
    });
    let f = Vector3::new(f_cn[0][k], f_cn[1][k], f_cn[2][k]);
    let c = terms.j_cn.transpose() * f;
    let inertial = regressor::pantograph(prior, q, qd, qdd).ok()?;
    let all = g
        .iter()
        .flatten()
        .chain(&inertial.inertia)
        .chain(inertial.body.iter().flatten().flatten());
    if !all.into_iter().all(|v| v.is_finite()) {
        return None;
    }
    Some(PantographRow {
        t,
        g,
        d,
        contact: [c[0], c[1]],
        inertial,
    })
}
