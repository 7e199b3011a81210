//! The message published once per cycle: a versioned `#[repr(C)]` header and
//! the estimator's `uhp_dyn::Estimate`, unchanged. Its layout is documented in
//! docs/daemon.md and printed by `uhp-daemon layout`. And the one published
//! once a second: the diagnostics record's CDR bytes, as the MCAP log holds
//! them ([`DiagnosticsMessage`]).

use crate::assembly::Cycle;
use uhp_dyn::Estimate;

/// Bumped on any change of [`EstimateMessage`]'s layout.
pub const LAYOUT_VERSION: u32 = 1;
/// The iceoryx2 type name; a subscriber in another language must use it.
pub const TYPE_NAME: &str = "uhp::EstimateMessage.v1";

/// Cycle metadata.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(C)]
pub struct CycleHeader {
    /// [`LAYOUT_VERSION`].
    pub layout_version: u32,
    /// Daemon cycle flags (`diag::cycle_flags`).
    pub cycle_flags: u32,
    /// Cycle sequence number, from 0, no gaps.
    pub sequence: u64,
    /// SYNC counter of the cycle, -1 without one.
    pub sync_counter: i32,
    /// Frames in the cycle (SYNC included).
    pub frames: u32,
    /// Bit i: DBC message i expected but missing / holding an old value.
    pub missing_messages: u32,
    pub stale_messages: u32,
    /// SYNC (first frame) timestamp, ns since the Unix epoch.
    pub t_first_frame_ns: u64,
    /// When the cycle was closed, ns since the Unix epoch (wall clock).
    pub t_close_ns: u64,
    /// When the message was published, ns since the Unix epoch (wall clock).
    pub t_publish_ns: u64,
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

/// The f64 fields of an `Estimate`, in memory order: one table drives the
/// MCAP schema, the CDR encoding and the layout description. `flags` and
/// `reserved` (u32) follow them.
pub fn estimate_f64_fields(e: &Estimate) -> [(&'static str, &[f64]); 20] {
    [
        ("t", core::slice::from_ref(&e.t)),
        ("x_tr", &e.x_tr),
        ("q", &e.q),
        ("qd", &e.qd),
        ("qdd", &e.qdd),
        ("x_cn", &e.x_cn),
        ("x_cn_dot", &e.x_cn_dot),
        ("elongation", &e.elongation),
        ("tension", &e.tension),
        ("f_tr", &e.f_tr),
        ("tau_s", &e.tau_s),
        ("tau_c", &e.tau_c),
        ("f_cn", &e.f_cn),
        ("tau_c_observer", &e.tau_c_observer),
        ("f_cn_observer", &e.f_cn_observer),
        ("f_cn_unobservable", &e.f_cn_unobservable),
        ("d_ab_from_torque", &e.d_ab_from_torque),
        ("f_tr_tangent_from_f_cn", &e.f_tr_tangent_from_f_cn),
        ("f_tr_tangent", &e.f_tr_tangent),
        ("tilt", core::slice::from_ref(&e.tilt)),
    ]
}

/// One field of the layout: name, C type, element count, byte offset.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldLayout {
    pub name: String,
    pub ctype: &'static str,
    pub count: usize,
    pub offset: usize,
}

/// The byte layout of [`EstimateMessage`], computed from the Rust type.
pub fn layout() -> Vec<FieldLayout> {
    use core::mem::offset_of;
    let h = |name: &str, ctype, offset| FieldLayout {
        name: format!("header.{name}"),
        ctype,
        count: 1,
        offset,
    };
    let mut v = vec![
        h(
            "layout_version",
            "uint32",
            offset_of!(CycleHeader, layout_version),
        ),
        h(
            "cycle_flags",
            "uint32",
            offset_of!(CycleHeader, cycle_flags),
        ),
        h("sequence", "uint64", offset_of!(CycleHeader, sequence)),
        h(
            "sync_counter",
            "int32",
            offset_of!(CycleHeader, sync_counter),
        ),
        h("frames", "uint32", offset_of!(CycleHeader, frames)),
        h(
            "missing_messages",
            "uint32",
            offset_of!(CycleHeader, missing_messages),
        ),
        h(
            "stale_messages",
            "uint32",
            offset_of!(CycleHeader, stale_messages),
        ),
        h(
            "t_first_frame_ns",
            "uint64",
            offset_of!(CycleHeader, t_first_frame_ns),
        ),
        h("t_close_ns", "uint64", offset_of!(CycleHeader, t_close_ns)),
        h(
            "t_publish_ns",
            "uint64",
            offset_of!(CycleHeader, t_publish_ns),
        ),
    ];
    let base = offset_of!(EstimateMessage, estimate);
    let e = Estimate::invalid(0.0, uhp_dyn::Flags::empty());
    let start = &e as *const Estimate as usize;
    for (name, vals) in estimate_f64_fields(&e) {
        v.push(FieldLayout {
            name: format!("estimate.{name}"),
            ctype: "float64",
            count: vals.len(),
            offset: base + (vals.as_ptr() as usize - start),
        });
    }
    v.push(FieldLayout {
        name: "estimate.flags".into(),
        ctype: "uint32",
        count: 1,
        offset: base + offset_of!(Estimate, flags),
    });
    v.push(FieldLayout {
        name: "estimate.reserved".into(),
        ctype: "uint32",
        count: 1,
        offset: base + offset_of!(Estimate, reserved),
    });
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_dense_and_covers_the_struct() {
        let l = layout();
        let size = |f: &FieldLayout| f.count * if f.ctype.ends_with("64") { 8 } else { 4 };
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
}
