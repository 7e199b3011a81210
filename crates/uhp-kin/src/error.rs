//! The kinematic error values: a pose the model cannot represent is one of
//! these, never a NaN.

/// Why a kinematic quantity could not be computed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KinError {
    /// An input was NaN or infinite.
    NotFinite,
    /// SEA forward kinematics: the cable lengths do not meet the sphere of
    /// P_Tr (the quadratic of docs/model.md Sec. 3 has no real root).
    NoRealRoot,
    /// The actuated bar is tilted to or beyond the workspace edge (docs/model.md Sec. 4,
    /// 17.77 deg with Table 1): Eq. 16 has no real root there.
    OutOfWorkspace,
    /// An x_Tr that is not on the sphere of radius l3 about P_E (Eq. 6).
    OffSphere,
    /// A cable length computed from the sensors is not positive.
    InvalidCableLength,
}

impl core::fmt::Display for KinError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            KinError::NotFinite => "input is not finite",
            KinError::NoRealRoot => "cable lengths do not meet the sphere of P_Tr (no real root)",
            KinError::OutOfWorkspace => "pose is beyond the workspace edge",
            KinError::OffSphere => "x_Tr is not on the sphere of radius l3 about P_E",
            KinError::InvalidCableLength => "cable length is not positive",
        })
    }
}

impl core::error::Error for KinError {}
