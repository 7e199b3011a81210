//! cargo-fuzz harness of `checks::replay` (the body is shared with the stable
//! corpus-replay test, crates/uhp-daemon/tests/fuzz_corpora.rs).
#![no_main]
#[allow(dead_code)]
#[path = "../src/checks.rs"]
mod checks;

libfuzzer_sys::fuzz_target!(|data: &[u8]| checks::replay(data));
