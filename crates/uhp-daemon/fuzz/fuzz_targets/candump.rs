//! The candump -L line parser: any text gives a frame or a typed error, and
//! a parsed frame formats back to a line that parses to the same frame.
//! Finding (docs/reliability.md): the parser keeps sub-microsecond digits,
//! `format_line` writes microseconds (as candump does), so the round trip
//! is checked for microsecond timestamps only.
#![no_main]
use libfuzzer_sys::fuzz_target;
use uhp_daemon::source::candump::{format_line, parse_line};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    for line in text.lines() {
        if let Ok(f) = parse_line(line) {
            if f.t_ns % 1000 != 0 {
                continue;
            }
            let again = parse_line(&format_line(&f, "can0"));
            assert_eq!(again.ok(), Some(f), "round trip of {line:?}");
        }
    }
});
