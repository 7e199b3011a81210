//! The report's figures, in the style of the paper's Figs. 4-6: the true and
//! estimated signals over time, then the error of each estimator.
use crate::run::{ScenarioResult, Variant};
use crate::scenario::Test;
use std::path::Path;
use uhp_dyn::Estimate;
use uhp_plot::{figure, Panel, Series, PALETTE, TRUE_COLOR};

fn series(
    r: &ScenarioResult,
    label: &str,
    color: plotters::style::RGBColor,
    f: impl Fn(usize) -> f64,
) -> Series {
    Series {
        label: label.to_string(),
        color,
        points: (0..r.truth.len()).map(|k| (r.truth[k].t, f(k))).collect(),
    }
}

/// An error series over the metrics' window (the filters' start left out).
fn err_series(
    r: &ScenarioResult,
    label: &str,
    color: plotters::style::RGBColor,
    f: impl Fn(usize) -> f64,
) -> Series {
    let mut s = series(r, label, color, f);
    s.points.retain(|p| p.0 >= crate::scenario::SETTLE_S);
    s
}

fn est(r: &ScenarioResult, v: Variant) -> &[Estimate] {
    &r.main(v).est
}

const SHOWN: [(Variant, usize); 3] = [
    (Variant::Default, 0),
    (Variant::Plain, 1),
    (Variant::ConstantAcceleration, 2),
];

/// Write the figures of one scenario into `dir`; returns (file, caption).
pub fn write(r: &ScenarioResult, dir: &Path) -> Result<Vec<(String, String)>, String> {
    let id = r.scenario.id;
    let mut out = Vec::new();
    let mut save =
        |name: String, title: String, panels: Vec<Panel>, caption: String| -> Result<(), String> {
            figure(&dir.join(&name), &title, &panels, 1200)?;
            out.push((name, caption));
            Ok(())
        };
    match r.scenario.test {
        Test::Kinematics => {
            let mut panels = Vec::new();
            for (axis, name) in [(0, "x"), (1, "y")] {
                let mut s = vec![series(r, "true", TRUE_COLOR, |k| {
                    1e3 * r.truth[k].x_cn[axis]
                })];
                for (v, c) in SHOWN[..2].iter() {
                    let e = est(r, *v);
                    s.push(series(r, v.label(), PALETTE[*c], |k| 1e3 * e[k].x_cn[axis]));
                }
                s.rotate_left(1); // the truth on top
                panels.push(Panel {
                    title: format!("x_Cn, {name} component"),
                    y_label: format!("{name}_Cn (mm)"),
                    series: s,
                });
            }
            let err = SHOWN.iter().rev().map(|(v, c)| {
                let e = est(r, *v);
                err_series(r, v.label(), PALETTE[*c], |k| {
                    1e3 * (e[k].x_cn[0] - r.truth[k].x_cn[0])
                        .hypot(e[k].x_cn[1] - r.truth[k].x_cn[1])
                })
            });
            panels.push(Panel {
                title: "error |(x, y) estimated - true|, t >= 1 s".into(),
                y_label: "error (mm)".into(),
                series: err.collect(),
            });
            save(format!("fig4_scenario{id}_x_cn.png"), format!("Scenario {id}, {}: contact point x_Cn", r.scenario.name), panels,
                "x_Cn from the SEA kinematics and the inclinometer, true vs estimated, and the error (paper Fig. 4)".into())?;
        }
        Test::Sea => {
            let mut panels = Vec::new();
            for (i, name) in [(0, "dA"), (1, "dB")] {
                let mut s = vec![
                    series(r, "potentiometer", PALETTE[3], |k| {
                        1e3 * r.samples[k].d_ab[i]
                    }),
                    series(r, "true", TRUE_COLOR, |k| 1e3 * r.truth[k].elongation[i]),
                ];
                for (v, c) in SHOWN[..2].iter() {
                    let e = est(r, *v);
                    s.push(series(
                        r,
                        &format!("{} (motor model)", v.label()),
                        PALETTE[*c],
                        |k| 1e3 * e[k].d_ab_from_torque[i],
                    ));
                }
                s.rotate_left(2);
                panels.push(Panel {
                    title: format!("{name}: measured vs predicted from motor torque (Eq. 11)"),
                    y_label: format!("{name} (mm)"),
                    series: s,
                });
            }
            for (i, name) in [(0, "dA"), (1, "dB")] {
                let err = SHOWN[..2].iter().rev().map(|(v, c)| {
                    let e = est(r, *v);
                    err_series(r, v.label(), PALETTE[*c], |k| {
                        1e3 * (e[k].d_ab_from_torque[i] - r.samples[k].d_ab[i])
                    })
                });
                panels.push(Panel {
                    title: format!("{name} error vs the potentiometer"),
                    y_label: "error (mm)".into(),
                    series: err.collect(),
                });
            }
            save(format!("fig5_scenario{id}_d_ab.png"), format!("Scenario {id}, {}: spring elongations", r.scenario.name), panels,
                "dA, dB predicted through the motor model vs the potentiometers, and the error (paper Fig. 5)".into())?;
        }
        Test::FullDynamics => {
            let truth_t: Vec<nalgebra::Vector3<f64>> = r
                .truth
                .iter()
                .map(|t| crate::metrics::true_f_tr_tangent(&r.scenario.true_params, t))
                .collect();
            let ours = est(r, Variant::Default);
            let mut panels = Vec::new();
            for (axis, name) in [(0, "x"), (1, "y")] {
                panels.push(Panel {
                    title: format!("tangential F_Tr, {name} component"),
                    y_label: format!("F_Tr,{name} (N)"),
                    series: vec![
                        series(r, "pantograph model + measured F_Cn", PALETTE[1], |k| {
                            ours[k].f_tr_tangent_from_f_cn[axis]
                        }),
                        series(r, "SEA model", PALETTE[0], |k| ours[k].f_tr_tangent[axis]),
                        series(r, "true cable force", TRUE_COLOR, |k| truth_t[k][axis]),
                    ],
                });
            }
            let plain = est(r, Variant::Plain);
            panels.push(Panel {
                title: "error |F_Tr,t - true cable force| (SEA path), t >= 1 s".into(),
                y_label: "error (N)".into(),
                series: vec![
                    err_series(r, "plain, SEA model", PALETTE[2], |k| {
                        (nalgebra::Vector3::from(plain[k].f_tr_tangent) - truth_t[k]).norm()
                    }),
                    err_series(r, "ours, SEA model", PALETTE[0], |k| {
                        (nalgebra::Vector3::from(ours[k].f_tr_tangent) - truth_t[k]).norm()
                    }),
                ],
            });
            save(format!("fig6_scenario{id}_f_tr.png"), format!("Scenario {id}, {}: transmission force", r.scenario.name), panels,
                "tangential F_Tr from the SEA model and from the pantograph model with the measured F_Cn, vs the true cable force (paper Fig. 6)".into())?;
            let shown = [
                (Variant::Default, 0),
                (Variant::Plain, 1),
                (Variant::ConstantAcceleration, 2),
                (Variant::Observer, 3),
            ];
            let mut panels = Vec::new();
            for (axis, name) in [(0, "x"), (1, "y")] {
                let mut s = vec![series(r, "true (observable part)", TRUE_COLOR, |k| {
                    r.truth[k].f_cn_observable[axis]
                })];
                for (v, c) in shown.iter().rev() {
                    let e = est(r, *v);
                    s.push(series(r, v.label(), PALETTE[*c], |k| e[k].f_cn[axis]));
                }
                s.rotate_left(1);
                panels.push(Panel {
                    title: format!("sensorless F_Cn, {name} component"),
                    y_label: format!("F_Cn,{name} (N)"),
                    series: s,
                });
            }
            let err = shown.iter().rev().map(|(v, c)| {
                let e = est(r, *v);
                err_series(r, v.label(), PALETTE[*c], |k| {
                    (nalgebra::Vector3::from(e[k].f_cn)
                        - nalgebra::Vector3::from(r.truth[k].f_cn_observable))
                    .norm()
                })
            });
            panels.push(Panel {
                title: "error |F_Cn estimated - true| (observable parts), t >= 1 s".into(),
                y_label: "error (N)".into(),
                series: err.collect(),
            });
            save(
                format!("fig7_scenario{id}_f_cn.png"),
                format!(
                    "Scenario {id}, {}: sensorless contact force",
                    r.scenario.name
                ),
                panels,
                "the observable part of F_Cn without a force sensor, every estimator vs the truth"
                    .into(),
            )?;
        }
    }
    Ok(out)
}
