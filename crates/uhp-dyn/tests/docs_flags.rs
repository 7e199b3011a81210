//! docs/model.md's flag table is written by hand: it must list every flag of
//! `FLAG_NAMES` with its bit, in order, and nothing else.
use uhp_dyn::{Flags, FLAG_NAMES};

#[test]
fn the_docs_flag_table_is_flag_names() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/model.md");
    let text = std::fs::read_to_string(path).expect("docs/model.md");
    let mut lines = text
        .lines()
        .skip_while(|l| l.trim() != "| bit | flag | set when |");
    assert!(lines.next().is_some(), "docs/model.md: no flag table");
    let rows: Vec<(String, String)> = lines
        .skip(1)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let c: Vec<&str> = l.trim_matches('|').split('|').map(str::trim).collect();
            (c[0].to_string(), c[1].to_string())
        })
        .collect();
    let want: Vec<(String, String)> = FLAG_NAMES
        .iter()
        .map(|(n, b)| (b.trailing_zeros().to_string(), n.to_string()))
        .collect();
    assert_eq!(rows, want, "docs/model.md flag table (bit, flag)");
    // The sentence on the untrusted mask.
    let untrusted: Vec<u32> = (0..32)
        .filter(|i| Flags::UNTRUSTED.0 >> i & 1 == 1)
        .collect();
    assert_eq!(untrusted, [2, 3, 4, 5, 6, 7, 9, 10, 11, 12]);
    assert!(text.contains("`Flags::UNTRUSTED` is bits 2-7 and 9-12"));
}
