//! The contact-force observer of one coordinate (docs/model.md Sec. 8.1).
//!
//! State `(x, x', a, j)`: the coordinate, its rate, the acceleration the
//! model does not explain (`a = (M^-1 tau_c)_i`, the generalized contact
//! force per unit inertia) and a's rate. The model gives the rest of the
//! acceleration as a known input u with stiffness kappa = -du/dx:
//! `x'' = u + a`, `a' = j`, `j' = -lambda j`. With lambda = 0 a force that
//! changes at a steady rate is followed without lag (j carries its rate).
//!
//! The gains are not a Kalman filter's: a Kalman filter's poles follow the
//! plant's own lightly damped cable resonance (about 3 Hz) and the estimated
//! force then peaks near it. Here the four poles of the estimation error are
//! placed on two second-order sections of radius `omega` and `POLE_RATIO
//! omega` ([`Design`]), for the cables' stiffness at this sample, so the
//! error dynamics do not depend on the pose.
//!
//! **The radius follows the force** ([`Adaptation`]): it rests at the base
//! radius, where the noise is least, while the pose innovations average to
//! zero, and rises, up to `max_ratio` times the base, while their running
//! mean stands out of its own noise, which is what a force the observer lags
//! behind looks like. Fixed size, no allocation.
use nalgebra::Vector4;

/// The pole pattern, relative to the radius `omega`: damping of the first
/// and second pole pair, the second pair's radius over the first, and
/// lambda over omega. Chosen, with the adaptation's constants, on the tuning
/// patients of docs/validation.md (uhp-validate's `tune` example).
pub const DAMPING: [f64; 2] = [0.9, 0.5];
pub const POLE_RATIO: f64 = 1.1;
pub const LAMBDA_RATIO: f64 = 0.0;

/// How fast the radius moves toward its target (s), and how steeply the
/// target grows with the lag statistic.
pub const RATE_TIME: f64 = 0.08;
pub const EXPONENT: f64 = 1.5;

/// The bandwidth's adaptation: `omega = base * min(max_ratio, max(1, |m| /
/// (threshold sd_m))^EXPONENT)`, approached with time constant `RATE_TIME`,
/// where m is the innovations' running mean over `window` seconds and sd_m
/// its standard deviation from the measurement noise alone. `max_ratio = 1`
/// keeps the base radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adaptation {
    pub max_ratio: f64,
    /// Time constant of the innovations' running mean (s).
    pub window: f64,
    /// The running mean's level, in its standard deviations, above which
    /// the radius rises.
    pub threshold: f64,
}

impl Adaptation {
    /// No adaptation: the radius stays at the base.
    pub const FIXED: Adaptation = Adaptation {
        max_ratio: 1.0,
        window: 1.0,
        threshold: 1.0,
    };

    /// The radius's target for a running mean `mean` of innovations whose
    /// measurement sd is `sigma`, at sample interval dt.
    fn target_ratio(&self, mean: f64, sigma: f64, dt: f64) -> f64 {
        let sd = sigma * libm::sqrt(dt / (2.0 * self.window));
        let excess = (libm::fabs(mean) / (self.threshold * sd)).max(1.0);
        libm::pow(excess, EXPONENT).min(self.max_ratio)
    }
}

/// The continuous-time characteristic polynomial s^4 + c3 s^3 + c2 s^2 +
/// c1 s + c0 of the estimation error, and lambda, for a radius omega.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Design {
    /// (c3, c2, c1, c0).
    pub poly: [f64; 4],
    pub lambda: f64,
    /// The radius it was made for (rad/s).
    pub omega: f64,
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
            omega,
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
    /// Gains for the last stiffness and radius (recomputed when either changes).
    gains: Vector4<f64>,
    kappa: f64,
    base_omega: f64,
    /// The radius now (rad/s); `design.omega` is the one the gains are for.
    omega: f64,
    adaptation: Adaptation,
    /// Running mean of the innovations.
    mean_innovation: f64,
}

impl DisturbanceObserver {
    /// An observer with its poles at base radius `omega` (rad/s), adapted
    /// as `adaptation` says.
    pub fn new(omega: f64, adaptation: Adaptation) -> Self {
        let design = Design::new(omega);
        Self {
            design,
            x: Vector4::zeros(),
            initialized: false,
            gains: design.gains(0.0),
            kappa: 0.0,
            base_omega: omega,
            omega,
            adaptation,
            mean_innovation: 0.0,
        }
    }

    /// The pole radius in use (rad/s).
    pub fn omega(&self) -> f64 {
        self.omega
    }

    pub fn design(&self) -> &Design {
        &self.design
    }

    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    pub fn reset(&mut self) {
        *self = Self::new(self.base_omega, self.adaptation);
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

    /// Apply a position measurement z (standard deviation sigma) taken dt
    /// after the last one: adapt the radius, then apply the continuous gains
    /// over dt (the poles move by O((omega dt)^2), a few per cent at 1 kHz).
    pub fn update(&mut self, z: f64, sigma: f64, dt: f64) {
        let innovation = z - self.x[0];
        self.adapt(innovation, sigma, dt);
        self.x += self.gains * (dt * innovation);
    }

    /// Move the radius toward the lag statistic's target; new gains once it
    /// has moved by 1 %.
    fn adapt(&mut self, innovation: f64, sigma: f64, dt: f64) {
        let ad = self.adaptation;
        if ad.max_ratio <= 1.0 {
            return;
        }
        self.mean_innovation += (innovation - self.mean_innovation) * (dt / ad.window).min(1.0);
        let target = self.base_omega * ad.target_ratio(self.mean_innovation, sigma, dt);
        self.omega += (target - self.omega) * (dt / RATE_TIME).min(1.0);
        let designed = self.design.omega;
        if libm::fabs(self.omega - designed) > 0.01 * designed {
            self.design = Design::new(self.omega);
            self.gains = self.design.gains(self.kappa);
        }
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
        let w2 = POLE_RATIO * 60.0;
        assert!((c0 - 60.0f64 * 60.0 * w2 * w2).abs() < 1e-6 * c0);
        assert!((c3 - 2.0 * (DAMPING[0] * 60.0 + DAMPING[1] * w2) - d.lambda).abs() < 1e-9);
        let _ = (c2, c1);
    }

    /// A disturbance ramp is followed without lag once the observer
    /// settles (lambda = 0: j holds the ramp's rate).
    #[test]
    fn a_ramp_disturbance_is_tracked() {
        let dt = 1e-3;
        let mut f = DisturbanceObserver::new(60.0, Adaptation::FIXED);
        let x = |t: f64| t * t + t * t * t / 2.0;
        f.init(x(0.0));
        for k in 1..=3000 {
            f.predict(dt, 0.0, 0.0);
            f.update(x(k as f64 * dt), 1e-4, dt);
        }
        let s = f.state();
        // a = 2 + 3 t, j = 3.
        assert!((s[2] - (2.0 + 3.0 * 3.0)).abs() < 0.05, "a {}", s[2]);
        assert!((s[3] - 3.0).abs() < 0.05, "j {}", s[3]);
    }

    const ADAPT: Adaptation = Adaptation {
        max_ratio: 2.5,
        window: 0.025,
        threshold: 2.0,
    };

    /// Measurement noise alone keeps the radius near its base; a jump of
    /// the disturbance raises it, and it comes back once the jump is found.
    #[test]
    fn the_radius_rises_only_while_the_observer_lags() {
        let (dt, sigma, base) = (1e-3, 3e-4, 2.0 * core::f64::consts::PI * 5.5);
        let mut f = DisturbanceObserver::new(base, ADAPT);
        f.init(0.0);
        // Deterministic uniform noise of sd sigma.
        let mut r = 0x9E37_79B9_7F4A_7C15u64;
        let mut noise = || crate::test_uniform(&mut r, -0.5, 0.5) * sigma * libm::sqrt(12.0);
        let mut mean_ratio = 0.0;
        for _ in 0..5000 {
            f.predict(dt, 0.0, 0.0);
            f.update(noise(), sigma, dt);
            mean_ratio += f.omega() / base / 5000.0;
        }
        assert!(
            mean_ratio < 1.1,
            "noise alone: mean radius {mean_ratio} x base"
        );
        // A step of the disturbance: x = d t^2 / 2 from now on.
        let (d, mut peak) = (20.0, 0.0f64);
        for k in 1..=3000 {
            let t = k as f64 * dt;
            f.predict(dt, 0.0, 0.0);
            f.update(0.5 * d * t * t + noise(), sigma, dt);
            peak = peak.max(f.omega() / base);
        }
        assert!(
            peak > 1.5,
            "the step raised the radius only to {peak} x base"
        );
        assert!(
            f.omega() / base < 1.2,
            "after settling: {} x base",
            f.omega() / base
        );
        assert!((f.state()[2] - d).abs() < 1.0, "a {}", f.state()[2]);
        // Whatever the radius did, the gains place the poles at it.
        let g = Design::new(f.design().omega).gains(0.0);
        assert_eq!(g, f.gains);
    }

    /// A constant disturbance is found exactly, and a known input is not
    /// taken for one.
    #[test]
    fn a_known_input_is_not_taken_for_disturbance() {
        let dt = 1e-3;
        let mut f = DisturbanceObserver::new(60.0, ADAPT);
        let (w, amp, d) = (5.0, 0.01, 0.7);
        // x'' = u + d with u = -amp w^2 sin(w t) - d... : x = amp sin + d t^2/2 - d t^2/2.
        let x = |t: f64| amp * libm::sin(w * t);
        f.init(0.0);
        for k in 1..=4000 {
            let t = (k - 1) as f64 * dt;
            let u = -amp * w * w * libm::sin(w * (t + 0.5 * dt)) - d;
            f.predict(dt, u, 0.0);
            f.update(x(k as f64 * dt), 1e-4, dt);
        }
        assert!((f.state()[2] - d).abs() < 2e-3, "a {}", f.state()[2]);
    }
}
