//! The contact-force filter bank of one coordinate (docs/model.md Sec. 8.4).
//!
//! Each member is a Kalman filter with state `(x, x', a, a', a'')`: the
//! coordinate, its rate, the acceleration the model does not explain
//! (`a = (M^-1 tau_c)_i`) and two of a's derivatives, with a''' white of
//! intensity `q_c`. The model gives the rest of the acceleration as a known
//! input u with stiffness kappa = -du/dx: `x'' = u + a`. A chain of
//! integrators observed through its first state makes a Kalman filter whose
//! poles lie on a Butterworth pattern of radius
//! `omega = (q_c / (r dt))^(1 / 10)`, r the pose variance: each member is a
//! fifth-order low-pass on the force, flat below omega and falling as
//! omega^5 beyond, which is how a least-error estimator of a band-limited
//! force behaves.
//!
//! A force's band is not known in advance (a slow pull, a 3 Hz random
//! force, a clonus burst at 7 Hz), so the members span bandwidths from one
//! to tens of Hz and are weighted by their likelihood: the probability of
//! each member's innovations, forgotten over `memory` seconds so that the
//! weights follow a force whose band changes. The estimate is the weighted
//! mean; its variance the weighted variance plus the spread of the means.
//! Fixed size, no allocation.
use nalgebra::{SMatrix, SVector};

/// States per member: x, x', a, a', a''.
pub const DIM: usize = 5;
/// Members of the bank.
pub const MEMBERS: usize = 6;

/// Variances of q' .. a'' at a (re)start ((rad/s^i)^2; the first entry,
/// q's, is the measurement's).
const INIT_VARIANCE: [f64; DIM] = [0.0, 1.0, 1e2, 1e4, 1e6];
/// Largest |kappa| dt^2 the transition takes.
const KAPPA_DT2_MAX: f64 = 0.1;
/// An innovation of this many standard deviations is no noise: the pose
/// jumped (a sensor that stuck and let go) or the member diverged.
const DIVERGED: f64 = 30.0;

type Vec5 = SVector<f64, DIM>;
type Mat5 = SMatrix<f64, DIM, DIM>;

/// The bank's settings, shared by both coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BankDesign {
    /// Each member's bandwidth (Hz), increasing.
    pub bandwidth_hz: [f64; MEMBERS],
    /// The pose variance each member's intensity is made for (rad^2).
    pub pose_variance: f64,
    /// The nominal sample period the intensities refer to (s).
    pub nominal_dt: f64,
    /// Time constant of the likelihood's forgetting (s).
    pub memory: f64,
    /// Least weight a member keeps, so that it can take over when the force
    /// changes.
    pub floor: f64,
}

impl BankDesign {
    /// a''' intensity of a member of bandwidth `hz` (Sec. 8.4):
    /// q_c = r dt omega^10.
    pub fn intensity(&self, hz: f64) -> f64 {
        let w = 2.0 * core::f64::consts::PI * hz;
        self.pose_variance * self.nominal_dt * libm::pow(w, 2.0 * DIM as f64)
    }
}

/// One member: a Kalman filter on the integrator chain, its states scaled
/// by its own radius (state i is the i-th derivative over omega^i), so that
/// the covariance's entries are all of the order of r and the updates keep
/// their precision (unscaled, they would span 17 decades).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Member {
    x: Vec5,
    p: Mat5,
    /// The radius (rad/s).
    omega: f64,
    /// The scaled intensity q_c / omega^8 (unit of r per second).
    q_c: f64,
    /// Forgotten log-likelihood of the innovations.
    log_l: f64,
    /// e^(A dt) and the unit-intensity noise, scaled, for `dt`.
    transition: Mat5,
    noise: Mat5,
    dt: f64,
}

/// e^(A dt) of the integrator chain scaled by omega: entry (i, j) is
/// (omega dt)^(j-i) / (j-i)!.
fn chain_transition(h: f64) -> Mat5 {
    let mut f = Mat5::identity();
    for i in 0..DIM {
        let mut c = 1.0;
        for j in i + 1..DIM {
            c *= h / (j - i) as f64;
            f[(i, j)] = c;
        }
    }
    f
}

/// The chain's process noise over dt for a unit intensity at its last state:
/// Q_ij = dt^(2D-1-i-j) / ((2D-1-i-j) (D-1-i)! (D-1-j)!), here with
/// h = omega dt and over omega^(i+j) for the scaled states, in units of
/// dt / omega^(2D-2) (the caller multiplies by the scaled intensity).
fn chain_noise(h: f64, dt: f64) -> Mat5 {
    let fact = [1.0, 1.0, 2.0, 6.0, 24.0];
    // h^0 .. h^(2D-2) by products: dt jitters, so this runs every sample.
    let mut pow = [1.0; 2 * DIM - 1];
    for k in 1..pow.len() {
        pow[k] = pow[k - 1] * h;
    }
    let mut q = Mat5::zeros();
    for i in 0..DIM {
        for j in 0..DIM {
            let n = 2 * DIM - 1 - i - j;
            q[(i, j)] = dt * pow[n - 1] / (n as f64 * fact[DIM - 1 - i] * fact[DIM - 1 - j]);
        }
    }
    q
}

/// F P F^T + q_c Q for F = T + f00 e0 e0^T + f10 e1 e0^T, T the chain's
/// upper-triangular transition: the triangle written out and only the upper
/// half of the symmetric result computed (about a third of the dense
/// products' work; the tests check it against them).
#[inline]
fn propagate_covariance(t: &Mat5, f00: f64, f10: f64, p: &Mat5, q: &Mat5, q_c: f64) -> Mat5 {
    // Column-major arrays: [c][r] is entry (r, c); fixed bounds, no checks.
    let (t, p, q) = (&t.data.0, &p.data.0, &q.data.0);
    // A = F P: row i of T P, plus the stiffness in rows 0 and 1.
    let mut a = [[0.0; DIM]; DIM];
    for (c, col) in a.iter_mut().enumerate() {
        for (i, v) in col.iter_mut().enumerate() {
            let mut s = 0.0;
            for j in i..DIM {
                s += t[j][i] * p[c][j];
            }
            *v = s;
        }
        col[0] += f00 * p[c][0];
        col[1] += f10 * p[c][0];
    }
    // P' = A F^T, upper half: P'_ik = sum_j A_ij F_kj.
    let mut out = [[0.0; DIM]; DIM];
    for i in 0..DIM {
        for k in i..DIM {
            let mut v = q_c * q[k][i];
            for j in k..DIM {
                v += a[j][i] * t[j][k];
            }
            if k == 0 {
                v += a[0][i] * f00;
            } else if k == 1 {
                v += a[0][i] * f10;
            }
            out[k][i] = v;
            out[i][k] = v;
        }
    }
    Mat5::from_data(nalgebra::ArrayStorage(out))
}

/// Weights from the members' relative likelihoods, each at least `floor`.
fn normalised(l: &[f64; MEMBERS], floor: f64) -> [f64; MEMBERS] {
    let mut w = l.map(|v| v.max(floor));
    let sum: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= sum);
    w
}

/// Both coordinates' banks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ForceBank {
    design: BankDesign,
    members: [[Member; MEMBERS]; 2],
    initialized: bool,
    /// The mixed position of the last [`ForceBank::mixed`] (or the start):
    /// where the model's input u was evaluated.
    mixed_x0: [f64; 2],
}

/// One coordinate's mixed estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BankState {
    /// (x, x', a).
    pub mean: [f64; 3],
    /// Variance of a (1/s^4).
    pub a_variance: f64,
}

impl Member {
    fn new(design: &BankDesign, hz: f64) -> Self {
        let omega = 2.0 * core::f64::consts::PI * hz;
        Self {
            x: Vec5::zeros(),
            p: Mat5::zeros(),
            omega,
            q_c: design.intensity(hz) / libm::pow(omega, (2 * DIM - 2) as f64),
            log_l: 0.0,
            transition: Mat5::identity(),
            noise: Mat5::zeros(),
            dt: f64::NAN,
        }
    }

    /// (x, x', a) unscaled.
    fn motion(&self) -> [f64; 3] {
        let w = self.omega;
        [self.x[0], self.x[1] * w, self.x[2] * w * w]
    }

    fn a_variance(&self) -> f64 {
        let w2 = self.omega * self.omega;
        self.p[(2, 2)] * w2 * w2
    }
}

impl ForceBank {
    pub fn new(design: BankDesign) -> Self {
        let c = core::array::from_fn(|j| Member::new(&design, design.bandwidth_hz[j]));
        Self {
            design,
            members: [c, c],
            initialized: false,
            mixed_x0: [0.0; 2],
        }
    }

    pub fn design(&self) -> &BankDesign {
        &self.design
    }

    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    pub fn reset(&mut self) {
        *self = Self::new(self.design);
    }

    /// Start at a measured pose with the rates, the force and its
    /// derivatives unknown (`INIT_VARIANCE`, rad/s^i squared): a (re)start
    /// may come while the handle moves, and a filter sure of rest would put
    /// the motion into the force.
    pub fn init(&mut self, q: [f64; 2], r: f64) {
        for (c, z) in self.members.iter_mut().zip(q) {
            for m in c.iter_mut() {
                m.x = Vec5::zeros();
                m.x[0] = z;
                // Scaled: state i's variance over omega^(2 i).
                let w2 = m.omega * m.omega;
                let mut scale = 1.0;
                m.p = Mat5::zeros();
                for (i, v) in INIT_VARIANCE.iter().enumerate() {
                    m.p[(i, i)] = if i == 0 { r } else { v / scale };
                    scale *= w2;
                }
                m.log_l = 0.0;
            }
        }
        self.mixed_x0 = q;
        self.initialized = true;
    }

    /// Propagate coordinate `i` by dt under the known acceleration input u
    /// (held over the step) with stiffness kappa = -du/dx. u is the model's
    /// at the mixed estimate; each member takes it at its own position,
    /// u - kappa (x_j - x), or the members below the cables' resonance
    /// would drift apart from the mixture.
    pub fn predict(&mut self, i: usize, dt: f64, u: f64, kappa: f64) {
        // The transition is first order in kappa dt^2, stable while that is
        // small: near the workspace edge M^-1 makes the stiffness unbounded.
        let kappa = kappa.clamp(-KAPPA_DT2_MAX / (dt * dt), KAPPA_DT2_MAX / (dt * dt));
        let h2 = 0.5 * dt * dt;
        let x_mixed = self.mixed_x0[i];
        for m in self.members[i].iter_mut() {
            let u = u - kappa * (m.x[0] - x_mixed);
            let w = m.omega;
            if dt != m.dt {
                m.dt = dt;
                m.transition = chain_transition(w * dt);
                m.noise = chain_noise(w * dt, dt);
            }
            // The mean takes u as input; the covariance's transition also
            // has the stiffness (first order in kappa dt^2, as the mean's
            // input does), scaled.
            let (f00, f10) = (-h2 * kappa, -kappa * dt / w);
            let mut x = m.transition * m.x;
            x[0] += h2 * u;
            x[1] += dt * u / w;
            m.x = x;
            m.p = propagate_covariance(&m.transition, f00, f10, &m.p, &m.noise, m.q_c);
        }
    }

    /// Apply a position measurement z of variance r to coordinate `i`, dt
    /// after the last one; each member's log-likelihood is forgotten over
    /// the design's memory. False, and nothing applied, if every member's
    /// innovation is beyond any noise (`DIVERGED` sd: the pose jumped) or one
    /// is not finite: the caller restarts the bank.
    pub fn update(&mut self, i: usize, z: f64, r: f64, dt: f64) -> bool {
        let keep = libm::exp(-dt / self.design.memory);
        let jumped = self.members[i].iter().all(|m| {
            let nu = z - m.x[0];
            !(nu * nu <= DIVERGED * DIVERGED * (m.p[(0, 0)] + r))
        });
        if jumped {
            return false;
        }
        for m in self.members[i].iter_mut() {
            let s = m.p[(0, 0)] + r;
            let nu = z - m.x[0];
            let k: Vec5 = m.p.column(0) / s;
            m.x += k * nu;
            // P - k P[0, :] = P - P[:, 0] P[0, :] / s: symmetric as P is.
            m.p -= k * m.p.row(0);
            m.log_l = keep * m.log_l - 0.5 * (nu * nu / s + libm::log(s));
        }
        true
    }

    /// The members' weights of coordinate `i`, normalised, each at least the floor.
    pub fn weights(&self, i: usize) -> [f64; MEMBERS] {
        normalised(&self.likelihoods(i), self.design.floor)
    }

    /// e^(L_j - max L) of coordinate `i`'s members.
    fn likelihoods(&self, i: usize) -> [f64; MEMBERS] {
        let c = &self.members[i];
        let best = c.iter().map(|m| m.log_l).fold(f64::NEG_INFINITY, f64::max);
        core::array::from_fn(|j| libm::exp(c[j].log_l - best))
    }

    /// [`ForceBank::state`], kept as the position the next prediction's
    /// input is taken at (the caller evaluates the model there).
    pub fn mixed(&mut self, i: usize) -> BankState {
        let s = self.state(i);
        self.mixed_x0[i] = s.mean[0];
        s
    }

    /// Coordinate `i`'s mixed estimate. Its variance weighs the members by
    /// their likelihood alone: the floor keeps a member ready to take over,
    /// it does not make the estimate that uncertain.
    pub fn state(&self, i: usize) -> BankState {
        let l = self.likelihoods(i);
        let w = normalised(&l, self.design.floor);
        let c = &self.members[i];
        let mut mean = [0.0; 3];
        for (wj, m) in w.iter().zip(c) {
            for (v, x) in mean.iter_mut().zip(m.motion()) {
                *v += wj * x;
            }
        }
        let mut var = 0.0;
        for (wj, m) in normalised(&l, 0.0).iter().zip(c) {
            let d = m.motion()[2] - mean[2];
            var += wj * (m.a_variance() + d * d);
        }
        BankState {
            mean,
            a_variance: var,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn design() -> BankDesign {
        BankDesign {
            bandwidth_hz: [1.0, 2.0, 3.5, 6.0, 10.0, 16.0],
            pose_variance: 9e-8,
            nominal_dt: 1e-3,
            memory: 0.2,
            floor: 1e-3,
        }
    }

    #[test]
    fn chain_noise_is_the_integral_of_the_transition() {
        // Q = int_0^dt e^(A s) b b^T e^(A^T s) ds, b the last unit vector:
        // compare with a fine Riemann sum.
        // Unscaled (omega = 1): h = dt.
        let dt = 0.01;
        let n = 20000;
        let mut q = Mat5::zeros();
        for k in 0..n {
            let s = (k as f64 + 0.5) * dt / n as f64;
            let col: Vec5 = chain_transition(s).column(DIM - 1).into();
            q += col * col.transpose() * (dt / n as f64);
        }
        let exact = chain_noise(dt, dt);
        for (a, b) in q.iter().zip(exact.iter()) {
            assert!(
                (a - b).abs() <= 1e-6 * b.abs().max(1e-30),
                "{a} against {b}"
            );
        }
    }

    #[test]
    fn the_structured_covariance_step_is_the_dense_one() {
        let t = chain_transition(0.3);
        let mut s = 3u64;
        let mut l = Mat5::zeros();
        for v in l.iter_mut() {
            *v = crate::test_uniform(&mut s, -1.0, 1.0);
        }
        let p = l * l.transpose();
        let q = chain_noise(0.3, 1e-3);
        let (f00, f10) = (-0.01, -0.2);
        let mut f = t;
        f[(0, 0)] += f00;
        f[(1, 0)] += f10;
        let dense = f * p * f.transpose() + q * 2.5;
        let fast = propagate_covariance(&t, f00, f10, &p, &q, 2.5);
        for (a, b) in fast.iter().zip(dense.iter()) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{a} against {b}");
        }
    }

    #[test]
    fn a_constant_acceleration_is_found_by_every_member() {
        let mut b = ForceBank::new(design());
        let dt = 1e-3;
        b.init([0.0, 0.0], 9e-8);
        for k in 1..=3000 {
            let t = k as f64 * dt;
            for i in 0..2 {
                b.predict(i, dt, 0.0, 0.0);
                b.update(i, i as f64 + 0.5 * 2.0 * t * t - i as f64, 9e-8, dt);
            }
        }
        let s = b.state(0);
        assert!((s.mean[2] - 2.0).abs() < 0.05, "{:?}", s);
        assert!(s.a_variance.is_finite() && s.a_variance > 0.0);
    }

    #[test]
    fn an_innovation_beyond_any_noise_is_reported_and_not_applied() {
        let mut b = ForceBank::new(design());
        b.init([0.0, 0.0], 9e-8);
        b.predict(0, 1e-3, 0.0, 0.0);
        let before = b.state(0);
        assert!(!b.update(0, 10.0, 9e-8, 1e-3));
        assert_eq!(b.state(0).mean, before.mean);
        assert!(!b.update(0, f64::NAN, 9e-8, 1e-3));
        assert!(b.update(0, 1e-4, 9e-8, 1e-3));
        // A stiffness beyond what one step can integrate is bounded.
        b.predict(0, 1e-3, 0.0, 1e12);
        assert!(b.state(0).mean.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn the_weights_follow_the_force_band() {
        // A 12 Hz acceleration is followed by the wide members: the narrowest
        // ends with the least weight.
        let mut b = ForceBank::new(design());
        let dt = 1e-3;
        b.init([0.0, 0.0], 9e-8);
        let w = 2.0 * core::f64::consts::PI * 12.0;
        for k in 1..=4000 {
            let t = k as f64 * dt;
            b.predict(0, dt, 0.0, 0.0);
            b.update(0, -5.0 * libm::sin(w * t) / (w * w), 9e-8, dt);
        }
        let wts = b.weights(0);
        assert!(wts[0] < wts[MEMBERS - 1], "{wts:?}");
    }
}
