//! The streaming estimator: one [`Sample`] in, one [`Estimate`] out, fixed
//! size, no allocation.
//!
//! Pipeline per sample:
//! 1. q from the SEA (closed-form forward kinematics of q_m, dA, dB, then
//!    q from x_Tr) and/or from the inclinometer (exact roll/pitch inverse);
//! 2. a constant-acceleration Kalman filter per coordinate gives q, q', q''
//!    (and one per drum gives q_m', q_m'' for the motor model);
//! 3. the cables: elongations, tensions (slack detected), F_Tr, tau_S;
//! 4. the pantograph dynamics at (q, q'): tau_c by inverse dynamics and by the
//!    momentum observer, each mapped to the minimum-norm F_Cn;
//! 5. the checks: workspace, near-singular, slack, missing or out-of-range
//!    channels, and the potentiometers against the motor-torque prediction.
use crate::filter::{KalmanCa, KalmanCaPair};
use crate::monitor::{
    cable_offsets, inclinometer_from_x_tr, x_tr_from_axis, Monitor, Predictions, StuckConfig,
};
use crate::observer::MomentumObserver;
use crate::pantograph::{dynamics_terms_lean, f_tr_tangent_from_required, Factor2, JacobianGram};
use crate::sea::{
    elongation_from_spring_torque_lengths, spring_torques, tensions,
    transmission_force_from_directions,
};
use crate::types::{Estimate, Flags, Sample};
use nalgebra::{Vector2, Vector3};
use uhp_kin::{
    cable_geometry, q_and_axis_from_inclinometer, q_from_x_tr, sea_forward_kinematics,
    spring_elongation_from_lengths, x_tr_from_q, KinError, ParamError, Params,
};

/// Which measurements of q the filter uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum PoseSource {
    /// SEA forward kinematics only (q_m, dA, dB): the paper's test 1.
    Sea,
    /// The inclinometer only.
    Inclinometer,
    /// Both, weighted by their variances.
    Fused,
}

/// The filter that gives q' and q''.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum MotionFilter {
    /// Constant-acceleration Kalman filter on q: model-free.
    ConstantAcceleration,
    /// The same filter driven by the model's acceleration
    /// M^-1 (J_Tr^T F_Tr - c - g); its third state is the unmodelled
    /// acceleration, so M times it is tau_c (default).
    ModelAided,
}

/// How the inclinometer reports the bar's orientation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum InclinometerKind {
    /// A gravity inclinometer: roll, pitch (spec Sec. 4), converted exactly.
    RollPitch,
    /// A sensor that reports (alpha, beta) directly.
    AlphaBeta,
}

/// Every tuning knob of the estimator, with defaults for the spec's sensors.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct EstimatorConfig {
    pub pose_source: PoseSource,
    pub motion_filter: MotionFilter,
    pub inclinometer_kind: InclinometerKind,
    /// Spectral density of the q filter's third state rate ((rad/s^3)^2 s):
    /// the jerk (constant-acceleration) or the unmodelled acceleration's rate.
    pub q_jerk_psd: f64,
    /// Standard deviation of q from the SEA kinematics (rad).
    pub q_sea_sigma: f64,
    /// Standard deviation of q from the inclinometer (rad).
    pub q_inclinometer_sigma: f64,
    /// Jerk spectral density of the drum-angle filter ((rad/s^3)^2 s).
    pub q_m_jerk_psd: f64,
    /// Standard deviation of a drum angle reading (rad).
    pub q_m_sigma: f64,
    /// Momentum observer bandwidth K_O (1/s).
    pub observer_gain: [f64; 2],
    /// Nominal sample period (s), used when time is unusable.
    pub nominal_dt: f64,
    /// A gap longer than this (s) restarts the filters.
    pub max_gap: f64,
    /// Samples after a (re)start that carry WARMING_UP.
    pub warmup_samples: u32,
    /// |measured - predicted from motor torque| above this flags SENSOR_DISAGREEMENT (m).
    pub elongation_disagreement: f64,
    /// |q from SEA - q from inclinometer| above this flags SENSOR_DISAGREEMENT (rad).
    pub pose_disagreement: f64,
    /// Valid range of a potentiometer elongation (m).
    pub elongation_range: [f64; 2],
    /// Largest |drum angle| accepted (rad).
    pub q_m_limit: f64,
    /// Largest |motor torque| accepted (N m).
    pub tau_m_limit: f64,
    /// Largest |inclinometer angle| accepted (rad).
    pub inclinometer_limit: f64,
    /// Largest |F_Cn component| accepted from a force sensor (N).
    pub f_cn_limit: f64,
    /// Model-aided filter: the model's acceleration below this frequency (Hz)
    /// is taken as held by the contact force (a patient holding the handle
    /// balances the cables quasi-statically), above it as free motion of the
    /// mechanism; 0 drives the filter with the whole model acceleration.
    pub quasi_static_hz: f64,
    /// Contact detection for the split above: the split is applied in full
    /// while the RMS of the estimated F_Cn over `contact_window` exceeds the
    /// upper value (N), not at all below the lower one, smoothly between
    /// (a free handle is estimated with the whole model).
    pub contact_band: [f64; 2],
    /// Averaging time of that RMS (s).
    pub contact_window: f64,
    /// Jerk spectral density of the motor-torque filter ((N m/s^3)^2 s),
    /// the test-2 virtual sensor's input.
    pub tau_m_jerk_psd: f64,
    /// Standard deviation of a motor-torque reading (N m).
    pub tau_m_sigma: f64,
    /// Drum encoder increment (rad): bounds the drum speed between counts.
    pub q_m_quantum: f64,
    /// The stuck-sensor test (SENSOR_STUCK), see [`crate::monitor`].
    pub stuck: StuckConfig,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            pose_source: PoseSource::Fused,
            motion_filter: MotionFilter::ModelAided,
            inclinometer_kind: InclinometerKind::RollPitch,
            q_jerk_psd: 0.7,
            q_sea_sigma: 3.0e-4,
            q_inclinometer_sigma: 9.0e-4,
            q_m_jerk_psd: 1.0e2,
            q_m_sigma: 1.2e-4,
            observer_gain: [150.0, 150.0],
            nominal_dt: 1e-3,
            max_gap: 0.1,
            warmup_samples: 100,
            elongation_disagreement: 6e-3,
            pose_disagreement: 1.0_f64.to_radians(),
            elongation_range: [-0.06, 0.06],
            q_m_limit: 1000.0,
            tau_m_limit: 100.0,
            inclinometer_limit: core::f64::consts::FRAC_PI_2,
            f_cn_limit: 2000.0,
            quasi_static_hz: 5.0,
            contact_band: [1.5, 4.0],
            contact_window: 0.5,
            tau_m_jerk_psd: 3.0e3,
            tau_m_sigma: 0.05,
            q_m_quantum: 2.0 * core::f64::consts::PI / 16384.0,
            stuck: StuckConfig::default(),
        }
    }
}

/// Why an estimator could not be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EstimatorError {
    Params(ParamError),
    /// A tuning value is not finite or not positive.
    Config(&'static str),
}

impl From<ParamError> for EstimatorError {
    fn from(e: ParamError) -> Self {
        EstimatorError::Params(e)
    }
}

impl core::fmt::Display for EstimatorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EstimatorError::Params(e) => write!(f, "{e}"),
            EstimatorError::Config(n) => {
                write!(f, "estimator setting `{n}` must be finite and positive")
            }
        }
    }
}

#[cfg(feature = "std")]
extern crate std;
#[cfg(feature = "std")]
impl std::error::Error for EstimatorError {}

impl EstimatorConfig {
    pub fn validate(&self) -> Result<(), EstimatorError> {
        let positive = [
            ("q_jerk_psd", self.q_jerk_psd),
            ("q_sea_sigma", self.q_sea_sigma),
            ("q_inclinometer_sigma", self.q_inclinometer_sigma),
            ("q_m_jerk_psd", self.q_m_jerk_psd),
            ("q_m_sigma", self.q_m_sigma),
            ("observer_gain[0]", self.observer_gain[0]),
            ("observer_gain[1]", self.observer_gain[1]),
            ("nominal_dt", self.nominal_dt),
            ("max_gap", self.max_gap),
            ("elongation_disagreement", self.elongation_disagreement),
            ("pose_disagreement", self.pose_disagreement),
            ("q_m_limit", self.q_m_limit),
            ("tau_m_limit", self.tau_m_limit),
            ("inclinometer_limit", self.inclinometer_limit),
            ("f_cn_limit", self.f_cn_limit),
            ("contact_window", self.contact_window),
            ("tau_m_jerk_psd", self.tau_m_jerk_psd),
            ("tau_m_sigma", self.tau_m_sigma),
            ("q_m_quantum", self.q_m_quantum),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(EstimatorError::Config(name));
            }
        }
        let [lo, hi] = self.elongation_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(EstimatorError::Config("elongation_range"));
        }
        let [clo, chi] = self.contact_band;
        if !(clo.is_finite() && chi.is_finite() && clo >= 0.0 && clo < chi) {
            return Err(EstimatorError::Config("contact_band"));
        }
        if !(self.quasi_static_hz.is_finite() && self.quasi_static_hz >= 0.0) {
            return Err(EstimatorError::Config("quasi_static_hz"));
        }
        if let Some(name) = self.stuck.invalid() {
            return Err(EstimatorError::Config(name));
        }
        if self.max_gap <= self.nominal_dt {
            return Err(EstimatorError::Config("max_gap"));
        }
        Ok(())
    }
}

/// The streaming estimator (fixed size; `step` never allocates).
#[derive(Clone, Debug)]
pub struct Estimator {
    params: Params,
    /// `params.max_tilt()`, an asin, once.
    max_tilt: f64,
    config: EstimatorConfig,
    q_filter: [KalmanCa; 2],
    q_m_filter: KalmanCaPair,
    tau_m_filter: KalmanCaPair,
    /// Per drum: the last encoder reading, when it last changed, and which way.
    encoder_tick: [(f64, f64, f64); 2],
    /// Per drum, at its last count: the spring torque predicted from the motor
    /// and the one from the cable kinematics (NaN until the first count).
    drum_hold: [(f64, f64); 2],
    observer: MomentumObserver,
    /// The model's acceleration at the last estimate: the filter's input.
    model_accel: Vector2<f64>,
    /// -d(model_accel)/dq, diagonal: the cables' stiffness seen by each coordinate.
    model_stiffness: Vector2<f64>,
    last_t: f64,
    since_start: u32,
    /// The quasi-static part of the model acceleration (first-order low-pass
    /// at `quasi_static_hz`); NaN until the first model evaluation.
    model_accel_slow: Vector2<f64>,
    /// Running mean square of the estimated F_Cn (N^2), for contact detection.
    contact_ms: f64,
    /// The contact weight applied at the last sample.
    contact_w: f64,
    monitor: Monitor,
}

fn finite<const N: usize>(v: &[f64; N]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn within<const N: usize>(v: &[f64; N], limit: f64) -> bool {
    v.iter().all(|x| x.abs() <= limit)
}

/// A channel after the range checks: usable, absent, or rejected.
enum Channel<T> {
    Ok(T),
    Missing,
    OutOfRange,
}

impl Estimator {
    pub fn new(params: Params, config: EstimatorConfig) -> Result<Self, EstimatorError> {
        params.validate()?;
        config.validate()?;
        Ok(Self {
            params,
            max_tilt: params.max_tilt(),
            config,
            q_filter: [KalmanCa::new(config.q_jerk_psd); 2],
            q_m_filter: KalmanCaPair::new(config.q_m_jerk_psd),
            tau_m_filter: KalmanCaPair::new(config.tau_m_jerk_psd),
            encoder_tick: [(f64::NAN, f64::NAN, 0.0); 2],
            drum_hold: [(f64::NAN, f64::NAN); 2],
            observer: MomentumObserver::new(config.observer_gain),
            model_accel: Vector2::zeros(),
            model_stiffness: Vector2::zeros(),
            last_t: f64::NAN,
            since_start: 0,
            model_accel_slow: Vector2::repeat(f64::NAN),
            contact_ms: 0.0,
            contact_w: 0.0,
            monitor: Monitor::new(),
        })
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// Restart the filters and the observer; the next sample initialises them.
    pub fn reset(&mut self) {
        self.q_filter.iter_mut().for_each(KalmanCa::reset);
        self.q_m_filter.reset();
        self.tau_m_filter.reset();
        self.observer.reset();
        self.encoder_tick = [(f64::NAN, f64::NAN, 0.0); 2];
        self.drum_hold = [(f64::NAN, f64::NAN); 2];
        self.model_accel = Vector2::zeros();
        self.model_stiffness = Vector2::zeros();
        self.last_t = f64::NAN;
        self.since_start = 0;
        self.model_accel_slow = Vector2::repeat(f64::NAN);
        self.contact_ms = 0.0;
        self.contact_w = 0.0;
        self.monitor.reset();
    }

    /// The channels the last step found stuck ([`Monitor`] bits).
    pub fn stuck_channels(&self) -> u8 {
        self.monitor.stuck()
    }

    fn check<const N: usize>(
        v: Option<[f64; N]>,
        ok: impl Fn(&[f64; N]) -> bool,
    ) -> Channel<[f64; N]> {
        match v {
            None => Channel::Missing,
            Some(x) if !finite(&x) => Channel::Missing,
            Some(x) if !ok(&x) => Channel::OutOfRange,
            Some(x) => Channel::Ok(x),
        }
    }

    /// How much of the quasi-static split applies: 0 with a free handle, 1
    /// while a contact force is detected (a C1 ramp across `contact_band`).
    fn contact_weight(&self) -> f64 {
        let [lo, hi] = self.config.contact_band;
        let x = ((libm::sqrt(self.contact_ms) - lo) / (hi - lo)).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    }

    /// Estimate from one sample.
    pub fn step(&mut self, s: &Sample) -> Estimate {
        let mut flags = Flags::empty();
        if !s.t.is_finite() {
            return Estimate::invalid(
                s.t,
                Flags::TIME_JUMP | Flags::MISSING_INPUT | Flags::DYNAMICS_INVALID,
            );
        }

        // Time: a non-increasing or too long step restarts the filters.
        let mut dt = s.t - self.last_t;
        if self.last_t.is_finite() && !(dt > 0.0 && dt <= self.config.max_gap) {
            flags.insert(Flags::TIME_JUMP);
            self.reset();
        }
        if !self.last_t.is_finite() {
            dt = self.config.nominal_dt;
        }
        // Borrowed, not copied: the two structs are ~650 bytes.
        let (cfg, p) = (&self.config, &self.params);

        // Channels, each checked for presence and range.
        let note = |c: &Channel<_>, flags: &mut Flags| match c {
            Channel::Ok(_) => {}
            Channel::Missing => flags.insert(Flags::MISSING_INPUT),
            Channel::OutOfRange => flags.insert(Flags::OUT_OF_RANGE),
        };
        let q_m = Self::check(Some(s.q_m), |v| within(v, cfg.q_m_limit));
        let [lo, hi] = cfg.elongation_range;
        let d_ab = Self::check(Some(s.d_ab), |v| v.iter().all(|x| *x >= lo && *x <= hi));
        let incl = Self::check(s.inclinometer, |v| within(v, cfg.inclinometer_limit));
        let tau_m = Self::check(s.tau_m, |v| within(v, cfg.tau_m_limit));
        let f_cn_meas = Self::check(s.f_cn, |v| within(v, cfg.f_cn_limit));
        note(&q_m, &mut flags);
        note(&d_ab, &mut flags);
        if cfg.pose_source != PoseSource::Sea {
            note(&incl, &mut flags);
        }
        if let Channel::OutOfRange = tau_m {
            flags.insert(Flags::OUT_OF_RANGE);
        }
        if let Channel::OutOfRange = f_cn_meas {
            flags.insert(Flags::OUT_OF_RANGE);
        }

        // Pose measurements, with x_Tr from the SEA and the bar's axis from
        // the inclinometer for the stuck-sensor test.
        let mut x_tr_sea = None;
        let q_sea = match (&q_m, &d_ab) {
            (Channel::Ok(qm), Channel::Ok(d)) => {
                match sea_forward_kinematics(p, &Vector2::from(*qm), &Vector2::from(*d)).and_then(
                    |x| {
                        x_tr_sea = Some(x);
                        q_from_x_tr(p, &x)
                    },
                ) {
                    Ok(q) => Some(q),
                    Err(KinError::NotFinite) => {
                        flags.insert(Flags::MISSING_INPUT);
                        None
                    }
                    Err(_) => {
                        flags.insert(Flags::OUT_OF_WORKSPACE);
                        None
                    }
                }
            }
            _ => None,
        };
        let (q_inc, x_tr_inc) = match incl {
            Channel::Ok(v) => match cfg.inclinometer_kind {
                InclinometerKind::RollPitch => match q_and_axis_from_inclinometer(&v.into()) {
                    Ok((q, u)) => (Some(q), Some(x_tr_from_axis(p, &u))),
                    Err(_) => (None, None),
                },
                InclinometerKind::AlphaBeta => {
                    let q = Vector2::from(v);
                    (Some(q), Some(x_tr_from_q(p, &q)))
                }
            },
            _ => (None, None),
        };
        if let (Some(a), Some(b)) = (q_sea, q_inc) {
            if (a - b).amax() > cfg.pose_disagreement {
                flags.insert(Flags::SENSOR_DISAGREEMENT);
            }
        }
        let measurements: [Option<(Vector2<f64>, f64)>; 2] = match cfg.pose_source {
            PoseSource::Sea => [q_sea.map(|q| (q, cfg.q_sea_sigma)), None],
            PoseSource::Inclinometer => [q_inc.map(|q| (q, cfg.q_inclinometer_sigma)), None],
            PoseSource::Fused => [
                q_sea.map(|q| (q, cfg.q_sea_sigma)),
                q_inc.map(|q| (q, cfg.q_inclinometer_sigma)),
            ],
        };

        // Filters: predict, then apply what was measured.
        let mut measured = false;
        for i in 0..2 {
            let f = &mut self.q_filter[i];
            if f.is_initialized() {
                f.predict(dt, self.model_accel[i], self.model_stiffness[i]);
            }
            for (q, sigma) in measurements.iter().flatten() {
                let r = sigma * sigma;
                if f.is_initialized() {
                    f.update(q[i], r);
                } else {
                    f.init(q[i], r, 1.0, 100.0);
                }
                measured = true;
            }
        }
        // The drums, and the motor torques for the test-2 virtual sensor:
        // each pair is measured together, so it shares one covariance.
        for (g, z, sigma) in [
            (&mut self.q_m_filter, &q_m, cfg.q_m_sigma),
            (&mut self.tau_m_filter, &tau_m, cfg.tau_m_sigma),
        ] {
            if g.is_initialized() {
                g.predict(dt);
            }
            if let Channel::Ok(z) = z {
                let r = sigma * sigma;
                if g.is_initialized() {
                    g.update(*z, r);
                } else {
                    g.init(*z, r, 1.0, 100.0);
                }
            }
        }
        if let Channel::Ok(qm) = q_m {
            #[allow(clippy::needless_range_loop)] // j indexes encoder_tick and qm alike
            for j in 0..2 {
                let (last, _, _) = self.encoder_tick[j];
                if !(qm[j] == last) {
                    let dir = if last.is_finite() {
                        (qm[j] - last).signum()
                    } else {
                        0.0
                    };
                    self.encoder_tick[j] = (qm[j], s.t, dir);
                }
            }
        }
        if !measured {
            flags.insert(Flags::PREDICTED_ONLY);
        }
        self.last_t = s.t;
        if !self.q_filter[0].is_initialized() {
            return Estimate::invalid(s.t, flags | Flags::DYNAMICS_INVALID);
        }
        if self.since_start < cfg.warmup_samples {
            flags.insert(Flags::WARMING_UP);
            self.since_start += 1;
        }
        let [sa, sb] = [self.q_filter[0].state(), self.q_filter[1].state()];
        let q = Vector2::new(sa[0], sb[0]);
        let qd = Vector2::new(sa[1], sb[1]);
        // The filter's third state: q'' itself, or the part the model misses.
        let a_third = Vector2::new(sa[2], sb[2]);
        let mut qdd = a_third + self.model_accel;
        let mut e = Estimate::invalid(s.t, flags);
        e.q = q.into();
        e.qd = qd.into();
        e.qdd = qdd.into();

        let terms = match dynamics_terms_lean(p, &q, &qd, self.max_tilt) {
            Ok(t) => t,
            Err(_) => {
                self.model_accel = Vector2::zeros();
                self.model_stiffness = Vector2::zeros();
                e.flags = (flags | Flags::OUT_OF_WORKSPACE | Flags::DYNAMICS_INVALID).0;
                return e;
            }
        };
        flags.set(Flags::NEAR_SINGULAR, terms.near_singular);
        e.x_tr = terms.x_tr.into();
        e.x_cn = terms.x_cn.into();
        e.x_cn_dot = terms.x_cn_dot.into();
        e.tilt = terms.tilt;

        // Cables: the drum angles as measured (or as the filter predicts them).
        let [ma, mb] = [self.q_m_filter.state(0), self.q_m_filter.state(1)];
        let q_m_now = match q_m {
            Channel::Ok(v) => Vector2::from(v),
            _ => Vector2::new(ma[0], mb[0]),
        };
        // Lengths and directions once, for the elongations, F_Tr and the
        // stiffness.
        let (lengths, u) = cable_geometry(p, &terms.x_tr);
        let elong = spring_elongation_from_lengths(p, &lengths, &q_m_now);
        let (tension, slack) = tensions(p, &elong);
        for (i, sl) in slack.iter().enumerate() {
            if *sl {
                flags.insert(Flags::SLACK | Flags::slack(i));
            }
        }
        let f_tr = transmission_force_from_directions(&u, &tension);
        e.elongation = elong;
        e.tension = tension;
        e.f_tr = f_tr.into();
        e.tau_s = spring_torques(p, &tension).into();
        // J_Tr^T F_Tr and J_Tr's gram serve F_Tr's tangential part, tau_c
        // and test 3.
        let tau_tr = terms.j_tr.transpose() * f_tr;
        let j_tr = JacobianGram::new(&terms.j_tr);
        if let Ok(t) = j_tr.lift(&tau_tr) {
            e.f_tr_tangent = t.into();
        }

        // Contact force: inverse dynamics and the momentum observer.
        if cfg.motion_filter == MotionFilter::ModelAided {
            // The model's acceleration at this estimate drives the next
            // prediction; q'' is re-expressed with it so that M q'' + c + g -
            // J_Tr^T F_Tr = M a (the disturbance state) exactly.
            let m = Factor2::new(&terms.m);
            match m.solve2(&(tau_tr - terms.c - terms.g)) {
                Some(a) => {
                    self.model_accel = a;
                    // diag(M^-1 J_Tr^T K_c J_Tr) with K_c = sum k_i u_i u_i^T
                    // over the taut cables, as sum k_i v_i v_i^T, v_i = J_Tr^T u_i.
                    let mut kq = [0.0; 3];
                    for i in 0..4 {
                        if !slack[i] {
                            let v = terms.j_tr.transpose() * u[i];
                            let k = p.k_s[i];
                            kq[0] += k * v[0] * v[0];
                            kq[1] += k * v[0] * v[1];
                            kq[2] += k * v[1] * v[1];
                        }
                    }
                    let det = m.det();
                    if det != 0.0 {
                        let mm = &terms.m;
                        self.model_stiffness = Vector2::new(
                            (mm[(1, 1)] * kq[0] - mm[(0, 1)] * kq[1]) / det,
                            (mm[(0, 0)] * kq[2] - mm[(1, 0)] * kq[1]) / det,
                        );
                    }
                    // Split off the quasi-static part: the filter is driven by
                    // the rest, and tau_c = M (third state - slow part).
                    let slow = if cfg.quasi_static_hz > 0.0 {
                        let wdt = 2.0 * core::f64::consts::PI * cfg.quasi_static_hz * dt;
                        let prev = self.model_accel_slow;
                        let lp = if prev[0].is_finite() {
                            prev + (a - prev) * (wdt / (1.0 + wdt))
                        } else {
                            a
                        };
                        self.model_accel_slow = lp;
                        // A change of weight moves the input; the third state
                        // takes it up so that q'' and tau_c stay continuous.
                        let w = self.contact_weight();
                        for (f, v) in self.q_filter.iter_mut().zip(lp.iter()) {
                            f.shift_third((w - self.contact_w) * v);
                        }
                        self.contact_w = w;
                        lp * w
                    } else {
                        Vector2::zeros()
                    };
                    let third =
                        Vector2::new(self.q_filter[0].state()[2], self.q_filter[1].state()[2]);
                    self.model_accel = a - slow;
                    qdd = third + a - slow;
                    e.qdd = qdd.into();
                }
                None => {
                    // Singular M: no model this sample, q'' is the third state.
                    self.model_accel = Vector2::zeros();
                    self.model_stiffness = Vector2::zeros();
                    qdd = a_third;
                    e.qdd = qdd.into();
                }
            }
        }
        let required = terms.required_force(&qdd);
        let tau_c = required - tau_tr;
        let r = self
            .observer
            .step(dt, &(terms.m * qd), &tau_tr, &terms.observer_beta());
        e.tau_c = tau_c.into();
        e.tau_c_observer = r.into();
        // The minimum-norm F_Cn of both, with one J_Cn^T J_Cn.
        let j_cn = JacobianGram::new(&terms.j_cn);
        match (j_cn.lift(&tau_c), j_cn.lift(&r), j_cn.normal()) {
            (Ok(f), Ok(fo), Some(n)) => {
                let w = (dt / cfg.contact_window).min(1.0);
                self.contact_ms += (f.norm_squared() - self.contact_ms) * w;
                e.f_cn = f.into();
                e.f_cn_observer = fo.into();
                e.f_cn_unobservable = n.into();
            }
            _ => flags.insert(Flags::DYNAMICS_INVALID),
        }

        // The paper's test 2: elongations from motor torque (Eq. 11 backward,
        // corrected Eq. 12), and the check against the potentiometers.
        if let Channel::Ok(_) = tau_m {
            let tm = [self.tau_m_filter.state(0)[0], self.tau_m_filter.state(1)[0]];
            // The drum can only turn the way the encoder last counted, and no
            // faster than one count since then.
            let qd_m = Vector2::from_fn(|j, _| {
                let v = [ma[1], mb[1]][j];
                let (_, t_tick, dir) = self.encoder_tick[j];
                let bound = cfg.q_m_quantum / (s.t - t_tick).max(dt);
                if v * dir > 0.0 {
                    v.clamp(-bound, bound)
                } else {
                    0.0
                }
            });
            let qdd_m = Vector2::new(ma[2], mb[2]);
            // The Coulomb term of Eq. 11 with the drum's stiction. A drum that
            // counts now slides: F_c tanh(beta q') = F_c sign(q') (beta q' is
            // in the hundreds at one count per sample). One that has not
            // counted since may stick: its friction is then whatever balances,
            // within [-F_c, F_c], and its springs change only as the
            // pantograph moves the cables (tau_S from the kinematics).
            let mut tau_s = Vector2::zeros();
            for j in 0..2 {
                let net = tm[j] - p.i_m[j] * qdd_m[j] - p.b_m[j] * qd_m[j];
                let (_, t_tick, dir) = self.encoder_tick[j];
                let (held, kin) = self.drum_hold[j];
                if t_tick == s.t || !held.is_finite() {
                    tau_s[j] = net - p.f_c[j] * dir;
                    self.drum_hold[j] = (tau_s[j], e.tau_s[j]);
                } else {
                    let held = held + (e.tau_s[j] - kin);
                    tau_s[j] = net - (net - held).clamp(-p.f_c[j], p.f_c[j]);
                }
            }
            if let Ok(d) = elongation_from_spring_torque_lengths(p, &lengths, &tau_s) {
                e.d_ab_from_torque = d.into();
                if let Channel::Ok(meas) = d_ab {
                    if (d - Vector2::from(meas)).amax() > cfg.elongation_disagreement
                        && !flags.contains(Flags::SLACK)
                    {
                        flags.insert(Flags::SENSOR_DISAGREEMENT);
                    }
                }
            }
        }
        // The paper's test 3: F_Tr from the pantograph model and a measured F_Cn.
        if let Channel::Ok(f) = f_cn_meas {
            if let Ok(t) =
                f_tr_tangent_from_required(&j_tr, &terms.j_cn, &required, &Vector3::from(f))
            {
                e.f_tr_tangent_from_f_cn = t.into();
            }
        }
        let predicted = Predictions {
            cable: x_tr_inc.map(|x| cable_offsets(p, &x)),
            inclinometer: match (q_sea, x_tr_sea, cfg.inclinometer_kind) {
                (Some(_), Some(x), InclinometerKind::RollPitch) => inclinometer_from_x_tr(p, &x),
                (Some(q), _, InclinometerKind::AlphaBeta) => q,
                _ => Vector2::repeat(f64::NAN),
            },
            d_from_torque: e.d_ab_from_torque,
        };
        let stuck = self
            .monitor
            .step_predicted(&cfg.stuck, p, s, &predicted, dt);
        flags.set(Flags::SENSOR_STUCK, stuck);
        e.flags = flags.0;
        e
    }
}
