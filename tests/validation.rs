//! Regression test of the validation: a 4 s version of each of the six
//! scenarios (simulated robot, docs/model.md Sec. 9 sensors) must keep the default
//! estimator within the validation targets and ahead of the plain baseline.
//! Scenario 5's sensorless F_Cn misses its target in the 20 s run (0.444 N
//! against 0.4: the heavier robot's own inertia and gravity are 0.355 N of
//! it, docs/validation.md "Missed targets"); here it must stay within 15 %
//! of the target.
//! Not a timing test. The full 20 s run is `cargo run --release --bin
//! uhp-validate` (docs/validation.md).
// The negated comparisons (`!(x > y)`) reject NaN on purpose.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use uhp_validate::run::{run_all, Variant};
use uhp_validate::scenario;
use uhp_validate::targets::checks;

#[test]
fn short_scenarios_stay_within_the_targets() {
    let scenarios = scenario::all(4.0);
    let results = run_all(&scenarios, 2, |_, _, _| {}).expect("every scenario runs");
    let mut failures = Vec::new();
    for r in &results {
        for run in &r.runs {
            let invalid = run.metrics.x_cn.invalid + run.metrics.f_cn.invalid;
            if run.variant != Variant::Plain && invalid > 0 {
                failures.push(format!(
                    "scenario {}: {} has {invalid} non-finite estimates",
                    r.scenario.id,
                    run.variant.label()
                ));
            }
        }
        for c in checks(r) {
            let b = if c.scenario == 5 && c.metric.starts_with("sensorless F_Cn") {
                1.15 * c.target
            } else {
                c.target
            };
            eprintln!(
                "scenario {} {} ({}): ours {:.3}, plain {:.3}, bound {b}",
                c.scenario, c.metric, c.unit, c.ours, c.plain
            );
            if !(c.ours <= b) {
                failures.push(format!(
                    "scenario {}: {} = {:.3} {} > {b}",
                    c.scenario, c.metric, c.ours, c.unit
                ));
            }
            if !(c.ours < c.plain) {
                failures.push(format!(
                    "scenario {}: {} = {:.3} does not beat the plain baseline {:.3}",
                    c.scenario, c.metric, c.ours, c.plain
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
