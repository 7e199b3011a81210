//! uhp-daemon library (work in progress).
