//! The configuration parser: any text is a Config or a ConfigError naming a
//! line; never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use uhp_daemon::config::Config;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Err(e) = Config::parse(text, "fuzz.toml") {
        let _ = e.to_string();
    }
});
