//! The streaming estimator: one [`Sample`] in, one [`Estimate`] out, fixed
//! size, no allocation (docs/model.md Sec. 8).
//!
//! [`Estimator::step`] runs these stages, each a function with a small result:
//! 1. [`Estimator::advance_time`]: dt, or a restart after a time jump;
//! 2. [`Channels::check`]: each channel present, finite and in range;
//! 3. [`PoseMeasurements::new`]: q from the SEA (closed-form forward
//!    kinematics of q_m, dA, dB, then q from x_Tr) and from the inclinometer;
//! 4. [`Estimator::filter_motion`]: the contact-force Kalman filter per
//!    coordinate ([`crate::disturbance`]) gives q, q' and the acceleration the
//!    model does not explain; the drum and motor-torque filters give q_m',
//!    q_m'' and a smoothed tau_m;
//! 5. [`Cables::new`]: elongations, tensions (slack detected), F_Tr, tau_S;
//! 6. [`ModelAcceleration::new`]: M^-1 (J_Tr^T F_Tr - c - g) and its
//!    stiffness, the filter's input for the next sample;
//! 7. [`Estimator::contact_force`]: tau_c from the filter and from the
//!    momentum observer, each mapped to the minimum-norm F_Cn;
//! 8. [`Estimator::torque_sensor`]: the paper's test-2 virtual sensor
//!    (elongations from motor torque) and its check against the
//!    potentiometers; test 3 and the stuck-sensor test.
use crate::disturbance::{Adaptation, DisturbanceObserver};
use crate::drift::{Drift, DriftConfig};
use crate::filter::{KalmanCa, KalmanCaPair};
use crate::force_bank::{BankDesign, ForceBank, MEMBERS};
use crate::monitor::{cable_offsets, Monitor, Predictions, StuckConfig};
use crate::observer::MomentumObserver;
use crate::pantograph::{
    dynamics_terms_lean, f_tr_tangent_from_required, DynTerms, Factor2, JacobianGram,
};
use crate::sea::{
    elongation_from_spring_torque_lengths, spring_torques, tensions,
    transmission_force_from_directions,
};
pub use crate::types::InclinometerKind;
use crate::types::{Estimate, Flags, Sample};
use nalgebra::{Matrix3x2, Vector2, Vector3};
use uhp_kin::{
    cable_geometry, inclinometer_from_x_tr, q_and_axis_from_inclinometer, q_from_x_tr_checked,
    sea_forward_kinematics_checked, spring_elongation_from_lengths, x_tr_from_axis, x_tr_from_q,
    KinError, Model, Params, V3,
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

/// What drives the q filter besides its measurements.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum MotionFilter {
    /// Constant-acceleration Kalman filter on q: model-free.
    ConstantAcceleration,
    /// The same filter driven by the model's acceleration
    /// M^-1 (J_Tr^T F_Tr - c - g); its third state is the unmodelled
    /// acceleration, so M times it is tau_c.
    ModelAided,
    /// The contact-force observer of [`crate::disturbance`] (default): the
    /// same model input, its error poles placed at `force_bandwidth_hz`,
    /// raised toward `force_bandwidth_max_hz` while it lags the force.
    ForceObserver,
    /// The contact-force filter bank of [`crate::force_bank`] (default): the
    /// same model input, Kalman filters of bandwidths `force_bank_hz`
    /// weighted by their likelihood, each pose source its own measurement.
    ForceBank,
}

/// Every tuning knob of the estimator, with defaults for the sensors of docs/model.md Sec. 9.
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
    /// The contact-force observer's base bandwidth (Hz), `MotionFilter::ForceObserver`
    /// only: the radius of its poles while it does not lag the force
    /// (docs/model.md Sec. 8.1), which trades the force estimate's noise
    /// against its delay (docs/validation.md).
    pub force_bandwidth_hz: f64,
    /// The highest bandwidth (Hz) the observer rises to while its pose
    /// innovations show it lags a changing force; equal to
    /// `force_bandwidth_hz`, the bandwidth is fixed.
    pub force_bandwidth_max_hz: f64,
    /// Averaging time of the innovations' running mean that detects the lag (s).
    pub force_lag_window: f64,
    /// The running mean's level, in its own standard deviations (from the
    /// pose noise), above which the bandwidth rises.
    pub force_lag_threshold: f64,
    /// The filter bank's members' bandwidths (Hz), increasing,
    /// `MotionFilter::ForceBank` only (docs/model.md Sec. 8.4).
    pub force_bank_hz: [f64; MEMBERS],
    /// Time constant over which the bank forgets its members' likelihood (s).
    pub force_bank_memory: f64,
    /// Least weight of a member of the bank.
    pub force_bank_floor: f64,
    /// The filter's 1-sigma of F_Cn is multiplied by this before it is
    /// published (chosen for a +-2 sigma coverage of 95 % on the tuning
    /// patients, docs/validation.md).
    pub f_cn_sigma_scale: f64,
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
    /// The parameters' check (PARAMS_MISMATCH), see [`crate::drift`].
    pub drift: DriftConfig,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            pose_source: PoseSource::Fused,
            motion_filter: MotionFilter::ForceBank,
            inclinometer_kind: InclinometerKind::RollPitch,
            q_jerk_psd: 0.7,
            force_bandwidth_hz: 5.5,
            force_bandwidth_max_hz: 14.0,
            force_lag_window: 0.025,
            force_lag_threshold: 1.5,
            force_bank_hz: [3.0, 4.5, 6.0, 8.0, 11.0, 16.0],
            force_bank_memory: 0.2,
            force_bank_floor: 1e-2,
            f_cn_sigma_scale: 0.85,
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
            drift: DriftConfig::default(),
        }
    }
}

/// Why an estimator could not be built (the parameters are checked when
/// the [`Model`] is built).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EstimatorError {
    /// A tuning value is out of its range: the setting and what it must be.
    Config {
        setting: &'static str,
        requirement: &'static str,
    },
}

impl EstimatorError {
    /// The setting the error names.
    pub fn setting(&self) -> &'static str {
        match self {
            EstimatorError::Config { setting, .. } => setting,
        }
    }
}

impl core::fmt::Display for EstimatorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EstimatorError::Config {
                setting,
                requirement,
            } => write!(f, "estimator setting `{setting}` must be {requirement}"),
        }
    }
}

impl core::error::Error for EstimatorError {}

const FINITE_POSITIVE: &str = "finite and positive";

fn config_error(setting: &'static str, requirement: &'static str) -> EstimatorError {
    EstimatorError::Config {
        setting,
        requirement,
    }
}

impl EstimatorConfig {
    pub fn validate(&self) -> Result<(), EstimatorError> {
        let positive = [
            ("q_jerk_psd", self.q_jerk_psd),
            ("force_bandwidth_hz", self.force_bandwidth_hz),
            ("force_bandwidth_max_hz", self.force_bandwidth_max_hz),
            ("force_lag_window", self.force_lag_window),
            ("force_lag_threshold", self.force_lag_threshold),
            ("force_bank_memory", self.force_bank_memory),
            ("f_cn_sigma_scale", self.f_cn_sigma_scale),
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
                return Err(config_error(name, FINITE_POSITIVE));
            }
        }
        // Poles beyond a fifth of the sample rate are not a filter any more.
        if !(self.force_bandwidth_hz * self.nominal_dt <= 0.2) {
            return Err(config_error(
                "force_bandwidth_hz",
                "at most a fifth of the sample rate (1 / nominal_dt)",
            ));
        }
        if !(self.force_bandwidth_max_hz >= self.force_bandwidth_hz) {
            return Err(config_error(
                "force_bandwidth_max_hz",
                "at least force_bandwidth_hz",
            ));
        }
        if !(self.force_bandwidth_max_hz * self.nominal_dt <= 0.2) {
            return Err(config_error(
                "force_bandwidth_max_hz",
                "at most a fifth of the sample rate (1 / nominal_dt)",
            ));
        }
        let hz = self.force_bank_hz;
        if !(hz
            .iter()
            .all(|v| v.is_finite() && *v > 0.0 && v * self.nominal_dt <= 0.2)
            && hz.windows(2).all(|w| w[0] < w[1]))
        {
            return Err(config_error(
                "force_bank_hz",
                "increasing, positive and at most a fifth of the sample rate",
            ));
        }
        if !(self.force_bank_floor > 0.0 && self.force_bank_floor * MEMBERS as f64 <= 1.0) {
            return Err(config_error(
                "force_bank_floor",
                "positive and at most one over the number of members",
            ));
        }
        let [lo, hi] = self.elongation_range;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(config_error("elongation_range", "finite and increasing"));
        }
        let [clo, chi] = self.contact_band;
        if !(clo.is_finite() && chi.is_finite() && clo >= 0.0 && clo < chi) {
            return Err(config_error(
                "contact_band",
                "finite, the lower value >= 0 and below the upper",
            ));
        }
        if !(self.quasi_static_hz.is_finite() && self.quasi_static_hz >= 0.0) {
            return Err(config_error("quasi_static_hz", "finite and >= 0"));
        }
        if let Some(name) = self.drift.invalid() {
            return Err(config_error(
                name,
                "finite and positive, the deadband at most the threshold",
            ));
        }
        if let Some(name) = self.stuck.invalid() {
            return Err(config_error(name, FINITE_POSITIVE));
        }
        if self.max_gap <= self.nominal_dt {
            return Err(config_error("max_gap", "longer than nominal_dt"));
        }
        Ok(())
    }

    /// The observer's base pole radius (rad/s).
    pub fn force_omega(&self) -> f64 {
        2.0 * core::f64::consts::PI * self.force_bandwidth_hz
    }

    /// The filter bank's design: its intensities are made for the SEA's pose noise.
    pub fn force_bank_design(&self) -> BankDesign {
        BankDesign {
            bandwidth_hz: self.force_bank_hz,
            pose_variance: self.q_sea_sigma * self.q_sea_sigma,
            nominal_dt: self.nominal_dt,
            memory: self.force_bank_memory,
            floor: self.force_bank_floor,
        }
    }

    /// How the observer's radius follows the force.
    pub fn force_adaptation(&self) -> Adaptation {
        Adaptation {
            max_ratio: self.force_bandwidth_max_hz / self.force_bandwidth_hz,
            window: self.force_lag_window,
            threshold: self.force_lag_threshold,
        }
    }
}

/// The streaming estimator (fixed size; `step` never allocates).
#[derive(Clone, Debug)]
pub struct Estimator {
    model: Model,
    config: EstimatorConfig,
    q_filter: [KalmanCa; 2],
    force_observer: [DisturbanceObserver; 2],
    force_bank: ForceBank,
    q_m_filter: KalmanCaPair,
    tau_m_filter: KalmanCaPair,
    /// Per drum: the last encoder reading, when it last changed, and which way.
    encoder_tick: [(f64, f64, f64); 2],
    /// Per drum, at its last count: the spring torque predicted from the motor
    /// and the one from the cable kinematics (NaN until the first count).
    drum_hold: [(f64, f64); 2],
    observer: MomentumObserver,
    /// The model's acceleration at the last estimate: the filter's input.
    accel_model: ModelAcceleration,
    last_t: f64,
    since_start: u32,
    /// The quasi-static split of the model-aided filter.
    split: QuasiStaticSplit,
    monitor: Monitor,
    drift: Drift,
}

fn finite<const N: usize>(v: &[f64; N]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn within<const N: usize>(v: &[f64; N], limit: f64) -> bool {
    v.iter().all(|x| x.abs() <= limit)
}

/// A channel after the range checks: usable, absent, or rejected.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Channel<T> {
    Ok(T),
    Missing,
    OutOfRange,
}

impl<T: Copy> Channel<T> {
    pub fn ok(&self) -> Option<T> {
        match self {
            Channel::Ok(v) => Some(*v),
            _ => None,
        }
    }

    fn check(v: Option<T>, finite: impl Fn(&T) -> bool, ok: impl Fn(&T) -> bool) -> Self {
        match v {
            None => Channel::Missing,
            Some(x) if !finite(&x) => Channel::Missing,
            Some(x) if !ok(&x) => Channel::OutOfRange,
            Some(x) => Channel::Ok(x),
        }
    }

    /// MISSING_INPUT or OUT_OF_RANGE for a channel the estimate needs.
    fn note_required(&self, flags: &mut Flags) {
        match self {
            Channel::Ok(_) => {}
            Channel::Missing => flags.insert(Flags::MISSING_INPUT),
            Channel::OutOfRange => flags.insert(Flags::OUT_OF_RANGE),
        }
    }

    /// OUT_OF_RANGE only: an optional channel may be absent.
    fn note_optional(&self, flags: &mut Flags) {
        if let Channel::OutOfRange = self {
            flags.insert(Flags::OUT_OF_RANGE);
        }
    }
}

/// Stage 2: every channel of a sample, checked for presence and range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Channels {
    pub q_m: Channel<[f64; 2]>,
    pub d_ab: Channel<[f64; 2]>,
    pub inclinometer: Channel<[f64; 2]>,
    pub tau_m: Channel<[f64; 2]>,
    pub f_cn: Channel<[f64; 3]>,
    /// MISSING_INPUT and OUT_OF_RANGE as the checks found them.
    pub flags: Flags,
}

impl Channels {
    pub fn check(cfg: &EstimatorConfig, s: &Sample) -> Self {
        let [lo, hi] = cfg.elongation_range;
        let c = Self {
            q_m: Channel::check(Some(s.q_m), finite, |v| within(v, cfg.q_m_limit)),
            d_ab: Channel::check(Some(s.d_ab), finite, |v| {
                v.iter().all(|x| *x >= lo && *x <= hi)
            }),
            inclinometer: Channel::check(s.inclinometer, finite, |v| {
                within(v, cfg.inclinometer_limit)
            }),
            tau_m: Channel::check(s.tau_m, finite, |v| within(v, cfg.tau_m_limit)),
            f_cn: Channel::check(s.f_cn, finite, |v| within(v, cfg.f_cn_limit)),
            flags: Flags::empty(),
        };
        let mut flags = Flags::empty();
        c.q_m.note_required(&mut flags);
        c.d_ab.note_required(&mut flags);
        if cfg.pose_source != PoseSource::Sea {
            c.inclinometer.note_required(&mut flags);
        }
        c.tau_m.note_optional(&mut flags);
        c.f_cn.note_optional(&mut flags);
        Self { flags, ..c }
    }
}

/// Stage 3: the pose measurements of q, with x_Tr from the SEA and from the
/// inclinometer's axis for the stuck-sensor test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseMeasurements {
    pub q_sea: Option<Vector2<f64>>,
    pub x_tr_sea: Option<Vector3<f64>>,
    pub q_inclinometer: Option<Vector2<f64>>,
    pub x_tr_inclinometer: Option<Vector3<f64>>,
    /// MISSING_INPUT, OUT_OF_WORKSPACE, SENSOR_DISAGREEMENT.
    pub flags: Flags,
}

impl PoseMeasurements {
    pub fn new(p: &Model, cfg: &EstimatorConfig, ch: &Channels) -> Self {
        let mut flags = Flags::empty();
        let mut x_tr_sea = None;
        let q_sea = match (ch.q_m.ok(), ch.d_ab.ok()) {
            // The `_checked` forms read the model's cached workspace edge.
            (Some(qm), Some(d)) => {
                match sea_forward_kinematics_checked(p, qm, d, &mut ()).and_then(|x| {
                    x_tr_sea = Some(x.na());
                    q_from_x_tr_checked(p, x, &mut ())
                }) {
                    Ok([a, b]) => Some(Vector2::new(a, b)),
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
        let (q_inclinometer, x_tr_inclinometer) = match ch.inclinometer.ok() {
            Some(v) => match cfg.inclinometer_kind {
                InclinometerKind::RollPitch => match q_and_axis_from_inclinometer(&v.into()) {
                    Ok((q, u)) => (Some(q), Some(x_tr_from_axis(p, V3::from_na(&u)).re())),
                    Err(_) => (None, None),
                },
                InclinometerKind::AlphaBeta => {
                    let q = Vector2::from(v);
                    (Some(q), Some(x_tr_from_q(p, &q)))
                }
            },
            None => (None, None),
        };
        if let (Some(a), Some(b)) = (q_sea, q_inclinometer) {
            if (a - b).amax() > cfg.pose_disagreement {
                flags.insert(Flags::SENSOR_DISAGREEMENT);
            }
        }
        Self {
            q_sea,
            x_tr_sea,
            q_inclinometer,
            x_tr_inclinometer,
            flags,
        }
    }

    /// The measurements the pose source uses, with their standard deviations
    /// (applied one after the other by the Kalman filters).
    pub fn used(&self, cfg: &EstimatorConfig) -> [Option<(Vector2<f64>, f64)>; 2] {
        let sea = self.q_sea.map(|q| (q, cfg.q_sea_sigma));
        let inc = self.q_inclinometer.map(|q| (q, cfg.q_inclinometer_sigma));
        match cfg.pose_source {
            PoseSource::Sea => [sea, None],
            PoseSource::Inclinometer => [inc, None],
            PoseSource::Fused => [sea, inc],
        }
    }

    /// The pose the source uses as one measurement, with its standard
    /// deviation: one of [`Self::used`], or with both their mean weighted by
    /// the inverse variances.
    pub fn fused(&self, cfg: &EstimatorConfig) -> Option<(Vector2<f64>, f64)> {
        match self.used(cfg) {
            [Some((a, sa)), Some((b, sb))] => {
                let (wa, wb) = (1.0 / (sa * sa), 1.0 / (sb * sb));
                Some((
                    (a * wa + b * wb) / (wa + wb),
                    sa * sb / libm::sqrt(sa * sa + sb * sb),
                ))
            }
            [Some(m), None] | [None, Some(m)] => Some(m),
            [None, None] => None,
        }
    }
}

/// Stage 5: the cables at a pose x_Tr and drum angles q_m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cables {
    pub lengths: [f64; 4],
    /// Unit directions from P_Tr toward each anchor.
    pub directions: [Vector3<f64>; 4],
    pub elongation: [f64; 4],
    pub tension: [f64; 4],
    pub slack: [bool; 4],
    /// F_Tr (Eq. 10).
    pub f_tr: Vector3<f64>,
    /// tau_S (corrected Eq. 12).
    pub tau_s: Vector2<f64>,
}

impl Cables {
    pub fn new(p: &Params, x_tr: &Vector3<f64>, q_m: &Vector2<f64>) -> Self {
        let (lengths, directions) = cable_geometry(p, x_tr);
        let elongation = spring_elongation_from_lengths(p, &lengths, q_m);
        let (tension, slack) = tensions(p, &elongation);
        Self {
            lengths,
            directions,
            elongation,
            tension,
            slack,
            f_tr: transmission_force_from_directions(&directions, &tension),
            tau_s: spring_torques(p, &tension),
        }
    }

    /// SLACK and the per-spring bits.
    pub fn flags(&self) -> Flags {
        let mut flags = Flags::empty();
        for (i, sl) in self.slack.iter().enumerate() {
            if *sl {
                flags.insert(Flags::SLACK | Flags::slack(i));
            }
        }
        flags
    }
}

/// Stage 6: the model's acceleration a = M^-1 (J_Tr^T F_Tr - c - g) and its
/// stiffness kappa = diag(M^-1 J_Tr^T K_c J_Tr), K_c = sum over the taut
/// cables of k_i u_i u_i^T (axial stiffness: it shapes the filter's
/// covariance, not its mean).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelAcceleration {
    pub accel: Vector2<f64>,
    pub stiffness: Vector2<f64>,
}

impl ModelAcceleration {
    pub const NONE: Self = Self {
        accel: Vector2::new(0.0, 0.0),
        stiffness: Vector2::new(0.0, 0.0),
    };

    /// None where M is singular (no model this sample).
    pub fn new(
        p: &Params,
        terms: &DynTerms,
        tau_tr: &Vector2<f64>,
        cables: &Cables,
    ) -> Option<Self> {
        let m = Factor2::new(&terms.m);
        let accel = m.solve2(&(tau_tr - terms.c - terms.g))?;
        Some(Self {
            accel,
            stiffness: cable_stiffness(p, &terms.j_tr, &terms.m, m.det(), cables),
        })
    }
}

/// diag(M^-1 J_Tr^T K_c J_Tr) as sum k_i v_i v_i^T, v_i = J_Tr^T u_i.
fn cable_stiffness(
    p: &Params,
    j_tr: &Matrix3x2<f64>,
    m: &nalgebra::Matrix2<f64>,
    det: f64,
    cables: &Cables,
) -> Vector2<f64> {
    if det == 0.0 {
        return Vector2::zeros();
    }
    let mut kq = [0.0; 3];
    for i in 0..4 {
        if !cables.slack[i] {
            let v = j_tr.transpose() * cables.directions[i];
            let k = p.k_s[i];
            kq[0] += k * v[0] * v[0];
            kq[1] += k * v[0] * v[1];
            kq[2] += k * v[1] * v[1];
        }
    }
    Vector2::new(
        (m[(1, 1)] * kq[0] - m[(0, 1)] * kq[1]) / det,
        (m[(0, 0)] * kq[2] - m[(1, 0)] * kq[1]) / det,
    )
}

/// The 1-sigma of F_Cn = J_Cn (J_Cn^T J_Cn)^-1 M a for independent errors
/// of a's two coordinates of variances `var_a`: the root of the diagonal of
/// L M diag(var_a) M^T L^T, L the lift (docs/model.md Sec. 8.4).
fn f_cn_sigma(
    j_cn: &JacobianGram,
    m: &nalgebra::Matrix2<f64>,
    var_a: &Vector2<f64>,
) -> Vector3<f64> {
    if !var_a.iter().all(|v| v.is_finite()) {
        // The filter keeps no covariance: no lift to make.
        return Vector3::repeat(f64::NAN);
    }
    let mut var = Vector3::zeros();
    for i in 0..2 {
        match j_cn.lift(&(m.column(i) * libm::sqrt(var_a[i]))) {
            Ok(c) => var += c.component_mul(&c),
            Err(_) => return Vector3::repeat(f64::NAN),
        }
    }
    var.map(libm::sqrt)
}

/// Stage 4's result: the filtered motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    pub q: Vector2<f64>,
    pub qd: Vector2<f64>,
    /// The disturbance state: the acceleration the model misses (model-aided)
    /// or q'' itself (model-free).
    pub disturbance: Vector2<f64>,
    /// Variance of the disturbance state, the filter bank only (NaN otherwise).
    pub disturbance_variance: Vector2<f64>,
    /// A pose measurement was applied.
    pub measured: bool,
    /// The filter has a state (a pose has been measured since the start).
    pub initialized: bool,
}

/// Stage 7's result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForce {
    pub qdd: Vector2<f64>,
    /// M q'' + c + g.
    pub required: Vector2<f64>,
    pub tau_c: Vector2<f64>,
    pub tau_c_observer: Vector2<f64>,
    /// (F_Cn, F_Cn from the observer, the unobservable normal), if J_Cn has full rank.
    pub f_cn: Option<(Vector3<f64>, Vector3<f64>, Vector3<f64>)>,
    /// The 1-sigma of each component of F_Cn (NaN without a covariance).
    pub f_cn_sigma: Vector3<f64>,
}

/// The model-aided filter's quasi-static split: the slow part of the model
/// acceleration and the contact detection that weights it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct QuasiStaticSplit {
    /// First-order low-pass of the model acceleration at `quasi_static_hz`;
    /// NaN until the first model evaluation.
    slow: Vector2<f64>,
    /// Running mean square of the estimated F_Cn (N^2).
    mean_square: f64,
    /// The contact weight applied at the last sample.
    weight: f64,
}

impl QuasiStaticSplit {
    const NEW: Self = Self {
        slow: Vector2::new(f64::NAN, f64::NAN),
        mean_square: 0.0,
        weight: 0.0,
    };

    /// 0 with a free handle, 1 while a contact force is detected (a C1 ramp
    /// across `band`).
    fn contact_weight(&self, band: [f64; 2]) -> f64 {
        let [lo, hi] = band;
        let x = ((libm::sqrt(self.mean_square) - lo) / (hi - lo)).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    }
}

impl Estimator {
    pub fn new(model: Model, config: EstimatorConfig) -> Result<Self, EstimatorError> {
        config.validate()?;
        Ok(Self {
            model,
            config,
            q_filter: [KalmanCa::new(config.q_jerk_psd); 2],
            force_observer: [DisturbanceObserver::new(
                config.force_omega(),
                config.force_adaptation(),
            ); 2],
            force_bank: ForceBank::new(config.force_bank_design()),
            q_m_filter: KalmanCaPair::new(config.q_m_jerk_psd),
            tau_m_filter: KalmanCaPair::new(config.tau_m_jerk_psd),
            encoder_tick: [(f64::NAN, f64::NAN, 0.0); 2],
            drum_hold: [(f64::NAN, f64::NAN); 2],
            observer: MomentumObserver::new(config.observer_gain),
            accel_model: ModelAcceleration::NONE,
            last_t: f64::NAN,
            since_start: 0,
            split: QuasiStaticSplit::NEW,
            monitor: Monitor::new(),
            drift: Drift::NEW,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn params(&self) -> &Params {
        self.model.params()
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// Restart the filters and the observer; the next sample initialises them.
    pub fn reset(&mut self) {
        self.q_filter.iter_mut().for_each(KalmanCa::reset);
        self.force_observer
            .iter_mut()
            .for_each(DisturbanceObserver::reset);
        self.force_bank.reset();
        self.split = QuasiStaticSplit::NEW;
        self.q_m_filter.reset();
        self.tau_m_filter.reset();
        self.observer.reset();
        self.encoder_tick = [(f64::NAN, f64::NAN, 0.0); 2];
        self.drum_hold = [(f64::NAN, f64::NAN); 2];
        self.accel_model = ModelAcceleration::NONE;
        self.last_t = f64::NAN;
        self.since_start = 0;
        self.monitor.reset();
        self.drift.reset();
    }

    /// The channels the last step found stuck ([`Monitor`] bits).
    pub fn stuck_channels(&self) -> u8 {
        self.monitor.stuck()
    }

    /// Stage 1: the step since the last sample. A non-increasing or too long
    /// step restarts the filters (TIME_JUMP); the first sample after a
    /// (re)start uses `nominal_dt`.
    pub fn advance_time(&mut self, t: f64) -> (f64, Flags) {
        let mut flags = Flags::empty();
        let dt = t - self.last_t;
        if self.last_t.is_finite() && !(dt > 0.0 && dt <= self.config.max_gap) {
            flags.insert(Flags::TIME_JUMP);
            self.reset();
        }
        let dt = if self.last_t.is_finite() {
            dt
        } else {
            self.config.nominal_dt
        };
        (dt, flags)
    }

    /// Stage 4: predict every filter by dt, then apply what was measured.
    pub fn filter_motion(
        &mut self,
        dt: f64,
        t: f64,
        pose: &PoseMeasurements,
        ch: &Channels,
    ) -> Motion {
        let cfg = &self.config;
        let measured = match cfg.motion_filter {
            MotionFilter::ForceObserver => {
                let z = pose.fused(cfg);
                for (i, f) in self.force_observer.iter_mut().enumerate() {
                    if f.is_initialized() {
                        f.predict(dt, self.accel_model.accel[i], self.accel_model.stiffness[i]);
                    }
                    match z {
                        Some((q, sigma)) if f.is_initialized() => f.update(q[i], sigma, dt),
                        Some((q, _)) => f.init(q[i]),
                        None => {}
                    }
                }
                z.is_some()
            }
            MotionFilter::ForceBank => {
                let measurements = pose.used(cfg);
                let b = &mut self.force_bank;
                if b.is_initialized() {
                    for i in 0..2 {
                        b.predict(
                            i,
                            dt,
                            self.accel_model.accel[i],
                            self.accel_model.stiffness[i],
                        );
                    }
                    let mut ok = true;
                    for (q, sigma) in measurements.iter().flatten() {
                        for i in 0..2 {
                            ok &= b.update(i, q[i], sigma * sigma, dt);
                        }
                    }
                    // A bank the pose has left far behind (a pose that jumped
                    // when a stuck sensor let go, a state kicked by the model
                    // at the workspace edge) starts again from it.
                    if let (false, Some((q, sigma))) = (ok, pose.fused(cfg)) {
                        b.init(q.into(), sigma * sigma);
                        self.since_start = 0;
                    }
                } else if let Some((q, sigma)) = pose.fused(cfg) {
                    b.init(q.into(), sigma * sigma);
                }
                measurements.iter().any(Option::is_some)
            }
            _ => {
                let measurements = pose.used(cfg);
                let mut measured = false;
                for (i, f) in self.q_filter.iter_mut().enumerate() {
                    if f.is_initialized() {
                        f.predict(dt, self.accel_model.accel[i], self.accel_model.stiffness[i]);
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
                measured
            }
        };
        // The drums, and the motor torques for the test-2 virtual sensor:
        // each pair is measured together, so it shares one covariance.
        for (g, z, sigma) in [
            (&mut self.q_m_filter, &ch.q_m, cfg.q_m_sigma),
            (&mut self.tau_m_filter, &ch.tau_m, cfg.tau_m_sigma),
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
        if let Some(qm) = ch.q_m.ok() {
            for (tick, v) in self.encoder_tick.iter_mut().zip(qm) {
                let last = tick.0;
                if !(v == last) {
                    let dir = if last.is_finite() {
                        (v - last).signum()
                    } else {
                        0.0
                    };
                    *tick = (v, t, dir);
                }
            }
        }
        let mut disturbance_variance = Vector2::repeat(f64::NAN);
        let (initialized, [sa, sb]) = match cfg.motion_filter {
            MotionFilter::ForceObserver => {
                let [a, b] = &self.force_observer;
                (a.is_initialized(), [a.state().xyz(), b.state().xyz()])
            }
            MotionFilter::ForceBank => {
                let b = &mut self.force_bank;
                let [sa, sb] = [b.mixed(0), b.mixed(1)];
                disturbance_variance = Vector2::new(sa.a_variance, sb.a_variance);
                (b.is_initialized(), [sa.mean.into(), sb.mean.into()])
            }
            _ => {
                let [a, b] = &self.q_filter;
                (a.is_initialized(), [a.state(), b.state()])
            }
        };
        Motion {
            q: Vector2::new(sa[0], sb[0]),
            qd: Vector2::new(sa[1], sb[1]),
            disturbance: Vector2::new(sa[2], sb[2]),
            disturbance_variance,
            measured,
            initialized,
        }
    }

    /// Stage 7: q'' and tau_c from the filter, and the momentum observer's
    /// tau_c, each mapped to the minimum-norm F_Cn. Sets the model's
    /// acceleration for the next prediction.
    fn contact_force(
        &mut self,
        dt: f64,
        motion: &Motion,
        terms: &DynTerms,
        tau_tr: &Vector2<f64>,
        cables: &Cables,
    ) -> ContactForce {
        let qdd = match self.config.motion_filter {
            MotionFilter::ConstantAcceleration => motion.disturbance,
            MotionFilter::ModelAided | MotionFilter::ForceObserver | MotionFilter::ForceBank => {
                // q'' = model + disturbance, so that M q'' + c + g - J_Tr^T
                // F_Tr = M (disturbance) exactly. Singular M: no model this
                // sample, q'' is the disturbance state.
                match ModelAcceleration::new(&self.model, terms, tau_tr, cables) {
                    Some(model) if self.config.motion_filter == MotionFilter::ModelAided => {
                        self.split_quasi_static(dt, model)
                    }
                    Some(model) => {
                        self.accel_model = model;
                        motion.disturbance + model.accel
                    }
                    None => {
                        self.accel_model = ModelAcceleration::NONE;
                        motion.disturbance
                    }
                }
            }
        };
        let required = terms.required_force(&qdd);
        let tau_c = required - tau_tr;
        let tau_c_observer =
            self.observer
                .step(dt, &(terms.m * motion.qd), tau_tr, &terms.observer_beta());
        // The minimum-norm F_Cn of both, with one J_Cn^T J_Cn.
        let j_cn = JacobianGram::new(&terms.j_cn);
        let f_cn_sigma = f_cn_sigma(&j_cn, &terms.m, &motion.disturbance_variance)
            * self.config.f_cn_sigma_scale;
        let f_cn = match (j_cn.lift(&tau_c), j_cn.lift(&tau_c_observer), j_cn.normal()) {
            (Ok(f), Ok(fo), Some(n)) => {
                let w = (dt / self.config.contact_window).min(1.0);
                self.split.mean_square += (f.norm_squared() - self.split.mean_square) * w;
                Some((f, fo, n))
            }
            _ => None,
        };
        ContactForce {
            qdd,
            required,
            tau_c,
            tau_c_observer,
            f_cn,
            f_cn_sigma,
        }
    }

    /// The model-aided filter's input and q'': the model's acceleration less
    /// its quasi-static part while a contact force is detected (a patient
    /// holding the handle balances the cables quasi-statically), so that
    /// tau_c = M (third state - slow part).
    fn split_quasi_static(&mut self, dt: f64, model: ModelAcceleration) -> Vector2<f64> {
        let cfg = &self.config;
        let a = model.accel;
        let slow = if cfg.quasi_static_hz > 0.0 {
            let wdt = 2.0 * core::f64::consts::PI * cfg.quasi_static_hz * dt;
            let prev = self.split.slow;
            let lp = if prev[0].is_finite() {
                prev + (a - prev) * (wdt / (1.0 + wdt))
            } else {
                a
            };
            self.split.slow = lp;
            // A change of weight moves the input; the third state takes it up
            // so that q'' and tau_c stay continuous.
            let w = self.split.contact_weight(cfg.contact_band);
            for (f, v) in self.q_filter.iter_mut().zip(lp.iter()) {
                f.shift_third((w - self.split.weight) * v);
            }
            self.split.weight = w;
            lp * w
        } else {
            Vector2::zeros()
        };
        let third = Vector2::new(self.q_filter[0].state()[2], self.q_filter[1].state()[2]);
        self.accel_model = ModelAcceleration {
            accel: a - slow,
            stiffness: model.stiffness,
        };
        third + a - slow
    }

    /// Stage 8: the paper's test-2 virtual sensor, (dA, dB) from motor torque
    /// through Eq. 11 backward and the corrected Eq. 12, never from the
    /// potentiometers. `tau_s_kinematic`: tau_S from the cable kinematics.
    fn torque_sensor(
        &mut self,
        t: f64,
        dt: f64,
        lengths: &[f64; 4],
        tau_s_kinematic: &Vector2<f64>,
    ) -> Option<Vector2<f64>> {
        let (p, cfg) = (&self.model, &self.config);
        let tm = [self.tau_m_filter.state(0)[0], self.tau_m_filter.state(1)[0]];
        let [ma, mb] = [self.q_m_filter.state(0), self.q_m_filter.state(1)];
        let mut tau_s = Vector2::zeros();
        for j in 0..2 {
            let (_, t_tick, dir) = self.encoder_tick[j];
            // The drum can only turn the way the encoder last counted, and no
            // faster than one count since then.
            let v = [ma[1], mb[1]][j];
            let bound = cfg.q_m_quantum / (t - t_tick).max(dt);
            let qd_m = if v * dir > 0.0 {
                v.clamp(-bound, bound)
            } else {
                0.0
            };
            let qdd_m = [ma[2], mb[2]][j];
            let net = tm[j] - p.i_m[j] * qdd_m - p.b_m[j] * qd_m;
            // The Coulomb term of Eq. 11 with the drum's stiction. A drum that
            // counts now slides: F_c tanh(beta q') = F_c sign(q') (beta q' is
            // in the hundreds at one count per sample). One that has not
            // counted since may stick: its friction is then whatever balances,
            // within [-F_c, F_c], and its springs change only as the
            // pantograph moves the cables (tau_S from the kinematics).
            let (held, kin) = self.drum_hold[j];
            if t_tick == t || !held.is_finite() {
                tau_s[j] = net - p.f_c[j] * dir;
                self.drum_hold[j] = (tau_s[j], tau_s_kinematic[j]);
            } else {
                let held = held + (tau_s_kinematic[j] - kin);
                tau_s[j] = net - (net - held).clamp(-p.f_c[j], p.f_c[j]);
            }
        }
        elongation_from_spring_torque_lengths(p, lengths, &tau_s).ok()
    }

    /// Estimate from one sample.
    pub fn step(&mut self, s: &Sample) -> Estimate {
        if !s.t.is_finite() {
            return Estimate::invalid(
                s.t,
                Flags::TIME_JUMP | Flags::MISSING_INPUT | Flags::DYNAMICS_INVALID,
            );
        }
        let (dt, mut flags) = self.advance_time(s.t);
        let ch = Channels::check(&self.config, s);
        let pose = PoseMeasurements::new(&self.model, &self.config, &ch);
        flags.insert(ch.flags | pose.flags);
        let motion = self.filter_motion(dt, s.t, &pose, &ch);
        if !motion.measured {
            flags.insert(Flags::PREDICTED_ONLY);
        }
        self.last_t = s.t;
        if !motion.initialized {
            return Estimate::invalid(s.t, flags | Flags::DYNAMICS_INVALID);
        }
        if self.since_start < self.config.warmup_samples {
            flags.insert(Flags::WARMING_UP);
            self.since_start += 1;
        }
        let mut e = Estimate::invalid(s.t, flags);
        e.q = motion.q.into();
        e.qd = motion.qd.into();
        e.qdd = (motion.disturbance + self.accel_model.accel).into();

        let terms = match dynamics_terms_lean(&self.model, &motion.q, &motion.qd) {
            Ok(t) => t,
            Err(_) => {
                self.accel_model = ModelAcceleration::NONE;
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
        let q_m_now = ch.q_m.ok().map(Vector2::from).unwrap_or_else(|| {
            Vector2::new(self.q_m_filter.state(0)[0], self.q_m_filter.state(1)[0])
        });
        let cables = Cables::new(&self.model, &terms.x_tr, &q_m_now);
        flags.insert(cables.flags());
        e.elongation = cables.elongation;
        e.tension = cables.tension;
        e.f_tr = cables.f_tr.into();
        e.tau_s = cables.tau_s.into();
        // J_Tr^T F_Tr and J_Tr's gram serve F_Tr's tangential part, tau_c
        // and test 3.
        let tau_tr = terms.j_tr.transpose() * cables.f_tr;
        let j_tr = JacobianGram::new(&terms.j_tr);
        if let Ok(t) = j_tr.lift(&tau_tr) {
            e.f_tr_tangent = t.into();
        }

        let force = self.contact_force(dt, &motion, &terms, &tau_tr, &cables);
        e.qdd = force.qdd.into();
        e.tau_c = force.tau_c.into();
        e.tau_c_observer = force.tau_c_observer.into();
        match force.f_cn {
            Some((f, fo, n)) => {
                e.f_cn = f.into();
                e.f_cn_observer = fo.into();
                e.f_cn_unobservable = n.into();
                e.f_cn_sigma = force.f_cn_sigma.into();
            }
            None => flags.insert(Flags::DYNAMICS_INVALID),
        }

        let mut residual = None;
        if ch.tau_m.ok().is_some() {
            if let Some(d) = self.torque_sensor(s.t, dt, &cables.lengths, &cables.tau_s) {
                e.d_ab_from_torque = d.into();
                if let Some(meas) = ch.d_ab.ok() {
                    let r = Vector2::from(meas) - d;
                    if !flags.contains(Flags::SLACK) {
                        if r.amax() > self.config.elongation_disagreement {
                            flags.insert(Flags::SENSOR_DISAGREEMENT);
                        }
                        residual = Some(r.into());
                    }
                }
            }
        }
        let k_s = self.model.params().k_s.iter().sum::<f64>() / 4.0;
        let drift = self.drift.step(&self.config.drift, dt, residual, k_s);
        flags.set(Flags::PARAMS_MISMATCH, drift.mismatch);
        if drift.force_sigma > 0.0 {
            let widen = drift.force_sigma * drift.force_sigma;
            e.f_cn_sigma = e.f_cn_sigma.map(|v| libm::sqrt(v * v + widen));
        }
        // The paper's test 3: F_Tr from the pantograph model and a measured F_Cn.
        if let Some(f) = ch.f_cn.ok() {
            if let Ok(t) =
                f_tr_tangent_from_required(&j_tr, &terms.j_cn, &force.required, &Vector3::from(f))
            {
                e.f_tr_tangent_from_f_cn = t.into();
            }
        }
        let p = &self.model;
        let predicted = Predictions {
            cable: pose.x_tr_inclinometer.map(|x| cable_offsets(p, &x)),
            inclinometer: match (pose.q_sea, pose.x_tr_sea, self.config.inclinometer_kind) {
                (Some(_), Some(x), InclinometerKind::RollPitch) => inclinometer_from_x_tr(p, &x),
                (Some(q), _, InclinometerKind::AlphaBeta) => q,
                _ => Vector2::repeat(f64::NAN),
            },
            d_from_torque: e.d_ab_from_torque,
        };
        let stuck = self
            .monitor
            .step_predicted(&self.config.stuck, p, s, &predicted, dt);
        flags.set(Flags::SENSOR_STUCK, stuck);
        e.flags = flags.0;
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_flag_what_is_missing_or_out_of_range() {
        let cfg = EstimatorConfig::default();
        let mut s = Sample::new(0.0, [0.0, f64::NAN], [0.0, 0.0]);
        s.tau_m = Some([1e3, 0.0]);
        let ch = Channels::check(&cfg, &s);
        assert_eq!(ch.q_m, Channel::Missing);
        assert_eq!(ch.d_ab, Channel::Ok([0.0, 0.0]));
        assert_eq!(ch.tau_m, Channel::OutOfRange);
        assert_eq!(ch.f_cn, Channel::Missing);
        // The fused pose needs the inclinometer; an absent force sensor is fine.
        assert_eq!(
            ch.flags,
            Flags::MISSING_INPUT | Flags::OUT_OF_RANGE,
            "{:?}",
            ch.flags
        );
        let sea_only = EstimatorConfig {
            pose_source: PoseSource::Sea,
            ..cfg
        };
        let ok = Channels::check(&sea_only, &Sample::new(0.0, [0.1, 0.2], [0.0, 0.0]));
        assert_eq!(ok.flags, Flags::empty());
    }

    #[test]
    fn pose_from_the_sea_and_the_inclinometer_agree_at_rest() {
        let p = Model::default();
        let cfg = EstimatorConfig::default();
        let mut s = Sample::new(0.0, [0.0, 0.0], [0.0, 0.0]);
        s.inclinometer = Some([0.0, 0.0]);
        let pose = PoseMeasurements::new(&p, &cfg, &Channels::check(&cfg, &s));
        assert!(pose.q_sea.unwrap().amax() < 1e-12);
        assert!(pose.q_inclinometer.unwrap().amax() < 1e-12);
        assert_eq!(pose.flags, Flags::empty());
        assert!(pose.fused(&cfg).unwrap().0.amax() < 1e-12);
        // One degree apart is SENSOR_DISAGREEMENT.
        s.inclinometer = Some([2.0_f64.to_radians(), 0.0]);
        let pose = PoseMeasurements::new(&p, &cfg, &Channels::check(&cfg, &s));
        assert!(pose.flags.contains(Flags::SENSOR_DISAGREEMENT));
        // A pose beyond the edge is OUT_OF_WORKSPACE, not a NaN.
        let far = Sample::new(0.0, [0.0, 0.0], [0.05, 0.05]);
        let pose = PoseMeasurements::new(&p, &cfg, &Channels::check(&cfg, &far));
        assert!(pose.q_sea.is_none() && pose.flags.contains(Flags::OUT_OF_WORKSPACE));
    }

    #[test]
    fn cables_at_equilibrium_carry_the_pretension_and_no_force() {
        let p = Params::default();
        let c = Cables::new(&p, &Vector3::zeros(), &Vector2::zeros());
        for t in c.tension {
            assert!((t - 120.0).abs() < 1e-9);
        }
        assert!(c.f_tr.norm() < 1e-9 && c.tau_s.norm() < 1e-9);
        assert_eq!(c.flags(), Flags::empty());
        // Paying out 40 mm of cable A slackens it.
        let c = Cables::new(&p, &Vector3::zeros(), &Vector2::new(-0.04 / p.r_m[0], 0.0));
        assert!(c.slack[0] && c.flags().contains(Flags::slack(0)));
    }

    #[test]
    fn model_acceleration_is_the_forward_dynamics_without_contact() {
        let p = Params::default();
        let q = Vector2::new(0.05, -0.03);
        let qd = Vector2::new(0.2, 0.1);
        let terms = crate::pantograph::dynamics_terms(&p, &q, &qd).unwrap();
        let q_m = Vector2::new(0.1, -0.2);
        let cables = Cables::new(&p, &terms.x_tr, &q_m);
        let tau_tr = terms.j_tr.transpose() * cables.f_tr;
        let m = ModelAcceleration::new(&p, &terms, &tau_tr, &cables).unwrap();
        let fd = crate::pantograph::forward_dynamics(&p, &q, &qd, &cables.f_tr, &Vector3::zeros())
            .unwrap();
        assert!((m.accel - fd).amax() < 1e-9);
        // The cables stiffen both coordinates: kappa > 0.
        assert!(m.stiffness.iter().all(|k| *k > 100.0), "{:?}", m.stiffness);
    }

    #[test]
    fn time_jumps_restart_and_the_first_step_is_nominal() {
        let mut est = Estimator::new(Model::default(), EstimatorConfig::default()).unwrap();
        assert_eq!(est.advance_time(0.0), (1e-3, Flags::empty()));
        est.last_t = 0.0;
        let (dt, f) = est.advance_time(0.002);
        assert!((dt - 0.002).abs() < 1e-15 && f == Flags::empty());
        assert_eq!(est.advance_time(-1.0).1, Flags::TIME_JUMP);
        assert!(est.last_t.is_nan());
    }

    #[test]
    fn config_errors_name_the_setting_and_the_requirement() {
        let bad = EstimatorConfig {
            force_bandwidth_hz: 400.0,
            ..Default::default()
        };
        let e = bad.validate().unwrap_err();
        assert_eq!(
            e,
            EstimatorError::Config {
                setting: "force_bandwidth_hz",
                requirement: "at most a fifth of the sample rate (1 / nominal_dt)"
            }
        );
        assert!(displays(&e, "at most a fifth of the sample rate"));
        let bad = EstimatorConfig {
            max_gap: 1e-4,
            ..Default::default()
        };
        let e = bad.validate().unwrap_err();
        assert_eq!(
            e,
            EstimatorError::Config {
                setting: "max_gap",
                requirement: "longer than nominal_dt"
            }
        );
    }

    /// Whether the error's message contains `needle` (formatted into a
    /// fixed buffer: the crate has no alloc).
    fn displays(e: &EstimatorError, needle: &str) -> bool {
        use core::fmt::Write;
        struct Buf([u8; 256], usize);
        impl Write for Buf {
            fn write_str(&mut self, s: &str) -> core::fmt::Result {
                let b = s.as_bytes();
                let end = (self.1 + b.len()).min(self.0.len());
                self.0[self.1..end].copy_from_slice(&b[..end - self.1]);
                self.1 = end;
                Ok(())
            }
        }
        let mut b = Buf([0; 256], 0);
        write!(b, "{e}").unwrap();
        core::str::from_utf8(&b.0[..b.1]).unwrap().contains(needle)
    }
}
