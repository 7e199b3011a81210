//! The message published once per cycle: a versioned `#[repr(C)]` header and
//! the estimator's `uhp_dyn::Estimate`, unchanged. Its layout is documented in
//! docs/daemon.md and printed by `uhp-daemon layout`. And the one published
//! once a second: the diagnostics record's CDR bytes, as the MCAP log holds
//! them ([`DiagnosticsMessage`]).

use crate::assembly::Cycle;
use uhp_dyn::record::{Field, Value};
use uhp_dyn::Estimate;

/// Bumped on any change of [`EstimateMessage`]'s layout.
pub const LAYOUT_VERSION: u32 = 2;
/// The iceoryx2 type name; a subscriber in another language must use it.
pub const TYPE_NAME: &str = "uhp::EstimateMessage.v2";

uhp_dyn::layout_record! {
    /// Cycle metadata.
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
    pub struct CycleHeader {
        /// [`LAYOUT_VERSION`].
        pub layout_version: u32 => "",
        /// Daemon cycle flags (`diag::cycle_flags`).
        pub cycle_flags: u32 => "",
        /// Cycle sequence number, from 0, no gaps.
        pub sequence: u64 => "",
        /// SYNC counter of the cycle, -1 without one.
        pub sync_counter: i32 => "",
        /// Frames in the cycle (SYNC included).
        pub frames: u32 => "",
        /// Bit i: DBC message i expected but missing / holding an old value.
        pub missing_messages: u32 => "",
        pub stale_messages: u32 => "",
        /// SYNC (first frame) timestamp, ns since the Unix epoch.
        pub t_first_frame_ns: u64 => "ns",
        /// When the cycle was closed, ns since the Unix epoch (wall clock).
        pub t_close_ns: u64 => "ns",
        /// When the message was published, ns since the Unix epoch (wall clock).
        pub t_publish_ns: u64 => "ns",
    }
}

/// One cycle's output.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct EstimateMessage {
    pub header: CycleHeader,
    pub estimate: Estimate,
}

// SAFETY: repr(C), only integers and f64 (no pointers), identical layout in
// every language that mirrors it (checked by the layout test).
#[cfg(feature = "publish")]
unsafe impl iceoryx2::prelude::ZeroCopySend for EstimateMessage {
    unsafe fn type_name() -> &'static str {
        TYPE_NAME
    }
}

/// Bytes a [`DiagnosticsMessage`] can carry: the record is about 360 bytes
/// of CDR, the rest is room for counters appended later.
pub const DIAGNOSTICS_CAPACITY: usize = 1024;
/// The iceoryx2 type name of [`DiagnosticsMessage`].
pub const DIAGNOSTICS_TYPE_NAME: &str = "uhp::DiagnosticsCdr.v1";

/// One diagnostics record as published over iceoryx2: the CDR bytes of the
/// MCAP log's `/uhp/diagnostics` message (`mcap_schema::encode_diagnostics`,
/// schema `mcap_schema::diagnostics_msg`), so that the record has one
/// encoding and one copy of its field list.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct DiagnosticsMessage {
    /// Bytes of `cdr` in use.
    pub len: u32,
    pub reserved: u32,
    /// CDR, encapsulation header first.
    pub cdr: [u8; DIAGNOSTICS_CAPACITY],
}

// SAFETY: repr(C), only integers and bytes (no pointers).
#[cfg(feature = "publish")]
unsafe impl iceoryx2::prelude::ZeroCopySend for DiagnosticsMessage {
    unsafe fn type_name() -> &'static str {
        DIAGNOSTICS_TYPE_NAME
    }
}

impl DiagnosticsMessage {
    /// `cdr` in a message, or None when it does not fit.
    pub fn new(cdr: &[u8]) -> Option<DiagnosticsMessage> {
        let mut m = DiagnosticsMessage {
            len: u32::try_from(cdr.len()).ok()?,
            reserved: 0,
            cdr: [0; DIAGNOSTICS_CAPACITY],
        };
        m.cdr.get_mut(..cdr.len())?.copy_from_slice(cdr);
        Some(m)
    }

    /// The CDR bytes, or None for a length beyond the capacity (a message
    /// this daemon did not write).
    pub fn bytes(&self) -> Option<&[u8]> {
        self.cdr.get(..self.len as usize)
    }
}

impl EstimateMessage {
    pub fn new(cycle: &Cycle, estimate: Estimate, t_close_ns: u64) -> EstimateMessage {
        EstimateMessage {
            header: CycleHeader {
                layout_version: LAYOUT_VERSION,
                cycle_flags: cycle.cycle_flags,
                sequence: cycle.seq,
                sync_counter: cycle.sync_counter.map_or(-1, i32::from),
                frames: cycle.frames,
                missing_messages: cycle.missing_messages,
                stale_messages: cycle.stale_messages,
                t_first_frame_ns: cycle.t_start_ns,
                t_close_ns,
                t_publish_ns: 0,
            },
            estimate,
        }
    }
}

/// The f64 fields of an `Estimate` with their values, in memory order (from
/// `Estimate::FIELDS`; `flags` and `reserved`, u32, follow them).
pub fn estimate_f64_fields(e: &Estimate) -> impl Iterator<Item = (&'static str, &[f64])> {
    let fields: &'static [Field] = &Estimate::FIELDS;
    fields.iter().zip(e.values()).filter_map(|(f, v)| match v {
        Value::F64(x) => Some((f.name, x)),
        _ => None,
    })
}

/// One field of the message layout: name (`header.*` / `estimate.*`), C type
/// (`Elem::c_name`), element count, byte offset, unit.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldLayout {
    pub name: String,
    pub ctype: &'static str,
    pub count: usize,
    pub offset: usize,
    pub unit: &'static str,
}

/// The byte layout of [`EstimateMessage`], from the field tables of its parts.
pub fn layout() -> Vec<FieldLayout> {
    use core::mem::offset_of;
    let part = |prefix: &'static str, base: usize, fields: &'static [Field]| {
        fields.iter().map(move |f| FieldLayout {
            name: format!("{prefix}.{}", f.name),
            ctype: f.elem.c_name(),
            count: f.count,
            offset: base + f.offset,
            unit: f.unit,
        })
    };
    part(
        "header",
        offset_of!(EstimateMessage, header),
        &CycleHeader::FIELDS,
    )
    .chain(part(
        "estimate",
        offset_of!(EstimateMessage, estimate),
        &Estimate::FIELDS,
    ))
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_dense_and_covers_the_struct() {
        let l = layout();
        let size = |f: &FieldLayout| f.count * if f.ctype.ends_with("64") { 8 } else { 4 };
        // The wire format: these offsets and sizes are what subscribers map.
        assert_eq!(core::mem::size_of::<EstimateMessage>(), 496);
        let at = |n: &str| l.iter().find(|f| f.name == n).expect(n).offset;
        assert_eq!(
            [
                at("header.sync_counter"),
                at("header.t_publish_ns"),
                at("estimate.t")
            ],
            [16, 48, 56]
        );
        assert_eq!(
            [
                at("estimate.f_cn"),
                at("estimate.tilt"),
                at("estimate.f_cn_sigma"),
                at("estimate.flags"),
                at("estimate.reserved")
            ],
            [304, 456, 464, 488, 492]
        );
        let mut end = 0;
        for f in &l {
            assert_eq!(f.offset, end, "gap before {}", f.name);
            end = f.offset + size(f);
        }
        assert_eq!(end, core::mem::size_of::<EstimateMessage>());
        assert_eq!(core::mem::size_of::<CycleHeader>(), 56);
        assert_eq!(core::mem::align_of::<EstimateMessage>(), 8);
    }

    #[test]
    fn a_diagnostics_record_fits_its_message_and_reads_back() {
        let mut b = Vec::new();
        crate::mcap_schema::encode_diagnostics(&mut b, &Default::default());
        assert!(b.len() <= DIAGNOSTICS_CAPACITY / 2, "{} bytes", b.len());
        let m = DiagnosticsMessage::new(&b).unwrap();
        assert_eq!(m.bytes(), Some(&b[..]));
        assert!(DiagnosticsMessage::new(&[0; DIAGNOSTICS_CAPACITY + 1]).is_none());
        let bad = DiagnosticsMessage {
            len: DIAGNOSTICS_CAPACITY as u32 + 1,
            ..m
        };
        assert_eq!(bad.bytes(), None);
        assert_eq!(
            core::mem::size_of::<DiagnosticsMessage>(),
            8 + DIAGNOSTICS_CAPACITY
        );
    }

    /// The rows of the markdown table whose header line is `header`, as cells
    /// (trimmed, backticks removed).
    fn markdown_table(text: &str, header: &str) -> Vec<Vec<String>> {
        let mut lines = text.lines().skip_while(|l| l.trim() != header);
        assert!(lines.next().is_some(), "no table `{header}`");
        lines
            .skip(1) // |---|
            .take_while(|l| l.starts_with('|'))
            .map(|l| {
                l.trim()
                    .trim_matches('|')
                    .split('|')
                    .map(|c| c.trim().replace('`', ""))
                    .collect()
            })
            .collect()
    }

    fn docs_type(f: &FieldLayout) -> String {
        use uhp_dyn::record::Elem;
        let e = [Elem::F64, Elem::U64, Elem::U32, Elem::I32]
            .into_iter()
            .find(|e| e.c_name() == f.ctype)
            .expect("a known element type");
        match f.count {
            1 => e.rust_name().to_string(),
            n => format!("{}[{n}]", e.rust_name()),
        }
    }

    /// docs/daemon.md's payload table is written by hand: it must list the
    /// fields of the tables, in order, with their offsets, types and units,
    /// and state the message's size and alignment.
    #[test]
    fn the_docs_table_is_the_layout() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/daemon.md");
        let text = std::fs::read_to_string(path).expect("docs/daemon.md");
        let rows = markdown_table(&text, "| offset | type | field | unit | meaning |");
        let want: Vec<Vec<String>> = layout()
            .iter()
            .map(|f| {
                vec![
                    f.offset.to_string(),
                    docs_type(f),
                    f.name.clone(),
                    f.unit.to_string(),
                ]
            })
            .collect();
        let got: Vec<Vec<String>> = rows.iter().map(|r| r[..4.min(r.len())].to_vec()).collect();
        for (i, w) in want.iter().enumerate() {
            assert_eq!(
                got.get(i),
                Some(w),
                "docs/daemon.md payload table, row {}: expected | {} |",
                i + 1,
                w.join(" | ")
            );
        }
        assert_eq!(
            got.len(),
            want.len(),
            "docs/daemon.md payload table: extra rows"
        );
        let size = format!(
            "size\n{} bytes, alignment {}",
            core::mem::size_of::<EstimateMessage>(),
            core::mem::align_of::<EstimateMessage>()
        );
        assert!(
            text.contains(&size) || text.contains(&size.replace('\n', " ")),
            "docs/daemon.md should state `{size}`"
        );
    }
}
