//! The daemon's own CAN frame: what every source yields and what the raw
//! MCAP channel stores, bit for bit.

/// Linux `can_id` flag bits (linux/can.h), used by candump logs too.
pub const CAN_EFF_FLAG: u32 = 0x8000_0000;
pub const CAN_RTR_FLAG: u32 = 0x4000_0000;
pub const CAN_ERR_FLAG: u32 = 0x2000_0000;
pub const CAN_EFF_MASK: u32 = 0x1FFF_FFFF;
pub const CAN_SFF_MASK: u32 = 0x0000_07FF;

/// One classic CAN frame with its receive timestamp.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct CanFrame {
    /// Receive time, ns since the Unix epoch (kernel timestamp on SocketCAN).
    pub t_ns: u64,
    /// Identifier without flag bits (11 or 29 bits); for an error frame, the
    /// error class bits (linux/can/error.h).
    pub id: u32,
    pub extended: bool,
    pub rtr: bool,
    pub error: bool,
    /// Data length code as received (0..=8; a longer DLC is clamped to 8 data bytes).
    pub dlc: u8,
    pub data: [u8; 8],
}

impl CanFrame {
    /// A standard data frame.
    pub fn data(t_ns: u64, id: u32, payload: &[u8]) -> CanFrame {
        let mut data = [0u8; 8];
        let n = payload.len().min(8);
        data[..n].copy_from_slice(&payload[..n]);
        CanFrame {
            t_ns,
            id,
            dlc: n as u8,
            data,
            ..CanFrame::default()
        }
    }

    /// The Linux `can_id` word: identifier plus EFF/RTR/ERR flags.
    pub fn id_word(&self) -> u32 {
        let mut w = self.id;
        if self.extended {
            w |= CAN_EFF_FLAG;
        }
        if self.rtr {
            w |= CAN_RTR_FLAG;
        }
        if self.error {
            w |= CAN_ERR_FLAG;
        }
        w
    }

    /// Inverse of [`CanFrame::id_word`].
    pub fn from_id_word(t_ns: u64, word: u32, dlc: u8, data: [u8; 8]) -> CanFrame {
        let extended = word & CAN_EFF_FLAG != 0;
        let error = word & CAN_ERR_FLAG != 0;
        let id = if extended || error {
            word & CAN_EFF_MASK
        } else {
            word & CAN_SFF_MASK
        };
        CanFrame {
            t_ns,
            id,
            extended,
            rtr: word & CAN_RTR_FLAG != 0,
            error,
            dlc,
            data,
        }
    }

    /// The payload bytes covered by the DLC.
    pub fn payload(&self) -> &[u8] {
        &self.data[..(self.dlc as usize).min(8)]
    }

    /// Time on the wire at `bitrate` (bit/s), with worst-case-ish bit stuffing;
    /// the simulated robot spaces its frames by this.
    pub fn wire_time_ns(dlc: u8, extended: bool, bitrate: u32) -> u64 {
        let header = if extended { 67 } else { 47 };
        let bits = header + 8 * dlc.min(8) as u64;
        let stuffed = bits + bits / 5;
        stuffed * 1_000_000_000 / bitrate.max(1) as u64
    }
}

/// Error-class bits of an error frame's id (linux/can/error.h).
pub mod err_class {
    pub const TX_TIMEOUT: u32 = 0x001;
    pub const LOST_ARB: u32 = 0x002;
    pub const CONTROLLER: u32 = 0x004;
    pub const PROTOCOL: u32 = 0x008;
    pub const TRANSCEIVER: u32 = 0x010;
    pub const NO_ACK: u32 = 0x020;
    pub const BUS_OFF: u32 = 0x040;
    pub const BUS_ERROR: u32 = 0x080;
    pub const RESTARTED: u32 = 0x100;
    /// Names, bit i = 1 << i.
    pub const NAMES: [&str; 9] = [
        "tx_timeout",
        "lost_arbitration",
        "controller",
        "protocol",
        "transceiver",
        "no_ack",
        "bus_off",
        "bus_error",
        "restarted",
    ];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn id_word_round_trips() {
        let f = CanFrame {
            t_ns: 5,
            id: 0x1ABC_DEF0 & CAN_EFF_MASK,
            extended: true,
            rtr: true,
            error: false,
            dlc: 3,
            data: [1, 2, 3, 0, 0, 0, 0, 0],
        };
        let g = CanFrame::from_id_word(5, f.id_word(), 3, f.data);
        assert_eq!(f, g);
        let e = CanFrame::from_id_word(0, CAN_ERR_FLAG | err_class::BUS_OFF, 8, [0; 8]);
        assert!(e.error && !e.extended && e.id == err_class::BUS_OFF);
    }
}
