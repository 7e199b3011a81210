//! No NaN and no panic for random finite inputs: every result is a value or
//! a typed error.
use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;
use uhp_kin::*;

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn sea_forward_kinematics_is_total(q1 in -1e3f64..1e3, q2 in -1e3f64..1e3, da in -1.0f64..1.0, db in -1.0f64..1.0) {
        let p = Params::default();
        if let Ok(x) = sea_forward_kinematics(&p, &Vector2::new(q1, q2), &Vector2::new(da, db)) {
            prop_assert!(all_finite(x.as_slice()));
            let q = q_from_x_tr(&p, &x);
            prop_assert!(q.is_ok(), "{:?}", q);
        }
    }

    #[test]
    fn pose_is_total(a in -4.0f64..4.0, b in -4.0f64..4.0, ad in -100.0f64..100.0, bd in -100.0f64..100.0) {
        let p = Params::default();
        let q = Vector2::new(a, b);
        if let Ok(pose) = pose(&p, &q) {
            prop_assert!(all_finite(pose.x_cn.as_slice()) && all_finite(pose.j_cn.as_slice()) && all_finite(pose.j_tr.as_slice()));
            prop_assert!(pose.tilt < p.max_tilt());
            let v = contact_velocity(&p, &q, &Vector2::new(ad, bd)).unwrap();
            prop_assert!(all_finite(v.as_slice()));
        } else {
            prop_assert!(tilt(&q) >= p.max_tilt() - 1e-12);
        }
    }

    #[test]
    fn x_tr_functions_are_total(x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0) {
        let p = Params::default();
        let v = Vector3::new(x, y, z);
        for vals in [x_cn_from_x_tr(&p, &v).map(|v| v.as_slice().to_vec()), jacobian_x(&p, &v).map(|m| m.as_slice().to_vec()), slider_d1(&p, &v).map(|d| vec![d])].into_iter().flatten() {
            prop_assert!(all_finite(&vals));
        }
        let l = cable_lengths(&p, &v);
        prop_assert!(all_finite(&l));
    }

    #[test]
    fn inclinometer_is_total(r in -10.0f64..10.0, pt in -10.0f64..10.0) {
        let q = q_from_inclinometer(&Vector2::new(r, pt)).unwrap();
        prop_assert!(all_finite(q.as_slice()));
    }
}
