//! SEA dynamics: tensions and slack, F_Tr, the corrected Eq. 12 by virtual
//! work, and the motor model both ways.
use nalgebra::{Vector2, Vector3};
use uhp_dyn::*;
use uhp_kin::{cable_directions, spring_elongation, x_tr_from_q, KinError, Params};

#[test]
fn tensions_pretension_and_slack() {
    let p = Params::default();
    let (t, slack) = tensions(&p, &[0.0, 0.01, -0.03, -0.05]);
    assert_eq!(t[0], 120.0);
    assert!((t[1] - 160.0).abs() < 1e-12);
    assert_eq!((t[2], t[3]), (0.0, 0.0));
    assert_eq!(slack, [false, false, true, true]);
    // At equilibrium with pretension F_Tr is zero.
    let (t0, _) = tensions(&p, &[0.0; 4]);
    assert!(transmission_force(&p, &Vector3::zeros(), &t0).norm() < 1e-12);
}

/// Virtual work: F_Tr and tau_S are the derivatives of the spring energy
/// sum 1/2 k (n0 + d)^2 with respect to x_Tr and q_m (with the sign that makes
/// F_Tr the force on the pantograph and tau_S the load on the drum).
#[test]
fn forces_are_gradients_of_the_spring_energy() {
    let p = Params::default();
    let energy = |x: &Vector3<f64>, qm: &Vector2<f64>| {
        let d = spring_elongation(&p, x, qm);
        (0..4)
            .map(|i| 0.5 * p.k_s[i] * (p.n0[i] + d[i]).powi(2))
            .sum::<f64>()
    };
    for (q, qm) in [
        (Vector2::new(0.1, -0.05), Vector2::new(0.2, 0.1)),
        (Vector2::new(-0.2, 0.1), Vector2::new(-0.1, -0.3)),
    ] {
        let x = x_tr_from_q(&p, &q);
        let d = spring_elongation(&p, &x, &qm);
        let (t, slack) = tensions(&p, &d);
        assert_eq!(slack, [false; 4]);
        let f = transmission_force(&p, &x, &t);
        let tau = spring_torques(&p, &t);
        let h = 1e-7;
        for i in 0..3 {
            let mut e = Vector3::zeros();
            e[i] = h;
            let g = (energy(&(x + e), &qm) - energy(&(x - e), &qm)) / (2.0 * h);
            assert!(
                (f[i] + g).abs() < 1e-5,
                "F_Tr[{i}] {} vs -dE/dx {}",
                f[i],
                -g
            );
        }
        for j in 0..2 {
            let mut e = Vector2::zeros();
            e[j] = h;
            let g = (energy(&x, &(qm + e)) - energy(&x, &(qm - e))) / (2.0 * h);
            assert!(
                (tau[j] - g).abs() < 1e-5,
                "tau_S[{j}] {} vs dE/dq_m {}",
                tau[j],
                g
            );
        }
        let u = cable_directions(&p, &x);
        assert!((u[0].norm() - 1.0).abs() < 1e-15);
    }
}

#[test]
fn motor_model_both_ways_and_the_virtual_sensor() {
    let p = Params::default();
    let x = x_tr_from_q(&p, &Vector2::new(0.05, -0.08));
    let qm = Vector2::new(0.3, -0.2);
    let qd_m = Vector2::new(0.4, -0.001);
    let qdd_m = Vector2::new(2.0, 5.0);
    let d = spring_elongation(&p, &x, &qm);
    let (t, _) = tensions(&p, &d);
    let tau_s = spring_torques(&p, &t);
    let tau_m = motor_torque(&p, &qd_m, &qdd_m, &tau_s);
    let back = spring_torque_from_motor(&p, &tau_m, &qd_m, &qdd_m);
    assert!((back - tau_s).norm() < 1e-12);
    let pred = elongation_from_motor_torque(&p, &x, &tau_m, &qd_m, &qdd_m).unwrap();
    assert!(
        (pred[0] - d[0]).abs() < 1e-12 && (pred[1] - d[1]).abs() < 1e-12,
        "{pred:?} vs {d:?}"
    );
    // The Coulomb term flips at a velocity reversal: +-F_c / (r (k_A + k_C)) = 2.2 mm.
    let flip = |v: f64| {
        elongation_from_motor_torque(&p, &x, &tau_m, &Vector2::new(v, 0.0), &qdd_m).unwrap()[0]
    };
    let jump = flip(0.01) - flip(-0.01);
    let expected = 2.0 * p.f_c[0] / (p.r_m[0] * (p.k_s[0] + p.k_s[2]));
    assert!((jump.abs() - expected).abs() < 1e-3 * expected);
    assert!((expected / 2.0 - 2.2e-3).abs() < 0.05e-3);
    assert_eq!(
        elongation_from_motor_torque(&p, &x, &Vector2::new(f64::NAN, 0.0), &qd_m, &qdd_m),
        Err(KinError::NotFinite)
    );
}
