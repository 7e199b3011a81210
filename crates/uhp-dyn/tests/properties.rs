//! Random finite input never panics and never yields an unflagged NaN.
use proptest::prelude::*;
use uhp_dyn::*;
use uhp_kin::Params;

fn opt2(v: (f64, f64), on: bool) -> Option<[f64; 2]> {
    on.then_some([v.0, v.1])
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn estimator_is_total(
        steps in proptest::collection::vec((
            (-20.0f64..20.0, -20.0f64..20.0),
            (-0.08f64..0.08, -0.08f64..0.08),
            ((-2.0f64..2.0, -2.0f64..2.0), any::<bool>()),
            ((-200.0f64..200.0, -200.0f64..200.0), any::<bool>()),
            0.0f64..0.2,
        ), 1..40)
    ) {
        let mut est = Estimator::new(uhp_kin::Model::default(), EstimatorConfig::default()).unwrap();
        let mut t = 0.0;
        for (q_m, d, (incl, has_incl), (tau, has_tau), dt) in steps {
            t += dt;
            let s = Sample { t, q_m: [q_m.0, q_m.1], d_ab: [d.0, d.1], inclinometer: opt2(incl, has_incl), tau_m: opt2(tau, has_tau), f_cn: None };
            let e = est.step(&s);
            let f = e.flags();
            if !f.intersects(Flags::OUT_OF_WORKSPACE | Flags::DYNAMICS_INVALID) {
                let core = e.x_tr.iter().chain(&e.q).chain(&e.qd).chain(&e.qdd).chain(&e.x_cn).chain(&e.f_tr).chain(&e.f_cn).chain(&e.tau_c).chain(&e.f_cn_observer);
                for v in core {
                    prop_assert!(v.is_finite(), "unflagged NaN: {:?}", e);
                }
            }
        }
    }

    #[test]
    fn dynamics_are_total(a in -3.0f64..3.0, b in -3.0f64..3.0, ad in -50.0f64..50.0, bd in -50.0f64..50.0) {
        let p = Params::default();
        let q = nalgebra::Vector2::new(a, b);
        let qd = nalgebra::Vector2::new(ad, bd);
        if let Ok(t) = dynamics_terms(&p, &q, &qd) {
            for v in t.m.iter().chain(t.c.iter()).chain(t.g.iter()).chain(t.j_cn.iter()) {
                prop_assert!(v.is_finite());
            }
        }
    }
}
