//! The parameter set of the model (docs/model.md Sec. 2): paper Table 1 plus the
//! assumptions the paper needs but does not give, each with its default.
//!
//! `Params` is immutable model data (the Pinocchio `Model`); every algorithm
//! takes it by reference. Loading from a file is the `std` side's job (the
//! daemon's TOML); here there is only the default and the validation.

/// How far l5 may differ from l3 + l4 (m).
pub const L5_TOLERANCE: f64 = 1e-6;

/// Standard gravity used by the model (g = 9.81 m/s^2 along -z, docs/model.md Sec. 1).
pub const GRAVITY: f64 = 9.81;

/// Centroidal inertia of one element, diagonal, in Table 1's axes: the
/// element's long axis is `y`. In the gimbal frame (long axis = z) the
/// diagonal becomes `(x, z, y)`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct Inertia {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Inertia {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
    /// Diagonal in the gimbal frame (long axis along z): `(I_x, I_z, I_y)`.
    pub fn gimbal_diag(&self) -> [f64; 3] {
        [self.x, self.z, self.y]
    }
}

/// Every parameter of the UHP wrist-mode model. SI units.
///
/// Arrays indexed by motor are `[m1, m2]`; by spring `[A, B, C, D]`.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct Params {
    /// Distance from P0 to the upper anchors P_A, P_B (m).
    pub l1: f64,
    /// Distance from P0 to the lower anchors P_C, P_D (m).
    pub l2: f64,
    /// Radius of the sphere of P_Tr about P_E; P_E = (0, 0, l3) (m).
    pub l3: f64,
    /// |P_E P_F| at d1 = 0 (m).
    pub l4: f64,
    /// Height of P_F at equilibrium (m); Table 1, checked against l3 + l4.
    pub l5: f64,
    /// |P_G P_F|, the transverse line up to P_F (m).
    pub l6: f64,
    /// Table 1 l7 (m); no role in wrist mode.
    pub l7: f64,
    /// |P_G P_Cn| (m).
    pub l8: f64,
    /// Table 1 l9 (m); no role in wrist mode.
    pub l9: f64,
    /// |P_E P_G|; P_G = (0, 0, l3 + l10) (m).
    pub l10: f64,
    /// Table 1 pulley radii (m); the model uses `r_m` (assumed: both SEAs identical).
    pub r_p1: f64,
    pub r_p2: f64,
    /// Cable drum radius of each motor (m).
    pub r_m: [f64; 2],
    /// Motor + drum inertia at the drum shaft (kg m^2), Eq. 11.
    pub i_m: [f64; 2],
    /// Viscous friction (N m s/rad), Eq. 11.
    pub b_m: [f64; 2],
    /// Coulomb friction torque (N m), Eq. 11.
    pub f_c: [f64; 2],
    /// Coulomb smoothing slope of tanh (s/rad), Eq. 11.
    pub beta: [f64; 2],
    /// Spring stiffness of S_A..S_D (N/m).
    pub k_s: [f64; 4],
    /// Pretension elongation of S_A..S_D at equilibrium (m): T = k (n0 + d).
    pub n0: [f64; 4],
    /// Masses of E1, E2, E3, ET (kg).
    pub m_e1: f64,
    pub m_e2: f64,
    pub m_e3: f64,
    pub m_et: f64,
    /// Centroidal inertias (Table 1 axes: y along the element).
    pub i_e1: Inertia,
    pub i_e2: Inertia,
    pub i_e3: Inertia,
    pub i_et: Inertia,
    /// Mass centre of E1 along the bar from P_E, positive up (m).
    pub c_e1: f64,
    /// Mass centre of E2, back from P_F along the bar (m).
    pub c_e2: f64,
    /// Mass centre of E3, from P_G down the transverse line (m).
    pub c_e3: f64,
    /// Mass centre of ET, from P_G down the transverse line (m).
    pub c_et: f64,
    /// Gravity (m/s^2).
    pub gravity: f64,
    /// Tilt margin below the workspace edge that raises the near-singular flag (rad).
    pub near_singular_margin: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self::TABLE1
    }
}

impl Params {
    /// Paper Table 1 with the model's assumptions (docs/model.md Sec. 2).
    pub const TABLE1: Params = Params {
        l1: 0.575,
        l2: 0.15,
        l3: 0.18,
        l4: 0.46,
        l5: 0.64,
        l6: 0.202,
        l7: 0.12,
        l8: 0.268,
        l9: 0.268,
        l10: 0.662,
        r_p1: 0.047,
        r_p2: 0.0325,
        r_m: [0.047, 0.047],
        i_m: [0.003615, 0.002742],
        b_m: [1.02e-7, 5.27e-9],
        f_c: [0.840395, 0.731213],
        beta: [4223.98, 4318.25],
        k_s: [4000.0; 4],
        n0: [0.03; 4],
        m_e1: 0.882,
        m_e2: 1.25,
        m_e3: 1.23,
        m_et: 1.55,
        i_e1: Inertia::new(13.5e-3, 0.49e-3, 13.4e-3),
        i_e2: Inertia::new(9.7e-3, 0.59e-3, 9.51e-3),
        i_e3: Inertia::new(4.9e-3, 1.96e-3, 3.61e-3),
        i_et: Inertia::new(40e-3, 13.5e-3, 28e-3),
        c_e1: -0.09,
        c_e2: 0.23,
        c_e3: 0.235,
        c_et: 0.0,
        gravity: GRAVITY,
        near_singular_margin: 2.0 * core::f64::consts::PI / 180.0,
    };

    /// Check every parameter; the first problem found is returned.
    pub fn validate(&self) -> Result<(), ParamError> {
        use ParamError::*;
        let positive: [(&'static str, f64); 18] = [
            ("l1", self.l1),
            ("l2", self.l2),
            ("l3", self.l3),
            ("l4", self.l4),
            ("l5", self.l5),
            ("l6", self.l6),
            ("l8", self.l8),
            ("l10", self.l10),
            ("r_m[0]", self.r_m[0]),
            ("r_m[1]", self.r_m[1]),
            ("i_m[0]", self.i_m[0]),
            ("i_m[1]", self.i_m[1]),
            ("beta[0]", self.beta[0]),
            ("beta[1]", self.beta[1]),
            ("m_e1", self.m_e1),
            ("m_e2", self.m_e2),
            ("m_e3", self.m_e3),
            ("m_et", self.m_et),
        ];
        for (name, v) in positive {
            if !v.is_finite() {
                return Err(NotFinite(name));
            }
            if v <= 0.0 {
                return Err(NotPositive(name));
            }
        }
        const K: [&str; 4] = ["k_s[0]", "k_s[1]", "k_s[2]", "k_s[3]"];
        const N0: [&str; 4] = ["n0[0]", "n0[1]", "n0[2]", "n0[3]"];
        for i in 0..4 {
            if !self.k_s[i].is_finite() {
                return Err(NotFinite(K[i]));
            }
            if self.k_s[i] <= 0.0 {
                return Err(NotPositive(K[i]));
            }
            if !self.n0[i].is_finite() {
                return Err(NotFinite(N0[i]));
            }
            if self.n0[i] < 0.0 {
                return Err(Negative(N0[i]));
            }
        }
        let non_negative: [(&'static str, f64); 5] = [
            ("b_m[0]", self.b_m[0]),
            ("b_m[1]", self.b_m[1]),
            ("f_c[0]", self.f_c[0]),
            ("f_c[1]", self.f_c[1]),
            ("near_singular_margin", self.near_singular_margin),
        ];
        for (name, v) in non_negative {
            if !v.is_finite() {
                return Err(NotFinite(name));
            }
            if v < 0.0 {
                return Err(Negative(name));
            }
        }
        let finite: [(&'static str, f64); 9] = [
            ("l7", self.l7),
            ("l9", self.l9),
            ("r_p1", self.r_p1),
            ("r_p2", self.r_p2),
            ("c_e1", self.c_e1),
            ("c_e2", self.c_e2),
            ("c_e3", self.c_e3),
            ("c_et", self.c_et),
            ("gravity", self.gravity),
        ];
        for (name, v) in finite {
            if !v.is_finite() {
                return Err(NotFinite(name));
            }
        }
        if self.l6 >= self.l10 {
            return Err(L6NotBelowL10);
        }
        // l5 is the height of P_F at equilibrium, P_E + l4 e_z: a check of l3, l4.
        if (self.l5 - (self.l3 + self.l4)).abs() > L5_TOLERANCE {
            return Err(L5Inconsistent);
        }
        if self.l2 >= self.l1 {
            return Err(L2NotBelowL1);
        }
        for (name, i) in [
            ("i_e1", self.i_e1),
            ("i_e2", self.i_e2),
            ("i_e3", self.i_e3),
            ("i_et", self.i_et),
        ] {
            if !(i.x.is_finite() && i.y.is_finite() && i.z.is_finite()) {
                return Err(NotFinite(name));
            }
            if i.x <= 0.0 || i.y <= 0.0 || i.z <= 0.0 {
                return Err(InertiaNotPositiveDefinite(name));
            }
            // Principal moments of a real body obey the triangle inequality.
            if i.x + i.y < i.z || i.y + i.z < i.x || i.z + i.x < i.y {
                return Err(InertiaNotPhysical(name));
            }
        }
        if self.near_singular_margin >= self.max_tilt() {
            return Err(MarginTooLarge);
        }
        Ok(())
    }

    /// The largest tilt of the actuated bar (rad): asin(l6 / l10), 17.77 deg for
    /// Table 1 (docs/model.md Sec. 4).
    pub fn max_tilt(&self) -> f64 {
        libm::asin(self.l6 / self.l10)
    }

    /// The workspace edge as the height of P_Tr: l3 (1 - sqrt(1 - (l6/l10)^2)).
    pub fn max_z_tr(&self) -> f64 {
        let r = self.l6 / self.l10;
        // Real::sqrt, not libm's: see real.rs (SSE/AVX transition with std).
        self.l3 * (1.0 - crate::real::Real::sqrt(1.0 - r * r))
    }
}

/// Why a parameter set was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamError {
    /// A length, mass, inertia, radius, stiffness or slope that must be > 0 is not.
    NotPositive(&'static str),
    /// A friction, pretension or margin that must be >= 0 is negative.
    Negative(&'static str),
    /// NaN or infinite.
    NotFinite(&'static str),
    /// l6 >= l10: the transverse line cannot close the loop.
    L6NotBelowL10,
    /// l5 differs from l3 + l4, the height of P_F at equilibrium.
    L5Inconsistent,
    /// l2 >= l1: the lower anchors must be inside the upper ones.
    L2NotBelowL1,
    /// A principal moment of inertia is <= 0.
    InertiaNotPositiveDefinite(&'static str),
    /// The principal moments violate the triangle inequality.
    InertiaNotPhysical(&'static str),
    /// The near-singular margin is not below the largest tilt.
    MarginTooLarge,
}

impl ParamError {
    /// The parameter the error is about (the `Params` field name, with an
    /// index for arrays), so that a file loader can point at its key.
    pub fn key(&self) -> &'static str {
        match *self {
            ParamError::NotPositive(n)
            | ParamError::Negative(n)
            | ParamError::NotFinite(n)
            | ParamError::InertiaNotPositiveDefinite(n)
            | ParamError::InertiaNotPhysical(n) => n,
            ParamError::L6NotBelowL10 => "l6",
            ParamError::L2NotBelowL1 => "l2",
            ParamError::L5Inconsistent => "l5",
            ParamError::MarginTooLarge => "near_singular_margin",
        }
    }
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ParamError::NotPositive(n) => write!(f, "parameter `{n}` must be positive"),
            ParamError::Negative(n) => write!(f, "parameter `{n}` must not be negative"),
            ParamError::NotFinite(n) => write!(f, "parameter `{n}` must be finite"),
            ParamError::L6NotBelowL10 => write!(f, "l6 must be smaller than l10"),
            ParamError::L5Inconsistent => write!(
                f,
                "l5 must equal l3 + l4 (the height of P_F at equilibrium)"
            ),
            ParamError::L2NotBelowL1 => write!(f, "l2 must be smaller than l1"),
            ParamError::InertiaNotPositiveDefinite(n) => {
                write!(f, "inertia `{n}` must have positive diagonal entries")
            }
            ParamError::InertiaNotPhysical(n) => write!(
                f,
                "inertia `{n}` violates the triangle inequality of principal moments"
            ),
            ParamError::MarginTooLarge => {
                write!(
                    f,
                    "near_singular_margin must be smaller than the largest tilt"
                )
            }
        }
    }
}

impl core::error::Error for ParamError {}
