//! The generalized-momentum observer (De Luca; docs/model.md Sec. 7, beyond the paper).
//!
//! ```text
//! p = M q',   r = K_O [ p - p(0) - integral( J_Tr^T F_Tr - beta + r ) ]
//! ```
//!
//! with beta = g - dT/dq. r tracks tau_c = J_Cn^T F_Cn through a first-order
//! filter of bandwidth K_O, with no q'' and no differentiated noise.
use nalgebra::Vector2;

/// Fixed-size observer state; one per estimator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MomentumObserver {
    /// Bandwidth K_O per coordinate (1/s).
    pub gain: [f64; 2],
    p0: Vector2<f64>,
    integral: Vector2<f64>,
    r: Vector2<f64>,
    started: bool,
}

impl MomentumObserver {
    pub const fn new(gain: [f64; 2]) -> Self {
        Self {
            gain,
            p0: Vector2::new(0.0, 0.0),
            integral: Vector2::new(0.0, 0.0),
            r: Vector2::new(0.0, 0.0),
            started: false,
        }
    }

    /// Forget the history; the next step restarts from r = 0.
    pub fn reset(&mut self) {
        *self = Self::new(self.gain);
    }

    /// The current estimate of tau_c.
    pub fn residual(&self) -> Vector2<f64> {
        self.r
    }

    /// One step of length `dt` with the momentum `p = M q'`, the known
    /// generalized force `tau_tr = J_Tr^T F_Tr` and `beta = g - dT/dq`.
    ///
    /// Discretised with r implicit, so it is stable for any K_O dt:
    /// r_k (1 + K dt) = K (p_k - p0 - I_{k-1} - dt u_k), u = tau_tr - beta.
    pub fn step(
        &mut self,
        dt: f64,
        p: &Vector2<f64>,
        tau_tr: &Vector2<f64>,
        beta: &Vector2<f64>,
    ) -> Vector2<f64> {
        if !self.started {
            self.p0 = *p;
            self.integral = Vector2::zeros();
            self.r = Vector2::zeros();
            self.started = true;
            return self.r;
        }
        let u = tau_tr - beta;
        for i in 0..2 {
            let k = self.gain[i];
            let base = self.integral[i] + dt * u[i];
            self.r[i] = k * (p[i] - self.p0[i] - base) / (1.0 + k * dt);
            self.integral[i] = base + dt * self.r[i];
        }
        self.r
    }
}
