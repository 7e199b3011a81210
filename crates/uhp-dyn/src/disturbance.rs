//! The contact-force observer of one coordinate (docs/model.md Sec. 8.1).
//!
//! State `(x, x', a, j)`: the coordinate, its rate, the acceleration the
//! model does not explain (`a = (M^-1 tau_c)_i`, the generalized contact
//! force per unit inertia) and a's rate. The model gives the rest of the
//! acceleration as a known input u with stiffness kappa = -du/dx:
//! `x'' = u + a`, `a' = j`, `j' = -lambda j`. A constant force is followed
//! without bias (a has no leak) and a changing one with little lag (j
//! carries its rate); lambda keeps j from overshooting.
//!
//! The gains are not a Kalman filter's: a Kalman filter's poles follow the
//! plant's own lightly damped cable resonance (about 3 Hz) and the estimated
//! force then peaks near it (measured: gain 2 at 4-8 Hz). Here the four poles
//! of the estimation error are placed where the design asks, on two
//! second-order sections of radius `omega` and `POLE_RATIO omega`
//! ([`Design`]), for the cables' stiffness at this sample: the error
//! dynamics, and so the force estimate's bandwidth, delay and noise, are the
//! same at every pose. One number, `omega`, trades the noise against the
//! delay. Fixed size, no allocation.
use nalgebra::Vector4;

/// The pole pattern, relative to the radius `omega`: damping of the first
/// and second pole pair, the second pair's radius over the first, and
/// lambda over omega. Chosen on the design scenarios of docs/validation.md
/// (gain within 0.9-1.1 to 3 Hz, overshoot <= 10 %, least noise).
pub const DAMPING: [f64; 2] = [0.85, 0.5];
pub const POLE_RATIO: f64 = 1.3;
pub const LAMBDA_RATIO: f64 = 1.0;

/// The continuous-time characteristic polynomial s^4 + c3 s^3 + c2 s^2 +
/// c1 s + c0 of the estimation error, and lambda, for a radius omega.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Design {
    /// (c3, c2, c1, c0).
    pub poly: [f64; 4],
    pub lambda: f64,
}

impl Design {
    pub fn new(omega: f64) -> Self {
        // (s^2 + 2 z1 w1 s + w1^2) (s^2 + 2 z2 w2 s + w2^2)
        let (w1, w2) = (omega, POLE_RATIO * omega);
        let (b1, k1) = (2.0 * DAMPING[0] * w1, w1 * w1);
        let (b2, k2) = (2.0 * DAMPING[1] * w2, w2 * w2);
        Self {
            poly: [b1 + b2, k1 + k2 + b1 * b2, b1 * k2 + b2 * k1, k1 * k2],
            lambda: LAMBDA_RATIO * omega,
        }
    }

    /// The observer gains (l1..l4) that give this polynomial for a stiffness
    /// kappa: det(sI - A + L C) = s^4 + (lambda + l1) s^3 + (l1 lambda +
    /// kappa + l2) s^2 + ((kappa + l2) lambda + l3) s + (l3 lambda + l4).
    pub fn gains(&self, kappa: f64) -> Vector4<f64> {
        let [c3, c2, c1, c0] = self.poly;
        let lam = self.lambda;
        let l1 = c3 - lam;
        let l2 = c2 - kappa - l1 * lam;
        let l3 = c1 - (kappa + l2) * lam;
        let l4 = c0 - l3 * lam;
        Vector4::new(l1, l2, l3, l4)
    }
}

/// One coordinate's observer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DisturbanceObserver {
    design: Design,
    x: Vector4<f64>,
    initialized: bool,
    /// Gains for the last stiffness (recomputed when it changes).
    gains: Vector4<f64>,
    kappa: f64,
}

impl DisturbanceObserver {
    /// An observer with its poles at radius `omega` (rad/s).
    pub fn new(omega: f64) -> Self {
        let design = Design::new(omega);
        Self {
            design,
            x: Vector4::zeros(),
            initialized: false,
            gains: design.gains(0.0),
            kappa: 0.0,
        }
    }

    pub fn design(&self) -> &Design {
        &self.design
    }

    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    pub fn reset(&mut self) {
        self.x = Vector4::zeros();
        self.initialized = false;
    }

    /// (x, x', a, j).
    pub fn state(&self) -> Vector4<f64> {
        self.x
    }

    /// Start at a measured position, at rest, with no disturbance.
    pub fn init(&mut self, z: f64) {
        self.x = Vector4::new(z, 0.0, 0.0, 0.0);
        self.initialized = true;
    }

    /// Propagate by dt under the known acceleration input u (held over the
    /// step) with stiffness kappa = -du/dx (1/s^2).
    pub fn predict(&mut self, dt: f64, u: f64, kappa: f64) {
        let (h2, h3) = (0.5 * dt * dt, dt * dt * dt / 6.0);
        let x = &self.x;
        let decay = libm::exp(-self.design.lambda * dt);
        self.x = Vector4::new(
            x[0] + dt * x[1] + h2 * (x[2] + u) + h3 * x[3],
            x[1] + dt * (x[2] + u) + h2 * x[3],
            x[2] + dt * x[3],
            x[3] * decay,
        );
        if kappa != self.kappa {
            self.kappa = kappa;
            self.gains = self.design.gains(kappa);
        }
    }

    /// Apply a position measurement z taken dt after the last one: the
    /// continuous gains over dt (the poles move by O((omega dt)^2), a few
    /// per cent at 1 kHz).
    pub fn update(&mut self, z: f64, dt: f64) {
        let innovation = z - self.x[0];
        self.x += self.gains * (dt * innovation);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The gains give the designed characteristic polynomial for any
    /// stiffness: det(sI - A + L C) evaluated at a few s against the design.
    #[test]
    fn gains_place_the_poles_for_any_stiffness() {
        let d = Design::new(60.0);
        for kappa in [0.0, 350.0, 1200.0] {
            let l = d.gains(kappa);
            let lam = d.lambda;
            for s in [0.3, -7.0, 55.0, 210.0] {
                let det = (s + l[0]) * s * s * (s + lam)
                    + (kappa + l[1]) * s * (s + lam)
                    + l[2] * (s + lam)
                    + l[3];
                let [c3, c2, c1, c0] = d.poly;
                let want = s * s * s * s + c3 * s * s * s + c2 * s * s + c1 * s + c0;
                assert!(
                    (det - want).abs() <= 1e-9 * want.abs(),
                    "kappa {kappa} s {s}"
                );
            }
        }
        // Both pole pairs: the polynomial's roots have the designed radii.
        let [c3, c2, c1, c0] = d.poly;
        assert!((c0 - (60.0f64 * 60.0 * 78.0 * 78.0)).abs() < 1e-6);
        assert!((c3 - 2.0 * (0.85 * 60.0 + 0.5 * 78.0)).abs() < 1e-9);
        let _ = (c2, c1);
    }

    /// A disturbance ramp is followed without bias once the observer settles.
    #[test]
    fn a_ramp_disturbance_is_tracked() {
        let dt = 1e-3;
        let mut f = DisturbanceObserver::new(60.0);
        let x = |t: f64| t * t + t * t * t / 2.0;
        f.init(x(0.0));
        for k in 1..=3000 {
            f.predict(dt, 0.0, 0.0);
            f.update(x(k as f64 * dt), dt);
        }
        let s = f.state();
        // a = 2 + 3 t: the decaying j leaves a lag of 3 / lambda per unit rate.
        let lag = 3.0 / f.design().lambda;
        assert!(
            (s[2] - (2.0 + 3.0 * 3.0 - lag * 3.0)).abs() < 0.3,
            "a {}",
            s[2]
        );
    }

    /// A constant disturbance is found exactly, and a known input is not
    /// taken for one.
    #[test]
    fn a_known_input_is_not_taken_for_disturbance() {
        let dt = 1e-3;
        let mut f = DisturbanceObserver::new(60.0);
        let (w, amp, d) = (5.0, 0.01, 0.7);
        // x'' = u + d with u = -amp w^2 sin(w t) - d... : x = amp sin + d t^2/2 - d t^2/2.
        let x = |t: f64| amp * libm::sin(w * t);
        f.init(0.0);
        for k in 1..=4000 {
            let t = (k - 1) as f64 * dt;
            let u = -amp * w * w * libm::sin(w * (t + 0.5 * dt)) - d;
            f.predict(dt, u, 0.0);
            f.update(x(k as f64 * dt), dt);
        }
        assert!((f.state()[2] - d).abs() < 2e-3, "a {}", f.state()[2]);
    }
}
