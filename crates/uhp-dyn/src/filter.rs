//! A Kalman filter per coordinate with state (x, x', a) and a known
//! acceleration input u: x'' = u + a, with a driven by white noise of
//! spectral density `jerk_psd`.
//!
//! With u = 0 it is the classic constant-acceleration filter (a = x'').
//! With u the model's acceleration M^-1 (J_Tr^T F_Tr - c - g) it is a
//! model-aided filter whose third state is the unmodelled acceleration, so
//! that M a estimates the generalized contact force (a Kalman disturbance
//! observer). Scalar position measurements of variance `r` are applied one
//! after another, so a missing channel is simply not applied. Fixed-size, no
//! allocation.
use nalgebra::{Matrix3, Vector3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KalmanCa {
    /// Jerk spectral density q_j ((unit/s^3)^2 s).
    pub jerk_psd: f64,
    x: Vector3<f64>,
    p: Matrix3<f64>,
    initialized: bool,
}

impl KalmanCa {
    pub fn new(jerk_psd: f64) -> Self {
        Self {
            jerk_psd,
            x: Vector3::zeros(),
            p: Matrix3::zeros(),
            initialized: false,
        }
    }

    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    pub fn reset(&mut self) {
        *self = Self::new(self.jerk_psd);
    }

    /// (x, x', a).
    pub fn state(&self) -> Vector3<f64> {
        self.x
    }

    /// Add `delta` to the third state: re-expresses the state when the known
    /// input changes by -delta, so that the predicted acceleration u + a is
    /// continuous.
    pub fn shift_third(&mut self, delta: f64) {
        self.x[2] += delta;
    }

    /// The covariance of (x, x', a).
    pub fn covariance(&self) -> Matrix3<f64> {
        self.p
    }

    /// Start at a measured position with zero velocity and acceleration,
    /// velocity and acceleration uncertain.
    pub fn init(&mut self, z: f64, r: f64, vel_var: f64, acc_var: f64) {
        self.x = Vector3::new(z, 0.0, 0.0);
        self.p = Matrix3::from_diagonal(&Vector3::new(r, vel_var, acc_var));
        self.initialized = true;
    }

    /// Propagate by `dt` seconds under the known acceleration input `u`.
    ///
    /// `stiffness` is -du/dx (1/s^2), the input's dependence on the position,
    /// so that the covariance follows the same dynamics as the mean.
    pub fn predict(&mut self, dt: f64, u: f64, stiffness: f64) {
        let f = Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
        // The mean's input already carries the stiffness; the covariance needs
        // it in the transition.
        let w = stiffness * dt;
        let fc = Matrix3::new(
            1.0 - 0.5 * w * dt,
            dt,
            0.5 * dt * dt,
            -w,
            1.0,
            dt,
            0.0,
            0.0,
            1.0,
        );
        let (d2, d3) = (dt * dt, dt * dt * dt);
        let (d4, d5) = (d3 * dt, d3 * d2);
        let q = Matrix3::new(
            d5 / 20.0,
            d4 / 8.0,
            d3 / 6.0,
            d4 / 8.0,
            d3 / 3.0,
            d2 / 2.0,
            d3 / 6.0,
            d2 / 2.0,
            dt,
        ) * self.jerk_psd;
        self.x = f * self.x + Vector3::new(0.5 * dt * dt * u, dt * u, 0.0);
        self.p = fc * self.p * fc.transpose() + q;
    }

    /// The innovation z - x of a position measurement, before updating.
    pub fn innovation(&self, z: f64) -> f64 {
        z - self.x[0]
    }

    /// Apply a position measurement z of variance r.
    pub fn update(&mut self, z: f64, r: f64) {
        let s = self.p[(0, 0)] + r;
        let k = self.p.column(0) / s;
        let y = z - self.x[0];
        self.x += k * y;
        // Joseph-free form is fine for a scalar update; keep P symmetric.
        let p = self.p - k * self.p.row(0);
        self.p = (p + p.transpose()) * 0.5;
    }
}
