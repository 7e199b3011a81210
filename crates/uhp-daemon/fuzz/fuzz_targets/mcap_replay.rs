//! The MCAP replay reader (a cut or corrupt log): frames or Malformed items
//! until the end, never a panic or a hang.
#![no_main]
use libfuzzer_sys::fuzz_target;
use uhp_daemon::source::mcap_replay::McapFeed;
use uhp_daemon::source::FrameFeed;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("uhp-fuzz-{}.mcap", std::process::id()));
    std::fs::write(&path, data).unwrap();
    if let Ok(mut feed) = McapFeed::open(&path) {
        // Each item consumes input; bound the loop anyway.
        for _ in 0..(data.len() + 16) {
            if feed.next_frame().is_none() {
                break;
            }
        }
    }
});
