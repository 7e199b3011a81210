//! The scalar trait that every model function is generic over.
//!
//! `f64` and the forward-mode [`Dual`](crate::Dual) implement it, so one
//! implementation of the kinematics yields values and exact derivatives.
//! [`F64s`] holds several samples side by side (SIMD lanes), so the same
//! implementation also evaluates them together; its every lane is the
//! `f64` result bit for bit (same operations in the same order, the same
//! libm functions lane by lane).
use crate::error::KinError;
use core::fmt::Debug;
use core::ops::{Add, AddAssign, BitAnd, BitOr, Div, Mul, MulAssign, Neg, Not, Sub, SubAssign};

/// A real scalar: `f64`, lanes of `f64` ([`F64s`]), or a dual number
/// carrying derivatives alongside either.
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
    /// The type of the value part: `f64` for one sample, [`F64s`] for lanes.
    type Value: Lanes;
    /// A constant (all derivative parts zero).
    fn cst(x: f64) -> Self;
    /// The value part, for checks ([`Lanes`] compares lane-wise).
    fn value(self) -> Self::Value;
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

/// A [`Real`] of one sample: its value is an `f64` to branch on.
pub trait Single: Real<Value = f64> {
    /// The value part.
    #[inline(always)]
    fn re(self) -> f64 {
        self.value()
    }
}
impl<T: Real<Value = f64>> Single for T {}

/// The value type of a [`Real`]: `f64` (one sample) or [`F64s`] (several).
///
/// Comparisons give a lane mask; [`Lanes::check`] turns a failed check into
/// the error at once for one sample, and for lanes marks the lanes that
/// failed and goes on (every operation is total on f64, so a failed lane
/// computes garbage but never panics; its caller recomputes it with `f64`
/// to get the exact error).
pub trait Lanes: Real<Value = Self> + PartialEq + 'static {
    /// Lane-wise booleans.
    type Mask: Copy
        + Debug
        + PartialEq
        + BitAnd<Output = Self::Mask>
        + BitOr<Output = Self::Mask>
        + Not<Output = Self::Mask>;
    /// The lanes that failed a check so far (nothing for `f64`).
    type Failed: Copy + Debug + Default;
    fn gt(self, o: Self) -> Self::Mask;
    fn ge(self, o: Self) -> Self::Mask;
    fn lt(self, o: Self) -> Self::Mask;
    fn le(self, o: Self) -> Self::Mask;
    fn is_finite(self) -> Self::Mask;
    fn abs(self) -> Self;
    /// `if m { a } else { b }`, lane-wise.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// `f64::clamp`, lane-wise (NaN stays NaN).
    #[inline(always)]
    fn clamp(self, lo: f64, hi: f64) -> Self {
        let (lo, hi) = (Self::cst(lo), Self::cst(hi));
        let x = Self::select(self.lt(lo), lo, self);
        Self::select(x.gt(hi), hi, x)
    }
    /// A check that must hold (`ok`): for `f64`, `err` if it does not; for
    /// lanes, the failing lanes join `failed` and the lanes go on (no
    /// branch: the caller reads `failed` at the end).
    fn check(failed: &mut Self::Failed, ok: Self::Mask, err: KinError) -> Result<(), KinError>;
    /// Whether any lane of `m` is set (for a rare exact path taken for
    /// every lane at once).
    fn any(m: Self::Mask) -> bool;
}

/// The lanes-failed accumulator of a [`Real`] type's value.
pub type Failed<T> = <<T as Real>::Value as Lanes>::Failed;

#[cfg(feature = "std")]
extern crate std;

#[cfg(feature = "std")]
#[inline(always)]
fn std_sqrt(x: f64) -> f64 {
    std::primitive::f64::sqrt(x)
}

impl Real for f64 {
    type Value = f64;
    #[inline(always)]
    fn cst(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn value(self) -> f64 {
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

impl Lanes for f64 {
    type Mask = bool;
    type Failed = ();
    #[inline(always)]
    fn gt(self, o: Self) -> bool {
        self > o
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
    #[inline(always)]
    fn lt(self, o: Self) -> bool {
        self < o
    }
    #[inline(always)]
    fn le(self, o: Self) -> bool {
        self <= o
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn clamp(self, lo: f64, hi: f64) -> Self {
        f64::clamp(self, lo, hi)
    }
    #[inline(always)]
    fn check(_: &mut (), ok: bool, err: KinError) -> Result<(), KinError> {
        if ok {
            Ok(())
        } else {
            Err(err)
        }
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
}

/// `L` samples side by side: every operation lane by lane (plain loops over
/// the array, which LLVM turns into SIMD instructions), transcendentals
/// through the `f64` implementation lane by lane, so each lane is the `f64`
/// result bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct F64s<const L: usize>(pub [f64; L]);

/// Lane-wise booleans of [`F64s`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LaneMask<const L: usize>(pub [bool; L]);

impl<const L: usize> Default for LaneMask<L> {
    #[inline(always)]
    fn default() -> Self {
        LaneMask([false; L])
    }
}

impl<const L: usize> F64s<L> {
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        F64s([x; L])
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        let mut r = self.0;
        for v in r.iter_mut() {
            *v = f(*v);
        }
        F64s(r)
    }
    #[inline(always)]
    fn zip(self, o: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        let mut r = self.0;
        for (v, b) in r.iter_mut().zip(o.0) {
            *v = f(*v, b);
        }
        F64s(r)
    }
    #[inline(always)]
    fn cmp(self, o: Self, f: impl Fn(f64, f64) -> bool) -> LaneMask<L> {
        let mut m = [false; L];
        for ((m, a), b) in m.iter_mut().zip(self.0).zip(o.0) {
            *m = f(a, b);
        }
        LaneMask(m)
    }
}

macro_rules! lane_ops {
    ($($tr:ident $f:ident $op:tt),*) => {$(
        impl<const L: usize> $tr for F64s<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(o, |a, b| a $op b)
            }
        }
        impl<const L: usize> $tr<f64> for F64s<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: f64) -> Self {
                self.map(|a| a $op o)
            }
        }
    )*};
}
lane_ops!(Add add +, Sub sub -, Mul mul *, Div div /);

macro_rules! lane_assign {
    ($($tr:ident $f:ident $op:tt),*) => {$(
        impl<const L: usize> $tr for F64s<L> {
            #[inline(always)]
            fn $f(&mut self, o: Self) {
                *self = *self $op o;
            }
        }
    )*};
}
lane_assign!(AddAssign add_assign +, SubAssign sub_assign -, MulAssign mul_assign *);

impl<const L: usize> Neg for F64s<L> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|a| -a)
    }
}

macro_rules! mask_ops {
    ($($tr:ident $f:ident $op:tt),*) => {$(
        impl<const L: usize> $tr for LaneMask<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                let mut r = self.0;
                for (v, b) in r.iter_mut().zip(o.0) {
                    *v $op b;
                }
                LaneMask(r)
            }
        }
    )*};
}
mask_ops!(BitAnd bitand &=, BitOr bitor |=);

impl<const L: usize> Not for LaneMask<L> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        let mut r = self.0;
        for v in r.iter_mut() {
            *v = !*v;
        }
        LaneMask(r)
    }
}

impl<const L: usize> Real for F64s<L> {
    type Value = Self;
    #[inline(always)]
    fn cst(x: f64) -> Self {
        F64s::splat(x)
    }
    #[inline(always)]
    fn value(self) -> Self {
        self
    }
    #[inline(always)]
    fn sin(self) -> Self {
        self.map(<f64 as Real>::sin)
    }
    #[inline(always)]
    fn cos(self) -> Self {
        self.map(<f64 as Real>::cos)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (mut s, mut c) = ([0.0; L], [0.0; L]);
        for i in 0..L {
            (s[i], c[i]) = <f64 as Real>::sin_cos(self.0[i]);
        }
        (F64s(s), F64s(c))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        self.map(<f64 as Real>::sqrt)
    }
    #[inline(always)]
    fn asin(self) -> Self {
        self.map(<f64 as Real>::asin)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        self.zip(x, <f64 as Real>::atan2)
    }
    #[inline(always)]
    fn tanh(self) -> Self {
        self.map(<f64 as Real>::tanh)
    }
}

impl<const L: usize> Lanes for F64s<L> {
    type Mask = LaneMask<L>;
    type Failed = LaneMask<L>;
    #[inline(always)]
    fn gt(self, o: Self) -> LaneMask<L> {
        self.cmp(o, |a, b| a > b)
    }
    #[inline(always)]
    fn ge(self, o: Self) -> LaneMask<L> {
        self.cmp(o, |a, b| a >= b)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> LaneMask<L> {
        self.cmp(o, |a, b| a < b)
    }
    #[inline(always)]
    fn le(self, o: Self) -> LaneMask<L> {
        self.cmp(o, |a, b| a <= b)
    }
    #[inline(always)]
    fn is_finite(self) -> LaneMask<L> {
        self.cmp(self, |a, _| a.is_finite())
    }
    #[inline(always)]
    fn abs(self) -> Self {
        self.map(f64::abs)
    }
    #[inline(always)]
    fn select(m: LaneMask<L>, a: Self, b: Self) -> Self {
        let mut r = b.0;
        for ((r, m), a) in r.iter_mut().zip(m.0).zip(a.0) {
            if m {
                *r = a;
            }
        }
        F64s(r)
    }
    #[inline(always)]
    fn check(failed: &mut LaneMask<L>, ok: LaneMask<L>, _: KinError) -> Result<(), KinError> {
        *failed = *failed | !ok;
        Ok(())
    }
    #[inline(always)]
    fn any(m: LaneMask<L>) -> bool {
        m.0.iter().any(|b| *b)
    }
}
