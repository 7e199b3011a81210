//! `cargo run --release --bin uhp-validate [--short] [--out DIR]`
#[path = "../validation/mod.rs"]
mod validation;

use validation::run::{run_all, Variant};
use validation::scenario;

fn main() {
    let short = std::env::args().any(|a| a == "--short");
    let secs = if short { 4.0 } else { 20.0 };
    let sc = scenario::all(secs);
    let res = run_all(&sc, 2, |d, t, _| eprint!("\r{:5.1} %", 100.0 * d as f64 / t as f64)).unwrap();
    eprintln!();
    if std::env::var("COMPACT").is_ok() {
        let mut line = String::new();
        for r in &res {
            let m = &r.runs.iter().find(|x| x.variant == Variant::ModelAided).unwrap().metrics;
            if r.scenario.id == 2 { line += &format!("s2 dab pot {:.3}/{:.3} true {:.3}/{:.3} | ", m.d_ab_vs_pot.mean*1e3, m.d_ab_vs_pot.max*1e3, m.d_ab_vs_true.mean*1e3, m.d_ab_vs_true.max*1e3); continue; }
            line += &format!("s{} F {:.3} x {:.3}/{:.3} | ", r.scenario.id, m.f_cn.rms, m.x_cn.mean*1e3, m.x_cn.max*1e3);
        }
        println!("{line}");
        return;
    }
    for r in &res {
        println!("== {} {} tilt {:.1} slack {} dropped {}", r.scenario.id, r.scenario.name, r.max_tilt_deg(), r.slack_samples(), r.dropped);
        for run in &r.runs {
            let m = &run.metrics;
            println!(
                "{:22} {:?}: xcn {:.3}/{:.3} mm  dab pot {:.3}/{:.3} true {:.3}/{:.3} mm  ftr sea {:.3} N {:.2}%  pan {:.3} N {:.2}%  paths {:.3} {:.2}%  fcn {:.3} N ({:.1}%)  inv {}",
                run.variant.label(), run.pose,
                m.x_cn.mean * 1e3, m.x_cn.max * 1e3,
                m.d_ab_vs_pot.mean * 1e3, m.d_ab_vs_pot.max * 1e3,
                m.d_ab_vs_true.mean * 1e3, m.d_ab_vs_true.max * 1e3,
                m.f_tr_sea.err.mean, 100.0 * m.f_tr_sea.max_relative(),
                m.f_tr_pantograph.err.mean, 100.0 * m.f_tr_pantograph.max_relative(),
                m.f_tr_paths.err.mean, 100.0 * m.f_tr_paths.max_relative(),
                m.f_cn.rms, m.f_cn_rmse_pct(), m.x_cn.invalid + m.f_cn.invalid
            );
        }
    }
    let _ = Variant::ALL;
    if std::env::var("DIAG").is_ok() { diag(&res); }
    if std::env::var("FLOOR").is_ok() { floor(&res); }
}

#[allow(dead_code)]
fn diag(res: &[validation::run::ScenarioResult]) {
    use validation::plot::*;
    for r in res {
        let t: Vec<f64> = r.truth.iter().map(|x| x.t).collect();
        let ser = |label: &str, c, f: &dyn Fn(usize) -> f64| Series { label: label.into(), color: c, points: (0..t.len()).map(|k| (t[k], f(k))).collect() };
        let ours = &r.runs.iter().find(|x| x.variant == Variant::ModelAided).unwrap().est;
        let ca = &r.runs.iter().find(|x| x.variant == Variant::ConstantAcceleration).unwrap().est;
        let panels = vec![
            Panel { title: "q".into(), y_label: "rad".into(), series: vec![ser("alpha", PALETTE[0], &|k| r.truth[k].q[0]), ser("beta", PALETTE[1], &|k| r.truth[k].q[1])] },
            Panel { title: "qdd".into(), y_label: "rad/s2".into(), series: vec![ser("alpha", PALETTE[0], &|k| r.truth[k].qdd[0]), ser("beta", PALETTE[1], &|k| r.truth[k].qdd[1])] },
            Panel { title: "tau_c true vs ours vs ca".into(), y_label: "Nm".into(), series: vec![ser("true", TRUE_COLOR, &|k| r.truth[k].tau_c[0]), ser("ours", PALETTE[0], &|k| ours[k].tau_c[0]), ser("ca", PALETTE[1], &|k| ca[k].tau_c[0])] },
            Panel { title: "F_Cn obs x".into(), y_label: "N".into(), series: vec![ser("true", TRUE_COLOR, &|k| r.truth[k].f_cn_observable[0]), ser("ours", PALETTE[0], &|k| ours[k].f_cn[0]), ser("ca", PALETTE[1], &|k| ca[k].f_cn[0])] },
            Panel { title: "F_Cn obs x error".into(), y_label: "N".into(), series: vec![ser("ours", PALETTE[0], &|k| ours[k].f_cn[0] - r.truth[k].f_cn_observable[0]), ser("ca", PALETTE[1], &|k| ca[k].f_cn[0]- r.truth[k].f_cn_observable[0])] },
            Panel { title: "q_m".into(), y_label: "rad".into(), series: vec![ser("1", PALETTE[0], &|k| r.truth[k].q_m[0]), ser("2", PALETTE[1], &|k| r.truth[k].q_m[1])] },
        ];
        figure(std::path::Path::new(&format!("/tmp/diag{}.png", r.scenario.id)), r.scenario.name, &panels, 1400).unwrap();
        let plain = &r.runs.iter().find(|x| x.variant == Variant::Plain).unwrap().est;
        let lo = 4000; let hi = 9000;
        let ser2 = |label: &str, c, f: &dyn Fn(usize) -> f64| Series { label: label.into(), color: c, points: (lo..hi.min(t.len())).map(|k| (t[k], f(k))).collect() };
        let panels = vec![
            Panel { title: "dA error vs true (mm)".into(), y_label: "mm".into(), series: vec![ser2("ours", PALETTE[0], &|k| 1e3*(ours[k].d_ab_from_torque[0] - r.truth[k].elongation[0])), ser2("plain", PALETTE[1], &|k| 1e3*(plain[k].d_ab_from_torque[0] - r.truth[k].elongation[0]))] },
            Panel { title: "drum 1 velocity".into(), y_label: "rad/s".into(), series: vec![ser2("true", TRUE_COLOR, &|k| r.truth[k].qd_m[0])] },
            Panel { title: "friction true (tau_m - tau_s - I qdd)".into(), y_label: "Nm".into(), series: vec![ser2("true", TRUE_COLOR, &|k| r.truth[k].tau_m[0] - r.truth[k].tau_s[0] - 0.003615*r.truth[k].qdd_m[0])] },
        ];
        figure(std::path::Path::new(&format!("/tmp/diagsea{}.png", r.scenario.id)), r.scenario.name, &panels, 1400).unwrap();
    }
}

#[allow(dead_code)]
fn floor(res: &[validation::run::ScenarioResult]) {
    use nalgebra::Vector2;
    for r in res {
        let pn = uhp_kin::Params::default();
        let pt = r.scenario.true_params;
        let mut s2 = 0.0; let mut sg = 0.0; let mut n = 0;
        for t in r.truth.iter().filter(|t| t.t >= 1.0) {
            let (q, qd, qdd) = (Vector2::from(t.q), Vector2::from(t.qd), Vector2::from(t.qdd));
            let a = uhp_dyn::pantograph::dynamics_terms(&pt, &q, &qd).unwrap();
            let b = uhp_dyn::pantograph::dynamics_terms(&pn, &q, &qd).unwrap();
            let d = a.required_force(&qdd) - b.required_force(&qdd);
            let dg = a.g - b.g;
            let (f, _) = uhp_dyn::pantograph::contact_force_min_norm(&b.j_cn, &d).unwrap();
            let (fg, _) = uhp_dyn::pantograph::contact_force_min_norm(&b.j_cn, &dg).unwrap();
            s2 += f.norm_squared(); sg += fg.norm_squared(); n += 1;
        }
        println!("scenario {}: model-error floor F_Cn rms {:.3} N (gravity part {:.3})", r.scenario.id, (s2 / n as f64).sqrt(), (sg / n as f64).sqrt());
    }
}
