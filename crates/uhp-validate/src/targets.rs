//! The validation targets and the check of a run against them (shared by the
//! report and the regression test).
use crate::metrics::Metrics;
use crate::run::{ScenarioResult, Variant};
use crate::scenario::Test;

/// One judged figure: what, the value, the target (<=), and the reference
/// paper and plain-estimator figures for the table.
#[derive(Clone, Debug)]
pub struct Check {
    pub scenario: usize,
    pub metric: &'static str,
    pub unit: &'static str,
    pub ours: f64,
    pub plain: f64,
    pub target: f64,
    pub paper: &'static str,
    pub plain_issue: &'static str,
}

impl Check {
    pub fn met(&self) -> bool {
        self.ours <= self.target
    }
}

/// Every validation target that applies to this scenario, for the default
/// estimator (and the plain baseline beside it).
pub fn checks(r: &ScenarioResult) -> Vec<Check> {
    let ours = &r.main(Variant::Default).metrics;
    let plain = &r.main(Variant::Plain).metrics;
    let id = r.scenario.id;
    let c = |metric, unit, f: &dyn Fn(&Metrics) -> f64, target, paper, plain_issue| Check {
        scenario: id,
        metric,
        unit,
        ours: f(ours),
        plain: f(plain),
        target,
        paper,
        plain_issue,
    };
    match r.scenario.test {
        Test::Kinematics => vec![
            c(
                "x_Cn mean error",
                "mm",
                &|m| m.x_cn.mean * 1e3,
                0.12,
                "< 1",
                "0.14",
            ),
            c(
                "x_Cn max error",
                "mm",
                &|m| m.x_cn.max * 1e3,
                0.6,
                "6",
                "0.9",
            ),
        ],
        Test::Sea => vec![
            c(
                "dA, dB (motor model) mean error vs potentiometer",
                "mm",
                &|m| m.d_ab_vs_pot.mean * 1e3,
                0.20,
                "0.5",
                "0.24",
            ),
            c(
                "dA, dB (motor model) max error vs potentiometer",
                "mm",
                &|m| m.d_ab_vs_pot.max * 1e3,
                2.5,
                "< 3",
                "4.4",
            ),
            c(
                "dA, dB (motor model) mean error vs true",
                "mm",
                &|m| m.d_ab_vs_true.mean * 1e3,
                0.20,
                "-",
                "-",
            ),
            c(
                "dA, dB (motor model) max error vs true",
                "mm",
                &|m| m.d_ab_vs_true.max * 1e3,
                2.5,
                "-",
                "-",
            ),
        ],
        Test::FullDynamics => {
            let mut v = vec![
                c(
                    "tangential F_Tr (SEA model) vs true, mean",
                    "N",
                    &|m| m.f_tr_sea.err.mean,
                    0.5,
                    "5",
                    "0.57",
                ),
                c(
                    "tangential F_Tr (SEA model) vs true, max relative",
                    "%",
                    &|m| 100.0 * m.f_tr_sea.max_relative(),
                    2.0,
                    "< 10",
                    "2.3",
                ),
            ];
            match id {
                3 => v.push(c(
                    "sensorless F_Cn (observable) RMSE",
                    "N",
                    &|m| m.f_cn.rms,
                    0.30,
                    "1.5 (mean, Sensors 2018)",
                    "0.44",
                )),
                5 => v.push(c(
                    "sensorless F_Cn (observable) RMSE, parameter mismatch",
                    "N",
                    &|m| m.f_cn.rms,
                    0.40,
                    "12-18 % (Saadatzi 2019)",
                    "0.55",
                )),
                _ => {}
            }
            v
        }
    }
}
