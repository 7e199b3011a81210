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
    /// The dt of the cached process noise `q` (NaN: none yet).
    q_dt: f64,
    /// Q for `q_dt`: (00, 01, 02, 11, 12, 22).
    q: [f64; 6],
}

/// The process noise of white jerk over dt: jerk_psd [dt^5/20, dt^4/8,
/// dt^3/6; dt^3/3, dt^2/2; dt], upper triangle row by row.
fn process_noise(dt: f64, jerk_psd: f64) -> [f64; 6] {
    let (d2, d3) = (dt * dt, dt * dt * dt);
    let (d4, d5) = (d3 * dt, d3 * d2);
    [
        d5 / 20.0 * jerk_psd,
        d4 / 8.0 * jerk_psd,
        d3 / 6.0 * jerk_psd,
        d3 / 3.0 * jerk_psd,
        d2 / 2.0 * jerk_psd,
        dt * jerk_psd,
    ]
}

impl KalmanCa {
    pub fn new(jerk_psd: f64) -> Self {
        Self {
            jerk_psd,
            x: Vector3::zeros(),
            p: Matrix3::zeros(),
            initialized: false,
            q_dt: f64::NAN,
            q: [0.0; 6],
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
    ///
    /// P' = Fc P Fc^T + Q with the transition's structure written out (its
    /// last row is (0, 0, 1)) and P kept symmetric: about a third of the
    /// operations of the dense product ([`tests`] checks it against that).
    /// Q depends on dt only and is kept for the last dt.
    pub fn predict(&mut self, dt: f64, u: f64, stiffness: f64) {
        self.x = propagate_mean(&self.x, dt, u);
        self.predict_covariance(dt, stiffness);
    }

    fn predict_covariance(&mut self, dt: f64, stiffness: f64) {
        let h2 = 0.5 * dt * dt;
        // The mean's input already carries the stiffness; the covariance needs
        // it in the transition: Fc = [1 - w dt/2, dt, dt^2/2; -w, 1, dt; 0, 0, 1].
        let w = stiffness * dt;
        let f00 = 1.0 - 0.5 * w * dt;
        let p = &self.p;
        let (p00, p01, p02) = (p[(0, 0)], p[(0, 1)], p[(0, 2)]);
        let (p11, p12, p22) = (p[(1, 1)], p[(1, 2)], p[(2, 2)]);
        // A = Fc P (rows 0 and 1; row 2 is P's).
        let a0 = [
            f00 * p00 + dt * p01 + h2 * p02,
            f00 * p01 + dt * p11 + h2 * p12,
            f00 * p02 + dt * p12 + h2 * p22,
        ];
        let a1 = [
            -w * p00 + p01 + dt * p02,
            -w * p01 + p11 + dt * p12,
            -w * p02 + p12 + dt * p22,
        ];
        if dt != self.q_dt {
            self.q_dt = dt;
            self.q = process_noise(dt, self.jerk_psd);
        }
        let q = &self.q;
        let n00 = f00 * a0[0] + dt * a0[1] + h2 * a0[2] + q[0];
        let n01 = -w * a0[0] + a0[1] + dt * a0[2] + q[1];
        let n02 = a0[2] + q[2];
        let n11 = -w * a1[0] + a1[1] + dt * a1[2] + q[3];
        let n12 = a1[2] + q[4];
        let n22 = p22 + q[5];
        self.p = Matrix3::new(n00, n01, n02, n01, n11, n12, n02, n12, n22);
    }
    /// The innovation z - x of a position measurement, before updating.
    pub fn innovation(&self, z: f64) -> f64 {
        z - self.x[0]
    }

    /// Apply a position measurement z of variance r.
    pub fn update(&mut self, z: f64, r: f64) {
        let k = self.gain(r);
        self.x = corrected(&self.x, &k, z);
        self.reduce_covariance(&k);
    }

    /// The Kalman gain of a position measurement of variance r.
    fn gain(&self, r: f64) -> Vector3<f64> {
        let s = self.p[(0, 0)] + r;
        Vector3::new(self.p[(0, 0)] / s, self.p[(0, 1)] / s, self.p[(0, 2)] / s)
    }

    fn reduce_covariance(&mut self, k: &Vector3<f64>) {
        let p = &self.p;
        let (p00, p01, p02) = (p[(0, 0)], p[(0, 1)], p[(0, 2)]);
        let (p11, p12, p22) = (p[(1, 1)], p[(1, 2)], p[(2, 2)]);
        // Joseph-free form is fine for a scalar update: P - k P[0,:], whose
        // upper triangle is mirrored, so P stays symmetric.
        let n00 = p00 - k[0] * p00;
        let n01 = p01 - k[0] * p01;
        let n02 = p02 - k[0] * p02;
        let n11 = p11 - k[1] * p01;
        let n12 = p12 - k[1] * p02;
        let n22 = p22 - k[2] * p02;
        self.p = Matrix3::new(n00, n01, n02, n01, n11, n12, n02, n12, n22);
    }
}

/// The mean's transition under the known input u.
#[inline]
fn propagate_mean(x: &Vector3<f64>, dt: f64, u: f64) -> Vector3<f64> {
    let h2 = 0.5 * dt * dt;
    Vector3::new(
        x[0] + dt * x[1] + h2 * x[2] + h2 * u,
        x[1] + dt * x[2] + dt * u,
        x[2],
    )
}

/// The mean after a position measurement z with gain k.
#[inline]
fn corrected(x: &Vector3<f64>, k: &Vector3<f64>, z: f64) -> Vector3<f64> {
    x + k * (z - x[0])
}

/// Two [`KalmanCa`] with the same jerk density and no input, started,
/// measured and restarted together with the same variances (the two drums'
/// angles, the two motor torques): their covariances stay equal, so the
/// pair keeps one and does the covariance work once. Each channel is bit
/// for bit what its own `KalmanCa` gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KalmanCaPair {
    /// Channel 0 with the shared covariance.
    first: KalmanCa,
    /// Channel 1's state.
    second: Vector3<f64>,
}

impl KalmanCaPair {
    pub fn new(jerk_psd: f64) -> Self {
        Self {
            first: KalmanCa::new(jerk_psd),
            second: Vector3::zeros(),
        }
    }

    pub fn is_initialized(&self) -> bool {
        self.first.is_initialized()
    }

    pub fn reset(&mut self) {
        *self = Self::new(self.first.jerk_psd);
    }

    /// Channel i's (x, x', a).
    pub fn state(&self, i: usize) -> Vector3<f64> {
        if i == 0 {
            self.first.state()
        } else {
            self.second
        }
    }

    /// The covariance of either channel's (x, x', a).
    pub fn covariance(&self) -> Matrix3<f64> {
        self.first.covariance()
    }

    /// [`KalmanCa::init`] of both channels.
    pub fn init(&mut self, z: [f64; 2], r: f64, vel_var: f64, acc_var: f64) {
        self.first.init(z[0], r, vel_var, acc_var);
        self.second = Vector3::new(z[1], 0.0, 0.0);
    }

    /// [`KalmanCa::predict`] of both channels with no input.
    pub fn predict(&mut self, dt: f64) {
        self.first.predict(dt, 0.0, 0.0);
        self.second = propagate_mean(&self.second, dt, 0.0);
    }

    /// [`KalmanCa::update`] of both channels, each with its measurement.
    pub fn update(&mut self, z: [f64; 2], r: f64) {
        let k = self.first.gain(r);
        self.first.x = corrected(&self.first.x, &k, z[0]);
        self.second = corrected(&self.second, &k, z[1]);
        self.first.reduce_covariance(&k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dense form the structured `predict` replaces.
    fn predict_dense(k: &mut KalmanCa, dt: f64, u: f64, stiffness: f64) {
        let f = Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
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
        ) * k.jerk_psd;
        k.x = f * k.x + Vector3::new(0.5 * dt * dt * u, dt * u, 0.0);
        k.p = fc * k.p * fc.transpose() + q;
    }

    /// The dense, symmetrised form the structured `update` replaces.
    fn update_dense(k: &mut KalmanCa, z: f64, r: f64) {
        let s = k.p[(0, 0)] + r;
        let g = k.p.column(0) / s;
        k.x += g * (z - k.x[0]);
        let p = k.p - g * k.p.row(0);
        k.p = (p + p.transpose()) * 0.5;
    }

    /// How far `a` is from `b`: the mean in units of its standard deviation,
    /// P relative to sqrt(P_ii P_jj) (rounding-level differences are ~1e-15).
    fn gap(a: &KalmanCa, b: &KalmanCa) -> f64 {
        let mut worst = 0.0f64;
        for i in 0..3 {
            worst = worst.max((a.x[i] - b.x[i]).abs() / b.p[(i, i)].sqrt());
            for j in 0..3 {
                let d = (a.p[(i, j)] - b.p[(i, j)]).abs() / (b.p[(i, i)] * b.p[(j, j)]).sqrt();
                worst = worst.max(d);
            }
        }
        worst
    }

    #[test]
    fn structured_update_matches_the_dense_form() {
        let mut a = KalmanCa::new(3.0);
        a.init(0.3, 1e-6, 1.0, 100.0);
        let mut b = a;
        let mut worst = 0.0f64;
        for k in 0..2000 {
            a.predict(1e-3, 0.0, 500.0);
            b.predict(1e-3, 0.0, 500.0);
            // Two measurements per step, as the fused estimator applies them.
            for (z, r) in [(0.3 + (k as f64 * 0.003).cos() * 0.1, 1e-6), (0.31, 1e-5)] {
                a.update(z, r);
                update_dense(&mut b, z, r);
            }
            worst = worst.max(gap(&a, &b));
            assert_eq!(a.p, a.p.transpose(), "P stays symmetric");
        }
        assert!(worst > 0.0 || a.p == b.p);
        assert!(worst < 1e-10, "structured vs dense update: {worst:e}");
    }

    /// The pair is two filters, bit for bit.
    #[test]
    fn a_pair_is_two_filters() {
        let mut pair = KalmanCaPair::new(7.0);
        let mut one = [KalmanCa::new(7.0); 2];
        for k in 0..500 {
            let z = [(k as f64 * 0.01).sin(), 2.0 - (k as f64 * 0.02).cos()];
            // A gap of dt once in a while, and a restart.
            let dt = if k % 11 == 0 { 1.7e-3 } else { 1e-3 };
            if k == 300 {
                pair.reset();
                one.iter_mut().for_each(KalmanCa::reset);
            }
            if pair.is_initialized() {
                pair.predict(dt);
                one.iter_mut().for_each(|f| f.predict(dt, 0.0, 0.0));
                if k % 5 != 0 {
                    pair.update(z, 1e-6);
                    for i in 0..2 {
                        one[i].update(z[i], 1e-6);
                    }
                }
            } else {
                pair.init(z, 1e-6, 1.0, 100.0);
                for i in 0..2 {
                    one[i].init(z[i], 1e-6, 1.0, 100.0);
                }
            }
            for (i, one) in one.iter().enumerate() {
                assert_eq!(pair.state(i), one.state(), "step {k}, channel {i}");
                assert_eq!(pair.covariance(), one.covariance(), "step {k}");
            }
        }
    }

    #[test]
    fn structured_predict_matches_the_dense_product() {
        let mut a = KalmanCa::new(3.0);
        a.init(0.3, 1e-6, 1.0, 100.0);
        let mut b = a;
        let mut worst = 0.0f64;
        for k in 0..2000 {
            // Varying dt (the cache must follow it), input and stiffness.
            let dt = if k % 7 == 0 { 1.3e-3 } else { 1e-3 };
            let (u, st) = (
                (k as f64 * 0.01).sin() * 5.0,
                400.0 + (k % 13) as f64 * 50.0,
            );
            a.predict(dt, u, st);
            predict_dense(&mut b, dt, u, st);
            let z = 0.3 + (k as f64 * 0.003).cos() * 0.1;
            a.update(z, 1e-6);
            b.update(z, 1e-6);
            worst = worst.max(gap(&a, &b));
            assert_eq!(a.p, a.p.transpose(), "P stays symmetric");
        }
        // Rounding differs (P's lower triangle is mirrored, not recomputed);
        // over 2,000 steps of a stiff, strongly correlated P that stays near
        // 1e-12 sigma. A wrong coefficient shows as 1e-4 or more.
        assert!(worst < 1e-10, "structured vs dense: {worst:e}");
    }
}
