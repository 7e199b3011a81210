//! The scalar trait that every model function is generic over.
//!
//! `f64` and the forward-mode [`Dual`](crate::Dual) implement it, so one
//! implementation of the kinematics yields values and exact derivatives.
use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A real scalar: `f64`, or a dual number carrying derivatives alongside.
///
/// Mixed arithmetic with `f64` constants keeps the model formulas readable.
pub trait Real:
    Copy
    + Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// A constant (all derivative parts zero).
    fn cst(x: f64) -> Self;
    /// The value part, for branches and checks.
    fn re(self) -> f64;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    /// `(sin, cos)` at once.
    fn sin_cos(self) -> (Self, Self);
    fn sqrt(self) -> Self;
    fn asin(self) -> Self;
    /// `atan2(self, x)`, the angle of the point `(x, self)`.
    fn atan2(self, x: Self) -> Self;
    fn tanh(self) -> Self;
    fn recip(self) -> Self {
        Self::cst(1.0) / self
    }
    fn powi2(self) -> Self {
        self * self
    }
}

#[cfg(feature = "std")]
extern crate std;

#[cfg(feature = "std")]
#[inline(always)]
fn std_sqrt(x: f64) -> f64 {
    std::primitive::f64::sqrt(x)
}

impl Real for f64 {
    #[inline(always)]
    fn cst(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn re(self) -> f64 {
        self
    }
    #[inline(always)]
    fn sin(self) -> Self {
        libm::sin(self)
    }
    #[inline(always)]
    fn cos(self) -> Self {
        libm::cos(self)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        libm::sincos(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        // With std, the compiler's own sqrt: one sqrtsd/vsqrtsd in the target's
        // encoding. libm's is an inline-asm legacy-SSE sqrtsd, which in an AVX
        // build (-C target-cpu=native) stalls on every call (SSE/AVX
        // transition): the stateless core ran 5x slower. Same IEEE result.
        #[cfg(feature = "std")]
        {
            std_sqrt(self)
        }
        #[cfg(not(feature = "std"))]
        {
            libm::sqrt(self)
        }
    }
    #[inline(always)]
    fn asin(self) -> Self {
        libm::asin(self)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        libm::atan2(self, x)
    }
    #[inline(always)]
    fn tanh(self) -> Self {
        libm::tanh(self)
    }
}
