//! A deterministic simulator of the whole robot: two motors with Eq. 11 under
//! a position controller, the four cables with pretension and slack, the
//! pantograph (M q'' + c + g = J_Tr^T F_Tr + J_Cn^T F_Cn), a patient's
//! spring-damper pull at the handle, and the sensors of docs/model.md Sec. 9
//! (quantisation and noise, seeded).
//!
//! Integration: 10 substeps per sample (10 kHz). The drums take a
//! semi-implicit step with the Coulomb term F_c tanh(beta q') implicit (its
//! slope near 1e6 /s is far outside an explicit step's stability region, docs/model.md
//! Sec. 9), the pantograph a classical RK4 step with the drums held.
use crate::patient::{PatientForce, PatientForceSignal};
use crate::rng::Rng;
use core::f64::consts::PI;
use nalgebra::{Vector2, Vector3};
use uhp_dyn::pantograph::{dynamics_terms_for, f_cn_observable, DynTerms};
use uhp_dyn::sea::{spring_torques, tensions, transmission_force};
use uhp_dyn::Sample;
use uhp_kin::{
    inclinometer_from_q, spring_elongation, x_tr_from_q, Dual, KinError, Model, Params, Real,
};

/// The drums' reference: offset + amplitude sin(2 pi t / period + phase).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct MotorProfile {
    pub amplitude: [f64; 2],
    pub period: [f64; 2],
    pub phase: [f64; 2],
    pub offset: [f64; 2],
    /// Further sinusoids added to each drum's reference, `[amplitude (rad),
    /// period (s), phase (rad)]`; amplitude 0 leaves one unused. With the
    /// main sinusoid they make a multisine, the excitation of parameter
    /// identification (docs/identification.md).
    pub multisine: [[[f64; 3]; MULTISINE_COMPONENTS]; 2],
}

/// Components of [`MotorProfile::multisine`] per drum.
pub const MULTISINE_COMPONENTS: usize = 6;

impl Default for MotorProfile {
    /// The paper's tests: sinusoids of 5 s period, here 90 deg apart.
    fn default() -> Self {
        Self {
            amplitude: [0.5, 0.5],
            period: [5.0, 5.0],
            phase: [0.0, PI / 2.0],
            offset: [0.0, 0.0],
            multisine: [[[0.0, 1.0, 0.0]; MULTISINE_COMPONENTS]; 2],
        }
    }
}

impl MotorProfile {
    /// Reference angle and rate of drum j at time t.
    pub fn reference(&self, j: usize, t: f64) -> (f64, f64) {
        self.reference_ramped(j, t, 0.0)
    }

    /// The reference with its stroke faded in over the first `ramp` seconds
    /// (a C1 smoothstep; 0 = no fade), so that the robot starts at rest.
    pub fn reference_ramped(&self, j: usize, t: f64, ramp: f64) -> (f64, f64) {
        let (e, de) = envelope(t, ramp);
        let mut comps =
            [[self.amplitude[j], self.period[j], self.phase[j]]; 1 + MULTISINE_COMPONENTS];
        comps[1..].copy_from_slice(&self.multisine[j]);
        let (mut q, mut qd) = (self.offset[j], 0.0);
        for [a, period, phase] in comps {
            if a == 0.0 {
                continue;
            }
            let w = 2.0 * PI / period;
            let (s, c) = libm::sincos(w * t + phase);
            q += a * e * s;
            qd += a * (e * w * c + de * s);
        }
        (q, qd)
    }
}

/// Smoothstep fade-in over `ramp` seconds and its rate; 1 without a ramp.
pub fn envelope(t: f64, ramp: f64) -> (f64, f64) {
    if !(ramp > 0.0) || t >= ramp {
        return (1.0, 0.0);
    }
    let x = (t / ramp).max(0.0);
    (x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x) / ramp)
}

/// The drums' position controller: tau_m = kp (q_ref - q_m) + kd (q_ref' - q_m').
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct ControllerConfig {
    pub enabled: bool,
    pub kp: [f64; 2],
    pub kd: [f64; 2],
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            kp: [60.0, 60.0],
            kd: [0.8, 0.8],
        }
    }
}

/// The patient: a spring-damper pull at the handle toward a moving target,
/// F_Cn = K (x_target - x_Cn) - D x_Cn', with smooth random variation.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct HumanConfig {
    pub enabled: bool,
    /// K (N/m).
    pub stiffness: f64,
    /// D (N s/m).
    pub damping: f64,
    /// Target amplitude about the equilibrium contact point, x, y, z (m).
    pub amplitude: [f64; 3],
    /// Target period (s).
    pub period: f64,
    /// Random variation of the target, relative to `amplitude`.
    pub variation: f64,
}

impl Default for HumanConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            stiffness: 600.0,
            damping: 15.0,
            amplitude: [0.06, 0.06, 0.01],
            period: 7.0,
            variation: 0.5,
        }
    }
}

/// Sensor models of docs/model.md Sec. 9.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct SensorConfig {
    /// Noise on (quantisation always applies).
    pub noise: bool,
    /// Encoder increments per drum revolution.
    pub encoder_counts: f64,
    /// Potentiometer quantum (m) and white noise rms (m).
    pub pot_quantum: f64,
    pub pot_noise: f64,
    /// Inclinometer quantum (rad) and white noise rms (rad).
    pub inclinometer_quantum: f64,
    pub inclinometer_noise: f64,
    /// Motor torque: relative rms (1 % of the value) and absolute rms (N m).
    pub torque_relative_noise: f64,
    pub torque_noise: f64,
    /// Force sensor noise rms per axis (N).
    pub force_noise: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            noise: true,
            encoder_counts: 16384.0,
            pot_quantum: 1e-6,
            pot_noise: 5e-5,
            inclinometer_quantum: 0.01 * PI / 180.0,
            inclinometer_noise: 0.05 * PI / 180.0,
            torque_relative_noise: 0.01,
            torque_noise: 0.01,
            force_noise: 0.2,
        }
    }
}

/// Everything the simulator is told.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct SimConfig {
    pub seed: u64,
    /// Sample period (s).
    pub sample_period: f64,
    /// Integration substeps per sample.
    pub substeps: u32,
    pub motors: MotorProfile,
    pub controller: ControllerConfig,
    pub human: HumanConfig,
    /// A force the patient adds at the handle (multisine, chirp, steps,
    /// band-limited random), on top of the pull if that is enabled.
    pub patient_force: PatientForce,
    pub sensors: SensorConfig,
    /// Hold the pantograph at `initial_q` (the paper's test 2).
    pub lock_pantograph: bool,
    pub initial_q: [f64; 2],
    pub initial_qd: [f64; 2],
    pub initial_q_m: [f64; 2],
    pub initial_qd_m: [f64; 2],
    /// A constant torque added to each drum (N m), e.g. a disturbance.
    pub extra_torque: [f64; 2],
    /// Seconds over which the drums' strokes and the patient's pull fade in
    /// from rest (0 = they start at full size, a step at t = 0).
    pub start_ramp: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            sample_period: 1e-3,
            substeps: 10,
            motors: MotorProfile::default(),
            controller: ControllerConfig::default(),
            human: HumanConfig::default(),
            patient_force: PatientForce::default(),
            sensors: SensorConfig::default(),
            lock_pantograph: false,
            initial_q: [0.0; 2],
            initial_qd: [0.0; 2],
            initial_q_m: [0.0; 2],
            initial_qd_m: [0.0; 2],
            extra_torque: [0.0; 2],
            start_ramp: 0.0,
        }
    }
}

/// Why a simulator could not be built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SimError {
    /// A setting is not finite or out of its range.
    Config(&'static str),
    /// The initial pose is outside the workspace.
    Kinematics(KinError),
}

impl core::fmt::Display for SimError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SimError::Config(n) => write!(f, "simulator setting `{n}` is invalid"),
            SimError::Kinematics(e) => write!(f, "initial pose: {e}"),
        }
    }
}

impl core::error::Error for SimError {}

/// The true state at a sample instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Truth {
    pub t: f64,
    pub q_m: [f64; 2],
    pub qd_m: [f64; 2],
    pub qdd_m: [f64; 2],
    /// Drum reference of the controller.
    pub q_m_ref: [f64; 2],
    pub tau_m: [f64; 2],
    pub q: [f64; 2],
    pub qd: [f64; 2],
    pub qdd: [f64; 2],
    pub x_tr: [f64; 3],
    pub x_cn: [f64; 3],
    pub x_cn_dot: [f64; 3],
    pub elongation: [f64; 4],
    pub tension: [f64; 4],
    pub slack: [bool; 4],
    pub f_tr: [f64; 3],
    pub tau_s: [f64; 2],
    /// The patient's force at P_Cn (N).
    pub f_cn: [f64; 3],
    /// Its observable part, J_Cn (J_Cn^T J_Cn)^-1 J_Cn^T F_Cn.
    pub f_cn_observable: [f64; 3],
    /// tau_c = J_Cn^T F_Cn.
    pub tau_c: [f64; 2],
    /// The end stop near the workspace edge was engaged during the sample.
    pub end_stop: bool,
}

/// One sample period of the simulated robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimStep {
    /// What the sensors report, SI units, every channel present.
    pub sample: Sample,
    pub truth: Truth,
}

/// One implicit step of a drum's velocity under Eq. 11 with the net torque
/// `torque` = tau_m - tau_S: solves I (w - w0) = h (torque - B w - F_c tanh(beta w)).
///
/// The residual is strictly increasing in w and the root lies between the
/// solutions with tanh = -1 and +1, so a safeguarded Newton always converges.
pub fn drum_velocity_step(p: &Params, j: usize, w0: f64, torque: f64, h: f64) -> f64 {
    let (i, b, fc, beta) = (p.i_m[j], p.b_m[j], p.f_c[j], p.beta[j]);
    let g = |w: f64| i * (w - w0) - h * (torque - b * w - fc * libm::tanh(beta * w));
    let mut lo = (i * w0 + h * (torque - fc)) / (i + h * b);
    let mut hi = (i * w0 + h * (torque + fc)) / (i + h * b);
    let mut w = w0.clamp(lo, hi);
    for _ in 0..100 {
        let r = g(w);
        if r == 0.0 {
            break;
        }
        if r > 0.0 {
            hi = w;
        } else {
            lo = w;
        }
        let t = libm::tanh(beta * w);
        let dg = i + h * b + h * fc * beta * (1.0 - t * t);
        let mut next = w - r / dg;
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - w).abs() <= 1e-15 * (1.0 + w.abs()) {
            w = next;
            break;
        }
        w = next;
    }
    w
}

/// One classical RK4 step of (q, q') under `accel(t, q, q')`.
pub fn rk4_step(
    q: &Vector2<f64>,
    qd: &Vector2<f64>,
    t: f64,
    h: f64,
    mut accel: impl FnMut(f64, &Vector2<f64>, &Vector2<f64>) -> Result<Vector2<f64>, KinError>,
) -> Result<(Vector2<f64>, Vector2<f64>), KinError> {
    let a1 = accel(t, q, qd)?;
    let (q2, v2) = (q + qd * (h / 2.0), qd + a1 * (h / 2.0));
    let a2 = accel(t + h / 2.0, &q2, &v2)?;
    let (q3, v3) = (q + v2 * (h / 2.0), qd + a2 * (h / 2.0));
    let a3 = accel(t + h / 2.0, &q3, &v3)?;
    let (q4, v4) = (q + v3 * h, qd + a3 * h);
    let a4 = accel(t + h, &q4, &v4)?;
    Ok((
        q + (qd + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0),
        qd + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0),
    ))
}

/// Number of random sinusoids in each axis of the patient's target.
const HUMAN_MODES: usize = 3;

/// The simulated robot.
#[derive(Clone, Debug)]
pub struct Simulator {
    model: Model,
    config: SimConfig,
    rng: Rng,
    t: f64,
    q_m: Vector2<f64>,
    qd_m: Vector2<f64>,
    q: Vector2<f64>,
    qd: Vector2<f64>,
    /// Random modes of the patient's target: (frequency Hz, phase, weight) per axis.
    human_modes: [[(f64, f64, f64); HUMAN_MODES]; 3],
    patient_force: PatientForceSignal,
    /// The dynamics at the last sample, reported again should a pose ever fail.
    last_terms: DynTerms,
}

/// Tilt margin of the end stop below the workspace edge (rad) and its gains.
const END_STOP_MARGIN: f64 = 0.5 * PI / 180.0;
const END_STOP_STIFFNESS: f64 = 2000.0;
const END_STOP_DAMPING: f64 = 20.0;

fn quantise(x: f64, quantum: f64) -> f64 {
    libm::round(x / quantum) * quantum
}

impl Simulator {
    /// The robot `true_model` with the settings `config` (checked here; the
    /// parameters were checked when the model was built).
    pub fn new(true_model: Model, config: SimConfig) -> Result<Self, SimError> {
        let c = &config;
        if !(c.sample_period.is_finite() && c.sample_period > 0.0) {
            return Err(SimError::Config("sample_period"));
        }
        if c.substeps == 0 || c.substeps > 1000 {
            return Err(SimError::Config("substeps"));
        }
        for j in 0..2 {
            if !(c.motors.period[j].is_finite() && c.motors.period[j] > 0.0) {
                return Err(SimError::Config("motors.period"));
            }
            for [a, period, phase] in c.motors.multisine[j] {
                if !(a.is_finite() && phase.is_finite() && period.is_finite() && period > 0.0) {
                    return Err(SimError::Config(
                        "motors.multisine: amplitude and phase finite, period positive",
                    ));
                }
            }
        }
        if !(c.human.period.is_finite() && c.human.period > 0.0) {
            return Err(SimError::Config("human.period"));
        }
        c.patient_force.validate().map_err(SimError::Config)?;
        let sn = &c.sensors;
        let quanta = [sn.encoder_counts, sn.pot_quantum, sn.inclinometer_quantum];
        if !quanta.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(SimError::Config(
                "sensors: counts and quanta must be finite and positive",
            ));
        }
        let noises = [
            sn.pot_noise,
            sn.inclinometer_noise,
            sn.torque_relative_noise,
            sn.torque_noise,
            sn.force_noise,
        ];
        if !noises.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(SimError::Config(
                "sensors: noise levels must be finite and >= 0",
            ));
        }
        let gains = c.controller.kp.iter().chain(&c.controller.kd);
        if !gains.into_iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(SimError::Config("controller gains must be finite and >= 0"));
        }
        let refs = c
            .motors
            .amplitude
            .iter()
            .chain(&c.motors.phase)
            .chain(&c.motors.offset);
        if !refs.into_iter().all(|v| v.is_finite()) {
            return Err(SimError::Config(
                "motors: amplitude, phase and offset must be finite",
            ));
        }
        if !(c.start_ramp.is_finite() && c.start_ramp >= 0.0) {
            return Err(SimError::Config("start_ramp"));
        }
        let scalars = [c.human.stiffness, c.human.damping, c.human.variation];
        let all = c
            .initial_q
            .iter()
            .chain(&c.initial_qd)
            .chain(&c.initial_q_m)
            .chain(&c.initial_qd_m)
            .chain(&c.extra_torque)
            .chain(&c.human.amplitude)
            .chain(&scalars);
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err(SimError::Config("initial state or human model not finite"));
        }
        let last_terms =
            dynamics_terms_for(&true_model, &Vector2::from(c.initial_q), &Vector2::zeros())
                .map_err(SimError::Kinematics)?;
        let mut rng = Rng::new(c.seed);
        let human_modes = core::array::from_fn(|_| {
            core::array::from_fn(|_| {
                (
                    0.05 + 0.5 * rng.uniform(),
                    2.0 * PI * rng.uniform(),
                    rng.normal(),
                )
            })
        });
        Ok(Self {
            model: true_model,
            config,
            rng,
            t: 0.0,
            q_m: Vector2::from(c.initial_q_m),
            qd_m: Vector2::from(c.initial_qd_m),
            q: Vector2::from(c.initial_q),
            qd: if c.lock_pantograph {
                Vector2::zeros()
            } else {
                Vector2::from(c.initial_qd)
            },
            human_modes,
            patient_force: PatientForceSignal::new(c.patient_force),
            last_terms,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn params(&self) -> &Params {
        self.model.params()
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    pub fn time(&self) -> f64 {
        self.t
    }

    /// The patient's target point at time t.
    fn human_target(&self, t: f64) -> Vector3<f64> {
        let h = &self.config.human;
        let w = 2.0 * PI / h.period;
        let base = [
            libm::sin(w * t),
            libm::sin(w * t + PI / 2.0),
            libm::sin(2.0 * w * t),
        ];
        let x_eq = [
            0.0,
            0.0,
            self.model.l3
                + self.model.l10
                + self.model.l8 * (self.model.l4 - self.model.l10) / self.model.l6,
        ];
        Vector3::from_fn(|i, _| {
            let mut v = base[i];
            for (f, ph, wt) in self.human_modes[i] {
                v += h.variation * wt * libm::sin(2.0 * PI * f * t + ph) / HUMAN_MODES as f64;
            }
            x_eq[i] + h.amplitude[i] * v
        })
    }

    /// The patient's force on the handle for the contact point state: the
    /// pull toward the target (if enabled) plus the added force model.
    fn human_force(&self, t: f64, terms: &DynTerms) -> Vector3<f64> {
        let h = &self.config.human;
        let mut f = self.patient_force.force(t);
        if h.enabled {
            f += (self.human_target(t) - terms.x_cn) * h.stiffness - terms.x_cn_dot * h.damping;
        }
        f * envelope(t, self.config.start_ramp).0
    }

    /// Cable state for x_Tr and the drum angles.
    fn cables(
        &self,
        x_tr: &Vector3<f64>,
        q_m: &Vector2<f64>,
    ) -> ([f64; 4], [f64; 4], [bool; 4], Vector3<f64>) {
        let d = spring_elongation(&self.model, x_tr, q_m);
        let (t, slack) = tensions(&self.model, &d);
        (d, t, slack, transmission_force(&self.model, x_tr, &t))
    }

    /// The end stop's generalized force near the workspace edge.
    fn end_stop(&self, q: &Vector2<f64>, qd: &Vector2<f64>) -> Vector2<f64> {
        let a = Dual::<f64, 2>::var(q[0], 0);
        let b = Dual::<f64, 2>::var(q[1], 1);
        let c = a.cos() * b.cos();
        let s = (Dual::cst(1.0) - c * c).sqrt();
        let tilt = s.atan2(c);
        let limit = self.model.max_tilt() - END_STOP_MARGIN;
        if tilt.re <= limit || !(s.re > 0.0) {
            return Vector2::zeros();
        }
        let grad = Vector2::new(tilt.eps[0], tilt.eps[1]);
        let rate = grad.dot(qd);
        -grad * (END_STOP_STIFFNESS * (tilt.re - limit) + END_STOP_DAMPING * rate.max(0.0))
    }

    fn acceleration(
        &self,
        t: f64,
        q: &Vector2<f64>,
        qd: &Vector2<f64>,
        q_m: &Vector2<f64>,
    ) -> Result<(Vector2<f64>, DynTerms, Vector3<f64>), KinError> {
        let terms = dynamics_terms_for(&self.model, q, qd)?;
        let (.., f_tr) = self.cables(&terms.x_tr, q_m);
        let f_cn = self.human_force(t, &terms);
        let stop = self.end_stop(q, qd);
        let rhs = terms.j_tr.transpose() * f_tr + terms.j_cn.transpose() * f_cn + stop
            - terms.c
            - terms.g;
        let qdd = uhp_dyn::pantograph::solve2(&terms.m, &rhs).ok_or(KinError::OutOfWorkspace)?;
        Ok((qdd, terms, f_cn))
    }

    fn substep(&mut self, h: f64) -> bool {
        let p = self.model;
        let cfg = self.config;
        let x_tr = x_tr_from_q(&p, &self.q);
        let (_, tension, _, _) = self.cables(&x_tr, &self.q_m);
        let tau_s = spring_torques(&p, &tension);
        let tau_m = self.drum_torque(self.t);
        for j in 0..2 {
            self.qd_m[j] = drum_velocity_step(&p, j, self.qd_m[j], tau_m[j] - tau_s[j], h);
            self.q_m[j] += h * self.qd_m[j];
        }
        if cfg.lock_pantograph {
            return false;
        }
        let q_m = self.q_m;
        let engaged = self.end_stop(&self.q, &self.qd) != Vector2::zeros();
        match rk4_step(&self.q, &self.qd, self.t, h, |t, q, qd| {
            self.acceleration(t, q, qd, &q_m).map(|r| r.0)
        }) {
            // Keep the invariant that self.q is inside the workspace.
            Ok((q, qd)) if dynamics_terms_for(&p, &q, &qd).is_ok() => {
                self.q = q;
                self.qd = qd;
            }
            // Beyond what the end stop holds: the mechanism rests at the stop.
            _ => self.qd = Vector2::zeros(),
        }
        engaged
    }

    /// The controller's torque on each drum at time t.
    fn drum_torque(&self, t: f64) -> Vector2<f64> {
        let c = &self.config;
        Vector2::from_fn(|j, _| {
            let (r, rd) = c.motors.reference_ramped(j, t, c.start_ramp);
            let pd = if c.controller.enabled {
                c.controller.kp[j] * (r - self.q_m[j]) + c.controller.kd[j] * (rd - self.qd_m[j])
            } else {
                0.0
            };
            pd + c.extra_torque[j]
        })
    }

    /// Advance one sample period and report the sensors and the truth.
    pub fn step(&mut self) -> SimStep {
        let cfg = self.config;
        let n = cfg.substeps;
        let h = cfg.sample_period / n as f64;
        let qd_m0 = self.qd_m;
        let mut end_stop = false;
        for k in 0..n {
            end_stop |= self.substep(h);
            // Recompute time from the sample count to keep it exact.
            self.t += h;
            if k + 1 == n {
                self.t = libm::round(self.t / cfg.sample_period) * cfg.sample_period;
            }
        }
        self.measure(qd_m0, end_stop)
    }

    fn measure(&mut self, qd_m0: Vector2<f64>, end_stop: bool) -> SimStep {
        let p = self.model;
        let cfg = self.config;
        let t = self.t;
        let (qdd, terms, f_cn) = match self.acceleration(t, &self.q, &self.qd, &self.q_m) {
            Ok(r) => {
                self.last_terms = r.1;
                r
            }
            // Unreachable while self.q stays inside the workspace (substep
            // keeps that invariant); the initial pose was checked in new().
            Err(_) => (Vector2::zeros(), self.last_terms, Vector3::zeros()),
        };
        let qdd = if cfg.lock_pantograph {
            Vector2::zeros()
        } else {
            qdd
        };
        let (d, tension, slack, f_tr) = self.cables(&terms.x_tr, &self.q_m);
        let tau_s = spring_torques(&p, &tension);
        let tau_m = self.drum_torque(t);
        let refs = [
            cfg.motors.reference_ramped(0, t, cfg.start_ramp).0,
            cfg.motors.reference_ramped(1, t, cfg.start_ramp).0,
        ];
        let truth = Truth {
            t,
            q_m: self.q_m.into(),
            qd_m: self.qd_m.into(),
            qdd_m: ((self.qd_m - qd_m0) / cfg.sample_period).into(),
            q_m_ref: refs,
            tau_m: tau_m.into(),
            q: self.q.into(),
            qd: self.qd.into(),
            qdd: qdd.into(),
            x_tr: terms.x_tr.into(),
            x_cn: terms.x_cn.into(),
            x_cn_dot: terms.x_cn_dot.into(),
            elongation: d,
            tension,
            slack,
            f_tr: f_tr.into(),
            tau_s: tau_s.into(),
            f_cn: f_cn.into(),
            // NaN, not a made-up zero, if the projection fails (only beyond the edge).
            f_cn_observable: f_cn_observable(&terms.j_cn, &f_cn)
                .unwrap_or(Vector3::repeat(f64::NAN))
                .into(),
            tau_c: (terms.j_cn.transpose() * f_cn).into(),
            end_stop,
        };
        let sample = self.sensors(&truth);
        SimStep { sample, truth }
    }

    /// The sensor models (docs/model.md Sec. 9) applied to the truth.
    fn sensors(&mut self, tr: &Truth) -> Sample {
        let s = self.config.sensors;
        let rng = &mut self.rng;
        let mut noise = |sigma: f64| if s.noise { sigma * rng.normal() } else { 0.0 };
        let enc = 2.0 * PI / s.encoder_counts;
        let q_m = tr.q_m.map(|v| quantise(v, enc));
        let d_ab = [tr.elongation[0], tr.elongation[1]]
            .map(|v| quantise(v + noise(s.pot_noise), s.pot_quantum));
        let incl = inclinometer_from_q(&Vector2::from(tr.q));
        let inclinometer = [incl[0], incl[1]]
            .map(|v| quantise(v + noise(s.inclinometer_noise), s.inclinometer_quantum));
        let tau_m = tr
            .tau_m
            .map(|v| v * (1.0 + noise(s.torque_relative_noise)) + noise(s.torque_noise));
        let f_cn = tr.f_cn.map(|v| v + noise(s.force_noise));
        Sample {
            t: tr.t,
            q_m,
            d_ab,
            inclinometer: Some(inclinometer),
            tau_m: Some(tau_m),
            f_cn: Some(f_cn),
        }
    }
}

#[cfg(test)]
mod multisine_tests {
    use super::*;

    /// The multisine adds its components to the main sinusoid, and the rate
    /// it reports is the derivative of the angle (ramp included).
    #[test]
    fn multisine_reference_and_its_rate() {
        let mut m = MotorProfile::default();
        let plain = m.reference_ramped(0, 0.7, 1.0);
        m.multisine[0][0] = [0.05, 0.3, 0.4];
        m.multisine[0][3] = [0.01, 0.137, 1.0];
        let (q, _) = m.reference_ramped(0, 0.7, 1.0);
        let (e, _) = envelope(0.7, 1.0);
        let extra = 0.05 * libm::sin(2.0 * PI * 0.7 / 0.3 + 0.4)
            + 0.01 * libm::sin(2.0 * PI * 0.7 / 0.137 + 1.0);
        assert!((q - plain.0 - e * extra).abs() < 1e-15);
        for t in [0.3, 0.7, 1.4, 3.3] {
            let h = 1e-6;
            let fd = (m.reference_ramped(0, t + h, 1.0).0 - m.reference_ramped(0, t - h, 1.0).0)
                / (2.0 * h);
            let (_, qd) = m.reference_ramped(0, t, 1.0);
            assert!(
                (fd - qd).abs() < 1e-6 * (1.0 + qd.abs()),
                "t {t}: {fd} vs {qd}"
            );
        }
        // Drum 2 is untouched, and a zero-period component is refused.
        assert_eq!(
            m.reference(1, 0.7),
            MotorProfile::default().reference(1, 0.7)
        );
        let mut c = SimConfig::default();
        c.motors.multisine[1][2] = [0.1, 0.0, 0.0];
        assert_eq!(
            Simulator::new(Model::default(), c).err(),
            Some(SimError::Config(
                "motors.multisine: amplitude and phase finite, period positive"
            ))
        );
    }
}
