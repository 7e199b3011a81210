//! Every committed fuzz input (fuzz/corpus/TARGET and the findings in
//! fuzz/regressions/TARGET) through the fuzz targets' own bodies, on stable:
//! a cheap check in the ordinary test run that a fixed finding stays fixed.
//! The nightly libFuzzer campaign is tools/fuzz.sh.

#[path = "../fuzz/src/checks.rs"]
mod checks;

use std::path::{Path, PathBuf};

fn inputs(kind: &str, target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz")
        .join(kind)
        .join(target);
    let Ok(rd) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = rd
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    v
}

fn replay(kind: &str) -> usize {
    let mut n = 0;
    for (target, check) in checks::TARGETS {
        for p in inputs(kind, target) {
            let data = std::fs::read(&p).unwrap();
            let r = std::panic::catch_unwind(|| check(&data));
            assert!(r.is_ok(), "{target}: {} panics", p.display());
            n += 1;
        }
    }
    n
}

#[test]
fn every_seed_of_the_corpora_passes() {
    for (target, _) in checks::TARGETS {
        assert!(
            !inputs("corpus", target).is_empty(),
            "fuzz/corpus/{target} has no seed"
        );
    }
    assert!(replay("corpus") >= 4);
}

#[test]
fn every_committed_finding_stays_fixed() {
    // At least the two findings of the first campaign (docs/reliability.md).
    assert!(!inputs("regressions", "mcap_replay").is_empty());
    assert!(!inputs("regressions", "candump").is_empty());
    assert!(replay("regressions") >= 2);
}
