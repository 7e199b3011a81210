//! Pantograph dynamics: structure (M SPD, dM/dt - 2C skew), agreement with
//! finite differences of the energies, energy conservation, and inverse
//! dynamics of a forward-simulated trajectory.
use nalgebra::{Matrix2, Vector2, Vector3};
use uhp_dyn::*;
use uhp_kin::{pose, tilt, KinError, Params};
use uhp_sim::sim::rk4_step;

const DEG: f64 = core::f64::consts::PI / 180.0;

fn grid() -> Vec<Vector2<f64>> {
    let p = Params::default();
    let mut out = vec![];
    for i in 0..=10 {
        for j in 0..=10 {
            let q = Vector2::new(
                (-17.0 + i as f64 * 3.4) * DEG,
                (-17.0 + j as f64 * 3.4) * DEG,
            );
            if tilt(&q) < p.max_tilt() - 0.3 * DEG {
                out.push(q);
            }
        }
    }
    out
}

fn qds() -> [Vector2<f64>; 3] {
    [
        Vector2::new(0.7, -0.3),
        Vector2::new(-1.5, 2.0),
        Vector2::new(0.0, 0.9),
    ]
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let p = Params::default();
    for q in grid() {
        let m = mass_matrix(&p, &q).unwrap();
        assert_eq!(m[(0, 1)], m[(1, 0)]);
        let ev = m.symmetric_eigenvalues();
        assert!(ev.min() > 0.0, "q {q:?}: eigenvalues {ev:?}");
    }
}

#[test]
fn mass_matrix_equals_twice_kinetic_energy() {
    let p = Params::default();
    for q in grid() {
        let m = mass_matrix(&p, &q).unwrap();
        for qd in qds() {
            let t = kinetic_energy(&p, &q, &qd).unwrap();
            assert!((0.5 * qd.dot(&(m * qd)) - t).abs() < 1e-12 * t.max(1e-9));
        }
    }
}

#[test]
fn mdot_minus_two_c_is_skew_symmetric() {
    let p = Params::default();
    for q in grid() {
        for qd in qds() {
            let terms = dynamics_terms(&p, &q, &qd).unwrap();
            let c = coriolis_matrix(&p, &q, &qd).unwrap();
            let n: Matrix2<f64> = terms.m_dot - c * 2.0;
            let sym = n + n.transpose();
            assert!(
                sym.amax() < 1e-12 * terms.m_dot.amax().max(1e-9),
                "q {q:?}: {sym:?}"
            );
            // C q' is the Coriolis vector.
            assert!((c * qd - terms.c).amax() < 1e-12 * terms.c.amax().max(1e-9));
        }
    }
}

/// Every term of the Lagrangian equation against central differences of the
/// energies: c = d/dt(M) q' - dT/dq, g = dU/dq, dM/dt along q'.
#[test]
fn terms_against_central_differences_of_the_energies() {
    let p = Params::default();
    let h = 1e-6;
    for q in grid() {
        let g = gravity(&p, &q).unwrap();
        for qd in qds() {
            let m_at = |q: Vector2<f64>| mass_matrix(&p, &q).unwrap();
            let mdot = (m_at(q + qd * h) - m_at(q - qd * h)) / (2.0 * h);
            let t_at = |q: Vector2<f64>| kinetic_energy(&p, &q, &qd).unwrap();
            let u_at = |q: Vector2<f64>| potential_energy(&p, &q).unwrap();
            let e = |i: usize| Vector2::from_fn(|k, _| if k == i { h } else { 0.0 });
            let dtdq = Vector2::from_fn(|i, _| (t_at(q + e(i)) - t_at(q - e(i))) / (2.0 * h));
            let dudq = Vector2::from_fn(|i, _| (u_at(q + e(i)) - u_at(q - e(i))) / (2.0 * h));
            let terms = dynamics_terms(&p, &q, &qd).unwrap();
            let c_fd = mdot * qd - dtdq;
            assert!((terms.m_dot - mdot).amax() < 1e-6 * mdot.amax().max(1e-3));
            assert!(
                (terms.c - c_fd).amax() < 1e-6 * c_fd.amax().max(1e-3),
                "q {q:?} qd {qd:?}: {:?} vs {c_fd:?}",
                terms.c
            );
            assert!((g - dudq).amax() < 1e-6 * dudq.amax().max(1e-3));
        }
    }
}

/// The free, frictionless pantograph (no cables, no contact) swings about its
/// stable equilibrium; E = T + U is conserved.
#[test]
fn energy_of_the_free_pantograph_is_conserved() {
    let p = Params::default();
    let mut q = Vector2::new(8.0 * DEG, -5.0 * DEG);
    let mut qd = Vector2::new(0.2, 0.4);
    let energy = |q: &Vector2<f64>, qd: &Vector2<f64>| {
        kinetic_energy(&p, q, qd).unwrap() + potential_energy(&p, q).unwrap()
    };
    let e0 = energy(&q, &qd);
    let u_min = potential_energy(&p, &Vector2::zeros()).unwrap();
    let swing = e0 - u_min; // the energy that moves back and forth
    let h = 1e-3;
    let zero = Vector3::zeros();
    let mut worst: f64 = 0.0;
    for k in 0..10_000 {
        let (q2, qd2) = rk4_step(&q, &qd, k as f64 * h, h, |_, q, qd| {
            forward_dynamics(&p, q, qd, &zero, &zero)
        })
        .unwrap();
        q = q2;
        qd = qd2;
        worst = worst.max((energy(&q, &qd) - e0).abs() / swing);
    }
    assert!(worst < 1e-6, "relative energy drift {worst}");
    assert!(swing > 0.05);
}

/// Forward-simulate with a known contact force, differentiate the sampled
/// trajectory numerically, and recover the force's observable part by inverse
/// dynamics.
#[test]
fn inverse_dynamics_recovers_the_applied_contact_force() {
    let p = Params::default();
    let f_cn = |t: f64| Vector3::new(20.0 * (1.3 * t).sin(), -15.0 * (0.7 * t).cos(), 8.0);
    // Cable-like: a spring toward equilibrium plus a varying pull.
    let f_tr = |t: f64, q: &Vector2<f64>| {
        uhp_kin::x_tr_from_q(&p, q) * -8000.0 + Vector3::new(-10.0 * (0.9 * t).sin(), 12.0, -30.0)
    };
    let h = 1e-4;
    let n = 20_000;
    let mut q = Vector2::new(2.0 * DEG, -3.0 * DEG);
    let mut qd = Vector2::zeros();
    let mut traj = Vec::with_capacity(n + 1);
    traj.push(q);
    for k in 0..n {
        let t = k as f64 * h;
        let (q2, qd2) = rk4_step(&q, &qd, t, h, |t, q, qd| {
            forward_dynamics(&p, q, qd, &f_tr(t, q), &f_cn(t))
        })
        .unwrap();
        q = q2;
        qd = qd2;
        traj.push(q);
    }
    let mut worst: f64 = 0.0;
    for k in (100..n - 100).step_by(97) {
        let t = k as f64 * h;
        let (qm, q0, qp) = (traj[k - 1], traj[k], traj[k + 1]);
        let qd = (qp - qm) / (2.0 * h);
        let qdd = (qp - q0 * 2.0 + qm) / (h * h);
        let tau_c = inverse_dynamics(&p, &q0, &qd, &qdd, &f_tr(t, &q0)).unwrap();
        let j_cn = pose(&p, &q0).unwrap().j_cn;
        let (est, normal) = contact_force_min_norm(&j_cn, &tau_c).unwrap();
        let truth = f_cn_observable(&j_cn, &f_cn(t)).unwrap();
        worst = worst.max((est - truth).norm());
        assert!(
            est.dot(&normal).abs() < 1e-9,
            "the estimate has no unobservable part"
        );
        assert!(j_cn.tr_mul(&normal).amax() < 1e-12);
    }
    assert!(worst < 1e-3, "worst F_Cn error {worst} N");
}

#[test]
fn momentum_observer_tracks_a_constant_contact_force() {
    let p = Params::default();
    let f_cn = Vector3::new(10.0, -6.0, 0.0);
    let f_tr = |q: &Vector2<f64>| -> Vector3<f64> {
        // a spring toward equilibrium keeps the motion bounded
        let x = uhp_kin::x_tr_from_q(&p, q);
        -x * 8000.0
    };
    let h = 1e-4;
    let mut q = Vector2::new(1.0 * DEG, 0.0);
    let mut qd = Vector2::zeros();
    let mut obs = MomentumObserver::new([100.0, 100.0]);
    let mut last = Vector2::zeros();
    for k in 0..20_000 {
        let t = k as f64 * h;
        let terms = dynamics_terms(&p, &q, &qd).unwrap();
        let tau_tr = terms.j_tr.transpose() * f_tr(&q);
        last = obs.step(h, &(terms.m * qd), &tau_tr, &terms.observer_beta());
        let (q2, qd2) = rk4_step(&q, &qd, t, h, |_, q, qd| {
            forward_dynamics(&p, q, qd, &f_tr(q), &f_cn)
        })
        .unwrap();
        q = q2;
        qd = qd2;
    }
    let terms = dynamics_terms(&p, &q, &qd).unwrap();
    let truth = terms.j_cn.transpose() * f_cn;
    assert!(
        (last - truth).norm() < 0.02 * truth.norm(),
        "{last:?} vs {truth:?}"
    );
}

#[test]
fn bad_inputs_are_errors() {
    let p = Params::default();
    let nan = Vector2::new(f64::NAN, 0.0);
    assert_eq!(mass_matrix(&p, &nan).unwrap_err(), KinError::NotFinite);
    assert_eq!(
        coriolis(&p, &Vector2::zeros(), &nan).unwrap_err(),
        KinError::NotFinite
    );
    assert_eq!(
        inverse_dynamics(
            &p,
            &Vector2::zeros(),
            &Vector2::zeros(),
            &nan,
            &Vector3::zeros()
        )
        .unwrap_err(),
        KinError::NotFinite
    );
    assert_eq!(
        forward_dynamics(
            &p,
            &Vector2::zeros(),
            &Vector2::zeros(),
            &Vector3::new(f64::INFINITY, 0.0, 0.0),
            &Vector3::zeros()
        )
        .unwrap_err(),
        KinError::NotFinite
    );
    assert_eq!(
        gravity(&p, &Vector2::new(0.0, 0.4)).unwrap_err(),
        KinError::OutOfWorkspace
    );
}

/// Reference values recomputed independently (positions and rotation
/// matrices, kinetic energy by finite differences) when docs/model.md was
/// written: a regression guard for the whole chain.
#[test]
fn mass_matrix_reference_values() {
    let p = Params::default();
    let m = mass_matrix(&p, &Vector2::zeros()).unwrap();
    assert!(
        (m[(0, 0)] - 0.681562).abs() < 1e-6 && (m[(1, 1)] - 0.612354).abs() < 1e-6,
        "{m:?}"
    );
    assert!(m[(0, 1)].abs() < 1e-12);
    assert!(gravity(&p, &Vector2::zeros()).unwrap().norm() < 1e-12);
}

/// The paper's test 3 both ways: the tangential F_Tr from the SEA side equals
/// the one the pantograph model predicts from the motion and the true F_Cn.
#[test]
fn test3_tangential_f_tr_both_ways_agree() {
    let p = Params::default();
    let q = Vector2::new(0.08, -0.12);
    let qd = Vector2::new(0.4, 0.2);
    let f_tr = Vector3::new(12.0, -7.0, -40.0);
    let f_cn = Vector3::new(-5.0, 9.0, 2.0);
    let terms = dynamics_terms(&p, &q, &qd).unwrap();
    let qdd = terms.acceleration(&f_tr, &f_cn).unwrap();
    let from_sea = f_tr_tangent(&terms.j_tr, &f_tr).unwrap();
    let from_pantograph = f_tr_tangent_from_contact(&terms, &qdd, &f_cn).unwrap();
    assert!(
        (from_sea - from_pantograph).norm() < 1e-9,
        "{from_sea:?} vs {from_pantograph:?}"
    );
    // The tangent part is orthogonal to the sphere's normal at P_Tr.
    let normal = (terms.x_tr - Vector3::new(0.0, 0.0, p.l3)).normalize();
    assert!(from_sea.dot(&normal).abs() < 1e-9);
    assert!(
        (f_tr - from_sea).cross(&normal).norm() < 1e-9,
        "the rest is radial"
    );
}
