//! The estimator's input sample, its output estimate and the status flags.
//!
//! `Estimate` is `#[repr(C)]` and all-f64 (plus flags) so that the daemon can
//! publish it zero-copy and Python can map it with a `ctypes.Structure`; its
//! field table `Estimate::FIELDS` ([`crate::record`]) is the one description
//! of that layout.

/// One sensor sample, as a controller sees it every millisecond.
///
/// Optional channels are `None`, or `Some` holding NaN for a channel that is
/// present but invalid: both degrade the estimate and set a flag, neither
/// poisons the state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time (s), strictly increasing.
    pub t: f64,
    /// Drum angles q_m1, q_m2 (rad).
    pub q_m: [f64; 2],
    /// Potentiometer elongations dA, dB of the upper springs (m).
    pub d_ab: [f64; 2],
    /// Inclinometer (roll, pitch) of the actuated bar (rad), docs/model.md Sec. 4.
    pub inclinometer: Option<[f64; 2]>,
    /// Motor torques at the drum shaft tau_m1, tau_m2 (N m).
    pub tau_m: Option<[f64; 2]>,
    /// Measured contact force F_Cn (N), validation only.
    pub f_cn: Option<[f64; 3]>,
}

impl Sample {
    /// A sample with only the always-present channels.
    pub fn new(t: f64, q_m: [f64; 2], d_ab: [f64; 2]) -> Self {
        Self {
            t,
            q_m,
            d_ab,
            inclinometer: None,
            tau_m: None,
            f_cn: None,
        }
    }
}

/// How the inclinometer reports the bar's orientation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum InclinometerKind {
    /// A gravity inclinometer: roll, pitch (docs/model.md Sec. 4), converted exactly.
    RollPitch,
    /// A sensor that reports (alpha, beta) directly.
    AlphaBeta,
}

/// Status flags of an [`Estimate`], a bit set.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[repr(transparent)]
pub struct Flags(pub u32);

/// Declares the single-bit flags as `Flags` constants and, from the same
/// list, [`FLAG_NAMES`].
macro_rules! flag_bits {
    ($( $(#[$doc:meta])* $name:ident = $bit:expr ),* $(,)?) => {
        impl Flags {
            $( $(#[$doc])* pub const $name: Flags = Flags(1 << $bit); )*
        }
        /// Every single-bit flag with its name, lowest bit first (the names
        /// the Python package and the docs use).
        pub const FLAG_NAMES: [(&str, u32); [$(stringify!($name)),*].len()] =
            [$((stringify!($name), 1 << $bit)),*];
    };
}

flag_bits! {
    /// At least one cable is slack (its tension would be <= 0).
    SLACK = 0,
    /// The bar is within `near_singular_margin` of the workspace edge.
    NEAR_SINGULAR = 1,
    /// The measured pose is at or beyond the workspace edge, or SEA forward
    /// kinematics has no solution. Before the filter has a pose the outputs
    /// are NaN; once it runs it predicts, and the outputs are finite but rest
    /// on the prediction (PREDICTED_ONLY is set too).
    OUT_OF_WORKSPACE = 2,
    /// A channel was absent or NaN in this sample.
    MISSING_INPUT = 3,
    /// A channel was older than the stale limit (set by the caller that
    /// assembles samples, e.g. the daemon).
    STALE_INPUT = 4,
    /// The potentiometers disagree with the motor-torque prediction (docs/model.md
    /// Sec. 5, the test-2 virtual sensor) or with the inclinometer beyond the threshold.
    SENSOR_DISAGREEMENT = 5,
    /// No pose measurement this sample: the filter only predicted.
    PREDICTED_ONLY = 6,
    /// Time did not increase, or jumped: the filter was reset or held.
    TIME_JUMP = 7,
    /// The filter is still converging after a (re)start.
    WARMING_UP = 8,
    /// A sensor value was outside its physical range and was rejected.
    OUT_OF_RANGE = 9,
    /// The dynamic outputs (tau_c, F_Cn) could not be computed.
    DYNAMICS_INVALID = 10,
    /// Set by the daemon: the cycle is missing frames or closed by timeout.
    INCOMPLETE_CYCLE = 11,
    /// A sensor reading stayed bit-identical while the other sensors say it
    /// should have moved (see `monitor`; which one: `Estimator::stuck_channels`).
    SENSOR_STUCK = 12,
    /// The potentiometers and the motor torque disagree on the springs'
    /// elongation for longer than noise explains: the robot no longer matches
    /// its parameters (`uhp_dyn::drift`). The estimate is still published,
    /// its `f_cn_sigma` widened by the force error the disagreement implies;
    /// run uhp-ident.
    PARAMS_MISMATCH = 13,
    /// Spring A is slack (bit 16 + i for spring i = A..D, see [`Flags::slack`]).
    SLACK_A = 16,
    /// Spring B is slack.
    SLACK_B = 17,
    /// Spring C is slack.
    SLACK_C = 18,
    /// Spring D is slack.
    SLACK_D = 19,
}

impl Flags {
    pub const fn empty() -> Self {
        Flags(0)
    }
    pub const fn contains(self, o: Flags) -> bool {
        self.0 & o.0 == o.0
    }
    pub const fn intersects(self, o: Flags) -> bool {
        self.0 & o.0 != 0
    }
    pub fn insert(&mut self, o: Flags) {
        self.0 |= o.0;
    }
    pub fn set(&mut self, o: Flags, on: bool) {
        if on {
            self.0 |= o.0
        } else {
            self.0 &= !o.0
        }
    }
    /// The slack flag of spring i (0..4 = A..D).
    pub const fn slack(i: usize) -> Flags {
        Flags(1 << (16 + i))
    }
    /// The flags that make an estimate untrustworthy for control.
    pub const UNTRUSTED: Flags = Flags(
        Self::OUT_OF_WORKSPACE.0
            | Self::MISSING_INPUT.0
            | Self::STALE_INPUT.0
            | Self::SENSOR_DISAGREEMENT.0
            | Self::PREDICTED_ONLY.0
            | Self::TIME_JUMP.0
            | Self::OUT_OF_RANGE.0
            | Self::DYNAMICS_INVALID.0
            | Self::INCOMPLETE_CYCLE.0
            | Self::SENSOR_STUCK.0,
    );
}

impl core::ops::BitOr for Flags {
    type Output = Flags;
    fn bitor(self, o: Flags) -> Flags {
        Flags(self.0 | o.0)
    }
}

crate::layout_record! {
    /// One estimate per sample. Quantities that could not be computed are NaN
    /// and a flag says why (never a silent NaN). `#[repr(C)]`, no padding; its
    /// fields with offsets and units: `Estimate::FIELDS`.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct Estimate {
        /// Sample time (s).
        pub t: f64 => "s",
        /// Transmission point x_Tr (m).
        pub x_tr: [f64; 3] => "m",
        /// Generalized coordinates q = (alpha, beta) (rad), filtered.
        pub q: [f64; 2] => "rad",
        /// q' (rad/s).
        pub qd: [f64; 2] => "rad/s",
        /// q'' (rad/s^2).
        pub qdd: [f64; 2] => "rad/s^2",
        /// Contact point x_Cn (m), Eq. 14.
        pub x_cn: [f64; 3] => "m",
        /// Contact-point velocity x_Cn' = J_Cn q' (m/s).
        pub x_cn_dot: [f64; 3] => "m/s",
        /// Spring elongations dA..dD (m).
        pub elongation: [f64; 4] => "m",
        /// Cable tensions T_A..T_D (N), zero when slack.
        pub tension: [f64; 4] => "N",
        /// Force of the cables on the pantograph at P_Tr, Eq. 10 (N).
        pub f_tr: [f64; 3] => "N",
        /// Spring torques on the drums, corrected Eq. 12 (N m).
        pub tau_s: [f64; 2] => "N m",
        /// Generalized contact force by inverse dynamics, tau_c = M q'' + c + g - J_Tr^T F_Tr.
        pub tau_c: [f64; 2] => "N m",
        /// Minimum-norm F_Cn from tau_c (N): the observable part.
        pub f_cn: [f64; 3] => "N",
        /// Generalized contact force by the momentum observer.
        pub tau_c_observer: [f64; 2] => "N m",
        /// Minimum-norm F_Cn from the observer (N).
        pub f_cn_observer: [f64; 3] => "N",
        /// Unit normal of the plane the handle moves in: the direction of F_Cn
        /// that no model can see.
        pub f_cn_unobservable: [f64; 3] => "",
        /// Spring elongations dA, dB predicted from motor torque through Eqs. 11-12
        /// (the paper's test-2 virtual sensor); NaN without motor torques.
        pub d_ab_from_torque: [f64; 2] => "m",
        /// Tangential F_Tr from the pantograph model and a measured F_Cn (the
        /// paper's test 3); NaN without a force sensor.
        pub f_tr_tangent_from_f_cn: [f64; 3] => "N",
        /// Tangential part of the SEA model's F_Tr, J_Tr (J_Tr^T J_Tr)^-1 J_Tr^T F_Tr.
        pub f_tr_tangent: [f64; 3] => "N",
        /// Tilt of the actuated bar (rad).
        pub tilt: f64 => "rad",
        /// 1-sigma of each component of `f_cn` from the filter's covariance
        /// (N); NaN where the filter keeps none (docs/model.md Sec. 8.4).
        pub f_cn_sigma: [f64; 3] => "N",
        /// Status bits, see [`Flags`].
        pub flags: u32 => "",
        /// Reserved, zero (keeps the struct 8-byte aligned without padding).
        pub reserved: u32 => "",
    }
}

impl Estimate {
    /// An estimate with every quantity NaN and the given flags.
    pub const fn invalid(t: f64, flags: Flags) -> Self {
        const N: f64 = f64::NAN;
        Estimate {
            t,
            x_tr: [N; 3],
            q: [N; 2],
            qd: [N; 2],
            qdd: [N; 2],
            x_cn: [N; 3],
            x_cn_dot: [N; 3],
            elongation: [N; 4],
            tension: [N; 4],
            f_tr: [N; 3],
            tau_s: [N; 2],
            tau_c: [N; 2],
            f_cn: [N; 3],
            tau_c_observer: [N; 2],
            f_cn_observer: [N; 3],
            f_cn_unobservable: [N; 3],
            d_ab_from_torque: [N; 2],
            f_tr_tangent_from_f_cn: [N; 3],
            f_tr_tangent: [N; 3],
            tilt: N,
            f_cn_sigma: [N; 3],
            flags: flags.0,
            reserved: 0,
        }
    }
    pub fn flags(&self) -> Flags {
        Flags(self.flags)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record;

    #[test]
    fn flag_names_are_distinct_single_bits_and_the_constants() {
        let mut seen = 0u32;
        for (name, bit) in FLAG_NAMES {
            assert_eq!(bit.count_ones(), 1, "{name}");
            assert_eq!(seen & bit, 0, "{name} reuses a bit");
            seen |= bit;
        }
        for i in 0..4 {
            assert_eq!(
                FLAG_NAMES[14 + i],
                (
                    ["SLACK_A", "SLACK_B", "SLACK_C", "SLACK_D"][i],
                    Flags::slack(i).0
                )
            );
        }
        assert_eq!(seen & Flags::UNTRUSTED.0, Flags::UNTRUSTED.0);
    }

    #[test]
    fn the_estimate_table_covers_the_struct() {
        let f = Estimate::FIELDS;
        assert_eq!(f[0].name, "t");
        assert_eq!(f[f.len() - 1].name, "reserved");
        let end = f[f.len() - 1].offset + f[f.len() - 1].size();
        assert_eq!(end, core::mem::size_of::<Estimate>());
        assert_eq!(f.iter().filter(|f| f.elem == record::Elem::F64).count(), 21);
    }
}
