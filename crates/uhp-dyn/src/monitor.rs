//! Sensor liveness: a channel stuck at one value (a frozen ADC, a drive that
//! repeats its last position, an inclinometer that stopped updating).
//!
//! Quantised sensors legitimately repeat a reading while the robot is still,
//! so a repeat alone proves nothing. A channel is stuck when its reading has
//! stayed bit-identical for `samples` samples while an independent prediction
//! of the same reading, from the other sensors, has moved by more than the
//! channel's `travel` since the reading last changed:
//! - drum angle q_mj: from the inclinometer pose and potentiometer j,
//!   q_mj = (d_j - l_j(x_Tr) + l1) / r_mj (spring elongation, docs/model.md Sec. 3);
//! - potentiometer d_j: from the inclinometer pose and encoder j (the same
//!   relation), or without an inclinometer the motor-torque prediction;
//! - inclinometer: the pose from the SEA kinematics (encoders + pots).
//!
//! The flag clears as soon as the reading changes. Fixed size, no allocation.
use crate::types::Sample;
use nalgebra::{Vector2, Vector3};
use uhp_kin::{spring_elongation, Params};
#[cfg(test)]
use {
    crate::types::InclinometerKind,
    uhp_kin::{inclinometer_from_q, x_tr_from_q},
};

/// Thresholds of the stuck-sensor test (`EstimatorConfig::stuck`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct StuckConfig {
    /// Repeats of a bit-identical reading before it can be stuck; 0 turns the
    /// test off.
    pub samples: u32,
    /// Movement of the predicted drum angle that a live encoder would have
    /// seen (rad); default 26 encoder counts.
    pub q_m_travel: f64,
    /// Movement of the predicted potentiometer elongation (m).
    pub d_ab_travel: f64,
    /// Movement of the predicted inclinometer angles (rad), default 17 quanta
    /// of 0.01 deg.
    pub inclinometer_travel: f64,
}

impl Default for StuckConfig {
    fn default() -> Self {
        Self {
            samples: 20,
            q_m_travel: 0.01,
            d_ab_travel: 1e-3,
            inclinometer_travel: 3e-3,
        }
    }
}

impl StuckConfig {
    /// The name of the first setting that is not finite and positive.
    pub fn invalid(&self) -> Option<&'static str> {
        [
            ("stuck.q_m_travel", self.q_m_travel),
            ("stuck.d_ab_travel", self.d_ab_travel),
            ("stuck.inclinometer_travel", self.inclinometer_travel),
        ]
        .into_iter()
        .find(|(_, v)| !(v.is_finite() && *v > 0.0))
        .map(|(n, _)| n)
    }
}

/// Time constant of the low-pass on each residual (s): averages the other
/// sensors' noise out of the travel.
const SMOOTHING_S: f64 = 0.02;

/// Which prediction a channel is compared with (a change re-anchors it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Source {
    None,
    Kinematic,
    Torque,
}

/// One channel's freeze test.
#[derive(Clone, Copy, Debug)]
struct Freeze {
    last: f64,
    held: u32,
    source: Source,
    /// Prediction minus reading, low-passed.
    residual: f64,
    /// `residual` when the reading last changed.
    anchor: f64,
    /// Found stuck: stays so until the reading changes (the prediction may
    /// pass the frozen value again).
    stuck: bool,
    /// Samples since the low-pass (re)started: no anchor holds before it
    /// has settled (its start value carries one sample's full noise).
    settled: u32,
}

impl Freeze {
    const NEW: Freeze = Freeze {
        last: f64::NAN,
        held: 0,
        source: Source::None,
        residual: f64::NAN,
        anchor: f64::NAN,
        stuck: false,
        settled: 0,
    };

    fn step(
        &mut self,
        reading: f64,
        prediction: f64,
        source: Source,
        w: f64,
        c: (u32, f64),
    ) -> bool {
        // The residual, not the prediction, is smoothed: while the reading is
        // alive both move together, so the low-pass adds no lag after fast
        // motion; once the reading freezes, the residual moves with the
        // prediction.
        let residual = prediction - reading;
        let source = if residual.is_finite() {
            source
        } else {
            Source::None
        };
        if source != self.source {
            self.source = source;
            self.residual = residual;
            self.anchor = f64::NAN;
            self.settled = 0;
        } else if source != Source::None {
            self.residual += (residual - self.residual) * w;
            self.settled = self.settled.saturating_add(1);
        }
        // Three time constants.
        let settling = (self.settled as f64) * w < 3.0;
        if !reading.is_finite() || reading.to_bits() != self.last.to_bits() {
            // A jump of the reading (e.g. the end of a freeze) restarts the
            // smoothing rather than leaving it to drift through a later hold;
            // well above the other sensors' noise, which must not restart it.
            if libm::fabs(residual - self.residual) > 4.0 * c.1 {
                self.residual = residual;
                self.settled = 0;
            }
            self.last = reading;
            self.held = 0;
            self.anchor = self.residual;
            self.stuck = false;
            return false;
        }
        self.held = self.held.saturating_add(1);
        if !self.anchor.is_finite() || settling {
            self.anchor = self.residual;
        }
        self.stuck |= self.held >= c.0 && libm::fabs(self.residual - self.anchor) > c.1;
        self.stuck
    }
}

/// The other sensors' predictions of the monitored readings.
pub(crate) struct Predictions {
    /// l_j(x_Tr) - l1 (j = A, B) at the inclinometer pose: spring j's
    /// elongation is this plus r_mj q_mj.
    pub cable: Option<[f64; 2]>,
    /// The inclinometer's reading at the SEA pose (NaN without one).
    pub inclinometer: Vector2<f64>,
    /// The motor-torque prediction of (dA, dB), NaN without torques.
    pub d_from_torque: [f64; 2],
}

/// l_j(x_Tr) - l1 for j = A, B: spring j's elongation at q_mj = 0
/// (docs/model.md Sec. 3), to which the drum adds r_mj q_mj.
pub(crate) fn cable_offsets(p: &Params, x_tr: &Vector3<f64>) -> [f64; 2] {
    let d = spring_elongation(p, x_tr, &Vector2::zeros());
    [d[0], d[1]]
}

/// The stuck-sensor test of every monitored channel: drum angles 1, 2,
/// potentiometers A, B, inclinometer (roll, pitch or alpha, beta).
#[derive(Clone, Copy, Debug)]
pub struct Monitor {
    channels: [Freeze; 6],
    stuck: u8,
}

impl Default for Monitor {
    fn default() -> Self {
        Self::new()
    }
}

impl Monitor {
    /// Bits of [`Monitor::stuck`].
    pub const Q_M: [u8; 2] = [1 << 0, 1 << 1];
    pub const D_AB: [u8; 2] = [1 << 2, 1 << 3];
    pub const INCLINOMETER: u8 = 0b11 << 4;

    pub const fn new() -> Self {
        Self {
            channels: [Freeze::NEW; 6],
            stuck: 0,
        }
    }

    pub fn reset(&mut self) {
        *self = Self::new();
    }

    /// The channels found stuck at the last step (bits above).
    pub fn stuck(&self) -> u8 {
        self.stuck
    }

    /// Test one sample from the poses themselves (the reference of the
    /// trigonometry-free predictions the estimator passes to
    /// [`Monitor::step_predicted`]). `q_sea`, `q_inc`: the pose from the SEA
    /// kinematics and from the inclinometer, if any; `d_from_torque`: the
    /// motor-torque prediction of (dA, dB), NaN without torques.
    #[cfg(test)]
    #[allow(clippy::too_many_arguments)]
    fn step(
        &mut self,
        cfg: &StuckConfig,
        p: &Params,
        kind: InclinometerKind,
        s: &Sample,
        q_sea: Option<Vector2<f64>>,
        q_inc: Option<Vector2<f64>>,
        d_from_torque: [f64; 2],
        dt: f64,
    ) -> bool {
        let predicted = Predictions {
            cable: q_inc.map(|q| cable_offsets(p, &x_tr_from_q(p, &q))),
            inclinometer: match (q_sea, kind) {
                (Some(q), InclinometerKind::RollPitch) => inclinometer_from_q(&q),
                (Some(q), InclinometerKind::AlphaBeta) => q,
                (None, _) => Vector2::repeat(f64::NAN),
            },
            d_from_torque,
        };
        self.step_predicted(cfg, p, s, &predicted, dt)
    }

    /// Test one sample against the other sensors' predictions, made by the
    /// caller (the estimator has them without trigonometry of q). True if
    /// any channel is stuck.
    pub(crate) fn step_predicted(
        &mut self,
        cfg: &StuckConfig,
        p: &Params,
        s: &Sample,
        predicted: &Predictions,
        dt: f64,
    ) -> bool {
        self.stuck = 0;
        if cfg.samples == 0 {
            return false;
        }
        let w = (dt / SMOOTHING_S).clamp(0.0, 1.0);
        let (cable, d_from_torque) = (predicted.cable, predicted.d_from_torque);
        for j in 0..2 {
            let (q_pred, d_pred, d_src) = match cable {
                Some(c) => (
                    (s.d_ab[j] - c[j]) / p.r_m[j],
                    c[j] + p.r_m[j] * s.q_m[j],
                    Source::Kinematic,
                ),
                None => (f64::NAN, d_from_torque[j], Source::Torque),
            };
            let q = (cfg.samples, cfg.q_m_travel);
            if self.channels[j].step(s.q_m[j], q_pred, Source::Kinematic, w, q) {
                self.stuck |= Self::Q_M[j];
            }
            let d = (cfg.samples, cfg.d_ab_travel);
            if self.channels[2 + j].step(s.d_ab[j], d_pred, d_src, w, d) {
                self.stuck |= Self::D_AB[j];
            }
        }
        let reading = s.inclinometer.unwrap_or([f64::NAN; 2]);
        let predicted = predicted.inclinometer;
        // Both angles frozen together is the failure (one message); a single
        // angle can legitimately sit still while the other moves.
        let c = (cfg.samples, cfg.inclinometer_travel);
        let a = self.channels[4].step(reading[0], predicted[0], Source::Kinematic, w, c);
        let b = self.channels[5].step(reading[1], predicted[1], Source::Kinematic, w, c);
        let both_held =
            self.channels[4].held >= cfg.samples && self.channels[5].held >= cfg.samples;
        if (a || b) && both_held {
            self.stuck |= Self::INCLINOMETER;
        }
        self.stuck != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeat_is_stuck_only_once_the_prediction_moved() {
        let mut f = Freeze::NEW;
        let c = (5, 0.5);
        // Still robot: the reading repeats, the prediction only jitters.
        for k in 0..100 {
            let jitter = if k % 2 == 0 { 0.25 } else { -0.25 };
            assert!(!f.step(1.0, jitter, Source::Kinematic, 1.0, c));
        }
        // The prediction moves away: stuck once it has moved more than 0.5.
        let mut first = None;
        for k in 0..20 {
            let moved = 0.25 + 0.125 * k as f64;
            if f.step(1.0, moved, Source::Kinematic, 1.0, c) && first.is_none() {
                first = Some(k);
            }
        }
        assert_eq!(first, Some(5));
        // Latched while frozen, even when the prediction comes back.
        assert!(f.step(1.0, 0.25, Source::Kinematic, 1.0, c));
        // The reading changes: clear at once.
        assert!(!f.step(1.5, 2.0, Source::Kinematic, 1.0, c));
        // A change of prediction source re-anchors instead of jumping.
        for _ in 0..10 {
            assert!(!f.step(1.5, 50.0, Source::Torque, 1.0, c));
        }
        // NaN readings are never "held".
        for _ in 0..10 {
            assert!(!f.step(f64::NAN, 99.0 + f.held as f64, Source::Torque, 1.0, c));
        }
    }

    #[test]
    fn zero_samples_turns_it_off() {
        let mut m = Monitor::new();
        let cfg = StuckConfig {
            samples: 0,
            ..StuckConfig::default()
        };
        let s = Sample::new(0.0, [0.0; 2], [0.0; 2]);
        for _ in 0..100 {
            assert!(!m.step(
                &cfg,
                &Params::default(),
                InclinometerKind::RollPitch,
                &s,
                None,
                None,
                [0.0; 2],
                1e-3
            ));
        }
    }
}
