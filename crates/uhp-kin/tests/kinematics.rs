//! Kinematics against finite differences, round trips, the paper's equations
//! and the numbers of docs/model.md.
use nalgebra::{Matrix3x2, Vector2, Vector3};
use uhp_kin::pantograph::x_cn_eq14;
use uhp_kin::*;

const DEG: f64 = core::f64::consts::PI / 180.0;

/// q over the workspace: tilts up to 17 deg in every direction.
fn grid() -> Vec<Vector2<f64>> {
    let p = Params::default();
    let mut out = vec![];
    for i in 0..=12 {
        for j in 0..=12 {
            let q = Vector2::new(
                (-17.0 + i as f64 * 34.0 / 12.0) * DEG,
                (-17.0 + j as f64 * 34.0 / 12.0) * DEG,
            );
            if tilt(&q) < p.max_tilt() - 0.3 * DEG {
                out.push(q);
            }
        }
    }
    assert!(out.len() > 100);
    out
}

fn rel_err(a: f64, b: f64, scale: f64) -> f64 {
    (a - b).abs() / scale.max(1e-12)
}

#[test]
fn equilibrium() {
    let p = Params::default();
    let pose = pose(&p, &Vector2::zeros()).unwrap();
    assert!(pose.d1.abs() < 1e-15, "d1 = {}", pose.d1);
    assert!(
        (pose.x_cn - Vector3::new(0.0, 0.0, 0.574)).norm() < 1e-12,
        "{:?}",
        pose.x_cn
    );
    assert!((pose.p_f - Vector3::new(0.0, 0.0, p.l5)).norm() < 1e-12);
    assert!(pose.x_tr.norm() < 1e-15);
    assert!(!pose.near_singular);
    let x = sea_forward_kinematics(&p, &Vector2::zeros(), &Vector2::zeros()).unwrap();
    assert!(x.norm() < 1e-15);
}

#[test]
fn workspace_edge() {
    let p = Params::default();
    let edge = p.max_tilt();
    assert!((edge / DEG - 17.77).abs() < 0.01, "edge {} deg", edge / DEG);
    assert!((p.max_z_tr() - 8.58e-3).abs() < 0.01e-3);
    for dir in [0.0, 30.0, 45.0, 90.0, 200.0] {
        let (s, c) = (dir * DEG).sin_cos();
        // Tilt theta along direction dir: choose (alpha, beta) with that tilt.
        let q_at = |theta: f64| {
            // u_a = (sin b, -sin a cos b, cos a cos b) = (sin t c, sin t s, cos t)
            let u = Vector3::new(theta.sin() * c, theta.sin() * s, theta.cos());
            Vector2::new((-u.y).atan2(u.z), u.x.asin())
        };
        let past = q_at(edge + 1e-6);
        assert_eq!(pose(&p, &past).unwrap_err(), KinError::OutOfWorkspace);
        assert_eq!(
            x_cn_from_q(&p, &past).unwrap_err(),
            KinError::OutOfWorkspace
        );
        let x = x_tr_from_q(&p, &past);
        assert_eq!(q_from_x_tr(&p, &x).unwrap_err(), KinError::OutOfWorkspace);
        let near = q_at(edge - 1e-4);
        let ok = pose(&p, &near).unwrap();
        assert!(ok.near_singular);
        let inside = q_at(edge - p.near_singular_margin - 1e-3);
        assert!(!pose(&p, &inside).unwrap().near_singular);
    }
}

/// Condition numbers quoted in docs/model.md Sec. 4.
#[test]
fn condition_numbers_match_the_spec() {
    let p = Params::default();
    let cond = |m: &nalgebra::DMatrix<f64>| {
        let sv = m.clone().svd(false, false).singular_values;
        sv.max() / sv.min()
    };
    let q_tilt = |theta: f64| Vector2::new(0.0, -theta);
    let jcn = |q: Vector2<f64>| {
        nalgebra::DMatrix::from_column_slice(3, 2, pose(&p, &q).unwrap().j_cn.as_slice())
    };
    let jx = |q: Vector2<f64>| {
        nalgebra::DMatrix::from_column_slice(
            3,
            3,
            jacobian_x(&p, &x_tr_from_q(&p, &q)).unwrap().as_slice(),
        )
    };
    assert!((cond(&jcn(Vector2::zeros())) - 1.0).abs() < 0.01);
    let c15 = cond(&jcn(q_tilt(15.0 * DEG)));
    assert!((1.85..=2.0).contains(&c15), "cond J_Cn at 15 deg {c15}");
    let c177 = cond(&jcn(q_tilt(17.7 * DEG)));
    assert!(
        (11.5..=12.6).contains(&c177),
        "cond J_Cn at 17.7 deg {c177}"
    );
    let x0 = cond(&jx(Vector2::zeros()));
    assert!((x0 - 2.28).abs() < 0.01, "cond J_x at 0: {x0}");
    let x15 = cond(&jx(q_tilt(15.0 * DEG)));
    assert!((x15 - 5.51).abs() < 0.05, "cond J_x at 15: {x15}");
    let x177 = cond(&jx(q_tilt(17.7 * DEG)));
    assert!((x177 - 39.6).abs() < 0.5, "cond J_x at 17.7: {x177}");
}

#[test]
fn q_x_tr_round_trip() {
    let p = Params::default();
    for q in grid() {
        let x = x_tr_from_q(&p, &q);
        let q2 = q_from_x_tr(&p, &x).unwrap();
        assert!((q - q2).norm() < 1e-12, "{q:?} -> {q2:?}");
        assert!((x_tr_from_q(&p, &q2) - x).norm() < 1e-9);
    }
}

#[test]
fn sea_forward_inverse_round_trip() {
    let p = Params::default();
    for q in grid() {
        for q_m in [
            Vector2::new(0.0, 0.0),
            Vector2::new(0.7, -0.4),
            Vector2::new(-1.3, 2.1),
        ] {
            let x = x_tr_from_q(&p, &q);
            let d = sea_inverse_kinematics(&p, &x, &q_m);
            let x2 = sea_forward_kinematics(&p, &q_m, &d).unwrap();
            assert!(
                (x - x2).norm() < 1e-9,
                "q {q:?} q_m {q_m:?}: {x:?} vs {x2:?}"
            );
            let e = spring_elongation(&p, &x, &q_m);
            assert_eq!([e[0], e[1]], [d[0], d[1]]);
        }
    }
}

#[test]
fn lower_springs_have_the_corrected_sign() {
    // Winding drum 1 at x_Tr = 0 stretches S_A and relaxes S_C by the same amount.
    let p = Params::default();
    let e = spring_elongation(&p, &Vector3::zeros(), &Vector2::new(0.1, 0.0));
    assert!((e[0] - p.r_m[0] * 0.1).abs() < 1e-15);
    assert!((e[2] + p.r_m[0] * 0.1).abs() < 1e-15);
    assert_eq!(e[1], 0.0);
    assert_eq!(e[3], 0.0);
}

#[test]
fn sea_forward_kinematics_errors() {
    let p = Params::default();
    assert_eq!(
        sea_forward_kinematics(&p, &Vector2::new(f64::NAN, 0.0), &Vector2::zeros()).unwrap_err(),
        KinError::NotFinite
    );
    // Cable lengths that cannot meet the sphere.
    assert_eq!(
        sea_forward_kinematics(&p, &Vector2::zeros(), &Vector2::new(0.5, 0.5)).unwrap_err(),
        KinError::NoRealRoot
    );
    assert_eq!(
        sea_forward_kinematics(&p, &Vector2::zeros(), &Vector2::new(-1.0, 0.0)).unwrap_err(),
        KinError::InvalidCableLength
    );
    // A pose just past the edge, measured consistently, is out of the workspace.
    let q = Vector2::new(0.0, -(p.max_tilt() + 0.2 * DEG));
    let x = x_tr_from_q(&p, &q);
    let d = sea_inverse_kinematics(&p, &x, &Vector2::zeros());
    assert_eq!(
        sea_forward_kinematics(&p, &Vector2::zeros(), &d).unwrap_err(),
        KinError::OutOfWorkspace
    );
    assert_eq!(
        q_from_x_tr(&p, &Vector3::new(0.01, 0.0, 0.0)).unwrap_err(),
        KinError::OffSphere
    );
}

/// Eq. 14 (with Eq. 16) against the geometric construction of docs/model.md Sec. 4.
#[test]
fn eq14_matches_the_geometric_construction() {
    let p = Params::default();
    for q in grid() {
        let x = x_tr_from_q(&p, &q);
        let a = x_cn_from_x_tr(&p, &x).unwrap();
        let b = x_cn_from_q(&p, &q).unwrap();
        assert!((a - b).norm() < 1e-12, "{a:?} vs {b:?}");
        // |P_G P_F| = l6 and P_Cn on the line P_G P_F at l8.
        let pose = pose(&p, &q).unwrap();
        let pg = Vector3::new(0.0, 0.0, p.l3 + p.l10);
        assert!(((pose.p_f - pg).norm() - p.l6).abs() < 1e-12);
        assert!(((pose.x_cn - pg).norm() - p.l8).abs() < 1e-12);
        assert!((slider_d1(&p, &x).unwrap() - pose.d1).abs() < 1e-12);
    }
}

fn fd_check(
    analytic: &Matrix3x2<f64>,
    f: impl Fn(&Vector2<f64>) -> Vector3<f64>,
    q: &Vector2<f64>,
) {
    let h = 1e-6;
    let scale = analytic.amax();
    for j in 0..2 {
        let mut e = Vector2::zeros();
        e[j] = h;
        let col = (f(&(q + e)) - f(&(q - e))) / (2.0 * h);
        for i in 0..3 {
            let r = rel_err(analytic[(i, j)], col[i], scale);
            assert!(
                r < 1e-6,
                "q {q:?} ({i},{j}): {} vs {} rel {r}",
                analytic[(i, j)],
                col[i]
            );
        }
    }
}

#[test]
fn jacobians_against_central_differences() {
    let p = Params::default();
    for q in grid() {
        let pose = pose(&p, &q).unwrap();
        fd_check(&pose.j_tr, |q| x_tr_from_q(&p, q), &q);
        fd_check(&pose.j_cn, |q| x_cn_from_q(&p, q).unwrap(), &q);
        // J_x in all three components of x_Tr (Eq. 17).
        let x = x_tr_from_q(&p, &q);
        let jx = jacobian_x(&p, &x).unwrap();
        let h = 1e-7;
        for j in 0..3 {
            let mut e = Vector3::zeros();
            e[j] = h;
            let f = |x: Vector3<f64>| x_cn_eq14(&p, V3::from_na(&x)).unwrap().re();
            let col = (f(x + e) - f(x - e)) / (2.0 * h);
            for i in 0..3 {
                let r = rel_err(jx[(i, j)], col[i], jx.amax());
                assert!(
                    r < 1e-6,
                    "J_x q {q:?} ({i},{j}) {} vs {}",
                    jx[(i, j)],
                    col[i]
                );
            }
        }
        // On the sphere, J_Cn = J_x J_Tr (the chain rule through x_Tr).
        assert!((jx * pose.j_tr - pose.j_cn).amax() < 1e-9 * pose.j_cn.amax());
        let qd = Vector2::new(0.3, -0.2);
        assert!((contact_velocity(&p, &q, &qd).unwrap() - pose.j_cn * qd).norm() < 1e-15);
    }
}

#[test]
fn inclinometer_round_trip_and_offset() {
    for q in grid() {
        let rp = inclinometer_from_q(&q);
        let q2 = q_from_inclinometer(&rp).unwrap();
        assert!((q - q2).norm() < 1e-12);
    }
    // docs/model.md Sec. 4: roll/pitch differ from (alpha, beta) by 0.15 deg at (10, 10).
    let q = Vector2::new(10.0 * DEG, 10.0 * DEG);
    let rp = inclinometer_from_q(&q);
    let diff = (rp - q).amax() / DEG;
    assert!((0.1..0.2).contains(&diff), "{diff}");
    assert_eq!(
        q_from_inclinometer(&Vector2::new(f64::NAN, 0.0)).unwrap_err(),
        KinError::NotFinite
    );
}

#[test]
fn inclinometer_axis_is_the_gimbal_axis_of_its_q() {
    // Beyond the workspace too: every roll and pitch short of 90 deg.
    for i in -17..=17 {
        for j in -17..=17 {
            let rp = Vector2::new(i as f64 * 5.0 * DEG, j as f64 * 5.0 * DEG);
            let (q, u) = q_and_axis_from_inclinometer(&rp).unwrap();
            assert_eq!(
                q,
                q_from_inclinometer(&rp).unwrap(),
                "the same q, bit for bit"
            );
            let (sa, ca) = q[0].sin_cos();
            let (sb, cb) = q[1].sin_cos();
            let want = Vector3::new(sb, -sa * cb, ca * cb);
            assert!((u - want).amax() < 1e-14, "{rp:?}: {u:?} vs {want:?}");
        }
    }
    assert_eq!(
        q_and_axis_from_inclinometer(&Vector2::new(0.0, f64::INFINITY)).unwrap_err(),
        KinError::NotFinite
    );
}

#[test]
fn params_validation() {
    let ok = Params::default();
    assert_eq!(ok.validate(), Ok(()));
    let check = |f: fn(&mut Params), e: ParamError| {
        let mut p = Params::default();
        f(&mut p);
        assert_eq!(p.validate(), Err(e));
        // A model is built only from parameters that pass.
        assert_eq!(Model::new(p), Err(e));
    };
    check(|p| p.l3 = 0.0, ParamError::NotPositive("l3"));
    check(|p| p.m_e2 = -1.0, ParamError::NotPositive("m_e2"));
    check(|p| p.l8 = f64::NAN, ParamError::NotFinite("l8"));
    check(|p| p.l6 = p.l10, ParamError::L6NotBelowL10);
    check(
        |p| p.i_e3.y = 0.0,
        ParamError::InertiaNotPositiveDefinite("i_e3"),
    );
    check(|p| p.i_et.x = 1.0, ParamError::InertiaNotPhysical("i_et"));
    check(|p| p.n0[2] = -0.01, ParamError::Negative("n0[2]"));
    check(|p| p.k_s[1] = 0.0, ParamError::NotPositive("k_s[1]"));
    check(|p| p.f_c[0] = -0.1, ParamError::Negative("f_c[0]"));
    check(|p| p.c_e2 = f64::INFINITY, ParamError::NotFinite("c_e2"));
    check(|p| p.near_singular_margin = 1.0, ParamError::MarginTooLarge);
    check(|p| p.l2 = 0.6, ParamError::L2NotBelowL1);
    check(|p| p.l5 = 5.0, ParamError::L5Inconsistent);
    assert_eq!(ParamError::NotPositive("k_s[1]").key(), "k_s[1]");
    assert_eq!(ParamError::L5Inconsistent.key(), "l5");
}

/// The model's cached constants are the `Params` methods' values bit for
/// bit, and its default is Table 1.
#[test]
fn model_caches_the_derived_constants() {
    let m = Model::default();
    assert_eq!(*m.params(), Params::TABLE1);
    assert_eq!(Model::new(Params::TABLE1), Ok(m));
    let mut p = Params::default();
    p.l6 = 0.25;
    p.near_singular_margin = 0.05;
    for p in [Params::TABLE1, p] {
        let m = Model::new(p).unwrap();
        assert_eq!(m.max_tilt().to_bits(), p.max_tilt().to_bits());
        assert_eq!(m.max_z_tr().to_bits(), p.max_z_tr().to_bits());
        assert_eq!(
            m.near_singular_tilt().to_bits(),
            (p.max_tilt() - p.near_singular_margin).to_bits()
        );
        assert_eq!(m.l6, p.l6);
        assert_eq!(Params::from(m), p);
    }
    assert_eq!(
        Model::try_from(Params {
            l10: 0.1,
            ..Params::TABLE1
        }),
        Err(ParamError::L6NotBelowL10)
    );
}

/// The `_checked` forms with the model's cached edge give the plain forms'
/// results, errors included, up to and beyond the workspace edge.
#[test]
fn checked_kinematics_with_the_model_equal_the_plain_forms() {
    let (p, m) = (Params::default(), Model::default());
    let mut n = 0;
    for i in -12..=12 {
        for j in -12..=12 {
            let q = Vector2::new(i as f64 * 0.03, j as f64 * 0.03);
            let x = x_tr_from_q(&p, &q);
            let q_m = Vector2::new(0.02 * i as f64, -0.01 * j as f64);
            let d = sea_inverse_kinematics(&p, &x, &q_m);
            let plain = sea_forward_kinematics(&p, &q_m, &d);
            let checked =
                sea_forward_kinematics_checked(&m, [q_m[0], q_m[1]], [d[0], d[1]], &mut ())
                    .map(|v| v.na());
            assert_eq!(plain, checked);
            let plain = q_from_x_tr(&p, &x);
            let checked =
                q_from_x_tr_checked(&m, V3::from_na(&x), &mut ()).map(|[a, b]| Vector2::new(a, b));
            assert_eq!(plain, checked);
            n += plain.is_err() as usize;
        }
    }
    assert!(n > 10, "{n} poses beyond the edge");
}

#[test]
fn cable_geometry_is_lengths_and_directions_bit_for_bit() {
    let p = Params::default();
    for q in grid() {
        let x = x_tr_from_q(&p, &q);
        let (l, u) = cable_geometry(&p, &x);
        assert_eq!(l, cable_lengths(&p, &x));
        assert_eq!(u, cable_directions(&p, &x));
        let q_m = Vector2::new(0.4 * q[0], -0.3 * q[1]);
        assert_eq!(
            spring_elongation_from_lengths(&p, &l, &q_m),
            spring_elongation(&p, &x, &q_m)
        );
    }
}

/// The inclinometer path's trigonometry-free forms (x_Tr from the bar's axis,
/// the inclinometer reading from x_Tr) agree with the forms in q to
/// rounding, over and beyond the workspace.
#[test]
fn inclinometer_path_without_trigonometry_of_q() {
    let p = Params::default();
    let deg = core::f64::consts::PI / 180.0;
    for i in -12..=12 {
        for j in -12..=12 {
            let q = Vector2::new(i as f64 * 2.0 * deg, j as f64 * 2.0 * deg);
            let x = x_tr_from_q(&p, &q);
            let (a, b) = (inclinometer_from_x_tr(&p, &x), inclinometer_from_q(&q));
            assert!((a - b).amax() < 1e-14, "{q:?}: {a:?} vs {b:?}");
            let (qi, u) = q_and_axis_from_inclinometer(&b).unwrap();
            let from_axis = x_tr_from_axis(&p, V3::from_na(&u)).re();
            let from_q = x_tr_from_q(&p, &qi);
            assert!(
                (from_axis - from_q).amax() < 1e-15,
                "{q:?}: {from_axis:?} vs {from_q:?}"
            );
            assert!((from_q - x).amax() < 1e-14, "{q:?}: {from_q:?} vs {x:?}");
        }
    }
}
