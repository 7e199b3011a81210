//! Every public model function, the stateless core of one step and one
//! whole `Estimator` step, one call per iteration over a ring of inputs from
//! a simulated run (so branches and caches see realistic data).
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Vector2, Vector3};
use std::hint::black_box;
use uhp_dyn::{Estimator, EstimatorConfig, MomentumObserver};
use uhp_kin::Params;

mod common;
use common::*;

const RING: usize = 1024;

/// Per-call inputs derived once from the core inputs.
struct Set {
    core: Vec<CoreInput>,
    q: Vec<Vector2<f64>>,
    x_tr: Vec<Vector3<f64>>,
    tension: Vec<[f64; 4]>,
    elong: Vec<[f64; 4]>,
    f_tr: Vec<Vector3<f64>>,
    f_cn: Vec<Vector3<f64>>,
    incl: Vec<Vector2<f64>>,
    out: Vec<CoreOutput>,
}

fn set(p: &Params) -> Set {
    let core = core_inputs(RING);
    let out: Vec<CoreOutput> = core
        .iter()
        .map(|i| stateless_core(p, i).expect("inside the workspace"))
        .collect();
    let x_tr: Vec<_> = out.iter().map(|o| o.x_tr).collect();
    let elong: Vec<_> = core
        .iter()
        .zip(&x_tr)
        .map(|(i, x)| uhp_kin::spring_elongation(p, x, &i.q_m))
        .collect();
    Set {
        q: out.iter().map(|o| o.q).collect(),
        tension: out.iter().map(|o| o.tension).collect(),
        f_tr: out.iter().map(|o| o.f_tr).collect(),
        f_cn: out.iter().map(|o| o.f_cn).collect(),
        incl: out
            .iter()
            .map(|o| uhp_kin::inclinometer_from_q(&o.q))
            .collect(),
        x_tr,
        elong,
        core,
        out,
    }
}

/// Bench `f(k)` for k cycling over the ring.
macro_rules! ring {
    ($c:expr, $name:expr, |$k:ident| $body:expr) => {{
        let mut $k = 0usize;
        $c.bench_function($name, |b| {
            b.iter(|| {
                $k = ($k + 1) & (RING - 1);
                black_box($body)
            })
        });
    }};
}

fn kin(c: &mut Criterion) {
    let p = Params::default();
    let s = set(&p);
    let mut g = c.benchmark_group("kin");
    ring!(g, "sea_forward_kinematics", |k| {
        uhp_kin::sea_forward_kinematics(
            black_box(&p),
            black_box(&s.core[k].q_m),
            black_box(&s.core[k].d_ab),
        )
    });
    ring!(g, "sea_inverse_kinematics", |k| {
        uhp_kin::sea_inverse_kinematics(
            black_box(&p),
            black_box(&s.x_tr[k]),
            black_box(&s.core[k].q_m),
        )
    });
    ring!(g, "cable_lengths", |k| uhp_kin::cable_lengths(
        black_box(&p),
        black_box(&s.x_tr[k])
    ));
    ring!(g, "cable_directions", |k| uhp_kin::cable_directions(
        black_box(&p),
        black_box(&s.x_tr[k])
    ));
    ring!(g, "spring_elongation", |k| uhp_kin::spring_elongation(
        black_box(&p),
        black_box(&s.x_tr[k]),
        black_box(&s.core[k].q_m)
    ));
    ring!(g, "x_tr_from_q", |k| uhp_kin::x_tr_from_q(
        black_box(&p),
        black_box(&s.q[k])
    ));
    ring!(g, "q_from_x_tr", |k| uhp_kin::q_from_x_tr(
        black_box(&p),
        black_box(&s.x_tr[k])
    ));
    ring!(g, "slider_d1", |k| uhp_kin::slider_d1(
        black_box(&p),
        black_box(&s.x_tr[k])
    ));
    ring!(g, "x_cn_from_x_tr", |k| uhp_kin::x_cn_from_x_tr(
        black_box(&p),
        black_box(&s.x_tr[k])
    ));
    ring!(g, "x_cn_from_q", |k| uhp_kin::x_cn_from_q(
        black_box(&p),
        black_box(&s.q[k])
    ));
    ring!(g, "jacobian_x", |k| uhp_kin::jacobian_x(
        black_box(&p),
        black_box(&s.x_tr[k])
    ));
    ring!(g, "pose", |k| uhp_kin::pose(
        black_box(&p),
        black_box(&s.q[k])
    ));
    ring!(g, "contact_velocity", |k| uhp_kin::contact_velocity(
        black_box(&p),
        black_box(&s.q[k]),
        black_box(&s.core[k].qd)
    ));
    ring!(g, "inclinometer_from_q", |k| uhp_kin::inclinometer_from_q(
        black_box(&s.q[k])
    ));
    ring!(g, "q_from_inclinometer", |k| uhp_kin::q_from_inclinometer(
        black_box(&s.incl[k])
    ));
    ring!(g, "tilt", |k| uhp_kin::tilt(black_box(&s.q[k])));
    g.finish();
}

fn dyn_(c: &mut Criterion) {
    let p = Params::default();
    let s = set(&p);
    let terms: Vec<_> = s
        .core
        .iter()
        .zip(&s.q)
        .map(|(i, q)| uhp_dyn::dynamics_terms(&p, q, &i.qd).unwrap())
        .collect();
    let mut g = c.benchmark_group("dyn");
    ring!(g, "tensions", |k| uhp_dyn::tensions(
        black_box(&p),
        black_box(&s.elong[k])
    ));
    ring!(g, "transmission_force", |k| uhp_dyn::transmission_force(
        black_box(&p),
        black_box(&s.x_tr[k]),
        black_box(&s.tension[k])
    ));
    ring!(g, "spring_torques", |k| uhp_dyn::spring_torques(
        black_box(&p),
        black_box(&s.tension[k])
    ));
    ring!(g, "motor_torque", |k| uhp_dyn::motor_torque(
        black_box(&p),
        black_box(&s.core[k].qd),
        black_box(&s.core[k].qdd),
        black_box(&s.core[k].q_m)
    ));
    ring!(g, "spring_torque_from_motor", |k| {
        uhp_dyn::spring_torque_from_motor(
            black_box(&p),
            black_box(&s.core[k].q_m),
            black_box(&s.core[k].qd),
            black_box(&s.core[k].qdd),
        )
    });
    ring!(g, "elongation_from_motor_torque", |k| {
        uhp_dyn::elongation_from_motor_torque(
            black_box(&p),
            black_box(&s.x_tr[k]),
            black_box(&s.core[k].q_m),
            black_box(&s.core[k].qd),
            black_box(&s.core[k].qdd),
        )
    });
    ring!(g, "dynamics_terms", |k| uhp_dyn::dynamics_terms(
        black_box(&p),
        black_box(&s.q[k]),
        black_box(&s.core[k].qd)
    ));
    ring!(g, "mass_matrix", |k| uhp_dyn::mass_matrix(
        black_box(&p),
        black_box(&s.q[k])
    ));
    ring!(g, "mass_matrix_derivative", |k| {
        uhp_dyn::mass_matrix_derivative(black_box(&p), black_box(&s.q[k]))
    });
    ring!(g, "coriolis", |k| uhp_dyn::coriolis(
        black_box(&p),
        black_box(&s.q[k]),
        black_box(&s.core[k].qd)
    ));
    ring!(g, "coriolis_matrix", |k| uhp_dyn::coriolis_matrix(
        black_box(&p),
        black_box(&s.q[k]),
        black_box(&s.core[k].qd)
    ));
    ring!(g, "gravity", |k| uhp_dyn::gravity(
        black_box(&p),
        black_box(&s.q[k])
    ));
    ring!(g, "kinetic_energy", |k| uhp_dyn::kinetic_energy(
        black_box(&p),
        black_box(&s.q[k]),
        black_box(&s.core[k].qd)
    ));
    ring!(g, "potential_energy", |k| uhp_dyn::potential_energy(
        black_box(&p),
        black_box(&s.q[k])
    ));
    ring!(g, "inverse_dynamics", |k| uhp_dyn::inverse_dynamics(
        black_box(&p),
        black_box(&s.q[k]),
        black_box(&s.core[k].qd),
        black_box(&s.core[k].qdd),
        black_box(&s.f_tr[k])
    ));
    ring!(g, "forward_dynamics", |k| uhp_dyn::forward_dynamics(
        black_box(&p),
        black_box(&s.q[k]),
        black_box(&s.core[k].qd),
        black_box(&s.f_tr[k]),
        black_box(&s.f_cn[k])
    ));
    ring!(g, "contact_force_min_norm", |k| {
        uhp_dyn::contact_force_min_norm(black_box(&s.out[k].j_cn), black_box(&s.out[k].tau_c))
    });
    ring!(g, "f_tr_tangent", |k| uhp_dyn::f_tr_tangent(
        black_box(&s.out[k].j_tr),
        black_box(&s.f_tr[k])
    ));
    ring!(g, "f_cn_observable", |k| uhp_dyn::f_cn_observable(
        black_box(&s.out[k].j_cn),
        black_box(&s.f_cn[k])
    ));
    ring!(g, "f_tr_tangent_from_contact", |k| {
        uhp_dyn::f_tr_tangent_from_contact(
            black_box(&terms[k]),
            black_box(&s.core[k].qdd),
            black_box(&s.f_cn[k]),
        )
    });
    g.finish();
}

fn step(c: &mut Criterion) {
    let p = Params::default();
    let s = set(&p);
    let mut g = c.benchmark_group("step");
    // The budget's stateless core (benches/common: the public functions in turn).
    ring!(g, "stateless_core", |k| stateless_core(
        black_box(&p),
        black_box(&s.core[k])
    ));

    // The same core as one call (uhp_dyn::ContactForceModel, what the batch
    // API runs): no repeated cable geometry, no gimbal angles.
    let model = uhp_dyn::ContactForceModel::new(uhp_kin::Model::new(p).unwrap());
    ring!(g, "contact_force_estimate", |k| model.estimate(
        black_box(&s.core[k].q_m),
        black_box(&s.core[k].d_ab),
        black_box(&s.core[k].qd),
        black_box(&s.core[k].qdd)
    ));

    // The same core on LANES samples at once (estimate_lanes): the time of
    // one call of LANES samples; per sample it is that / LANES.
    let lane_inputs: Vec<uhp_dyn::ContactForceInput> = s
        .core
        .iter()
        .map(|c| uhp_dyn::ContactForceInput {
            q_m: c.q_m,
            d_ab: c.d_ab,
            qd: c.qd,
            qdd: c.qdd,
        })
        .collect();
    let groups: Vec<[uhp_dyn::ContactForceInput; uhp_dyn::LANES]> = lane_inputs
        .chunks_exact(uhp_dyn::LANES)
        .map(|c| c.try_into().unwrap())
        .collect();
    let mut n = 0usize;
    let mut out = [Err(uhp_kin::KinError::NotFinite); uhp_dyn::LANES];
    g.bench_function("contact_force_estimate_lanes", |b| {
        b.iter(|| {
            n += 1;
            model.estimate_lanes(black_box(&groups[n % groups.len()]), &mut out);
            black_box(&out);
        })
    });

    // One whole Estimator step on the simulated robot's noisy samples.
    let samples = samples(20_000);
    let mut est =
        Estimator::new(uhp_kin::Model::new(p).unwrap(), EstimatorConfig::default()).unwrap();
    let mut n = 0u64;
    g.bench_function("estimator_step", |b| {
        b.iter(|| {
            let mut x = samples[(n % samples.len() as u64) as usize];
            x.t = n as f64 * 1e-3; // time keeps increasing across the ring
            n += 1;
            black_box(est.step(black_box(&x)))
        })
    });
    let mut obs = MomentumObserver::new([150.0, 150.0]);
    ring!(g, "momentum_observer_step", |k| obs.step(
        1e-3,
        black_box(&(s.out[k].m * s.core[k].qd)),
        black_box(&s.out[k].tau_c),
        black_box(&s.out[k].g)
    ));
    g.finish();
}

criterion_group!(benches, kin, dyn_, step);
criterion_main!(benches);
