//! Forward-mode dual numbers, `no_std` and allocation-free.
//!
//! `Dual<T, N>` carries a value and `N` directional derivatives. `T` may itself
//! be a dual, which is how the dynamics obtain second derivatives (the
//! Coriolis terms and the momentum observer's bias) from the same generic
//! kinematics that gives the positions. `num-dual` would do the same but needs
//! `std`; the tests check this type against it.
use crate::real::Real;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// `re + sum_i eps[i] * e_i` with `e_i e_j = 0`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual<T, const N: usize> {
    pub re: T,
    pub eps: [T; N],
}

impl<T: Real, const N: usize> Dual<T, N> {
    /// The `i`-th independent variable with value `re`.
    #[inline(always)]
    pub fn var(re: T, i: usize) -> Self {
        let mut eps = [T::cst(0.0); N];
        eps[i] = T::cst(1.0);
        Self { re, eps }
    }
    #[inline(always)]
    pub fn new(re: T, eps: [T; N]) -> Self {
        Self { re, eps }
    }
    /// Chain rule: `f(self)` given `f(re)` and `f'(re)`.
    #[inline(always)]
    fn chain(self, f: T, df: T) -> Self {
        let mut eps = self.eps;
        for e in eps.iter_mut() {
            *e *= df;
        }
        Self { re: f, eps }
    }
}

impl<T: Real, const N: usize> Add for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        let mut eps = self.eps;
        for (e, b) in eps.iter_mut().zip(o.eps) {
            *e += b;
        }
        Self {
            re: self.re + o.re,
            eps,
        }
    }
}
impl<T: Real, const N: usize> Sub for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        let mut eps = self.eps;
        for (e, b) in eps.iter_mut().zip(o.eps) {
            *e -= b;
        }
        Self {
            re: self.re - o.re,
            eps,
        }
    }
}
impl<T: Real, const N: usize> Mul for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        let mut eps = self.eps;
        for (e, b) in eps.iter_mut().zip(o.eps) {
            *e = *e * o.re + self.re * b;
        }
        Self {
            re: self.re * o.re,
            eps,
        }
    }
}
impl<T: Real, const N: usize> Div for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        let inv = o.re.recip();
        let re = self.re * inv;
        let mut eps = self.eps;
        for (e, b) in eps.iter_mut().zip(o.eps) {
            *e = (*e - re * b) * inv;
        }
        Self { re, eps }
    }
}
impl<T: Real, const N: usize> Neg for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        let mut eps = self.eps;
        for e in eps.iter_mut() {
            *e = -*e;
        }
        Self { re: -self.re, eps }
    }
}
impl<T: Real, const N: usize> Add<f64> for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: f64) -> Self {
        Self {
            re: self.re + o,
            eps: self.eps,
        }
    }
}
impl<T: Real, const N: usize> Sub<f64> for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: f64) -> Self {
        Self {
            re: self.re - o,
            eps: self.eps,
        }
    }
}
impl<T: Real, const N: usize> Mul<f64> for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: f64) -> Self {
        let mut eps = self.eps;
        for e in eps.iter_mut() {
            *e = *e * o;
        }
        Self {
            re: self.re * o,
            eps,
        }
    }
}
impl<T: Real, const N: usize> Div<f64> for Dual<T, N> {
    type Output = Self;
    #[inline(always)]
    fn div(self, o: f64) -> Self {
        self * (1.0 / o)
    }
}
impl<T: Real, const N: usize> AddAssign for Dual<T, N> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl<T: Real, const N: usize> SubAssign for Dual<T, N> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}
impl<T: Real, const N: usize> MulAssign for Dual<T, N> {
    #[inline(always)]
    fn mul_assign(&mut self, o: Self) {
        *self = *self * o;
    }
}

impl<T: Real, const N: usize> Real for Dual<T, N> {
    type Value = T::Value;
    #[inline(always)]
    fn cst(x: f64) -> Self {
        Self {
            re: T::cst(x),
            eps: [T::cst(0.0); N],
        }
    }
    #[inline(always)]
    fn value(self) -> T::Value {
        self.re.value()
    }
    #[inline(always)]
    fn sin(self) -> Self {
        let (s, c) = self.re.sin_cos();
        self.chain(s, c)
    }
    #[inline(always)]
    fn cos(self) -> Self {
        let (s, c) = self.re.sin_cos();
        self.chain(c, -s)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (self.chain(s, c), self.chain(c, -s))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        let r = self.re.sqrt();
        self.chain(r, (r * 2.0).recip())
    }
    #[inline(always)]
    fn asin(self) -> Self {
        let d = (T::cst(1.0) - self.re * self.re).sqrt().recip();
        self.chain(self.re.asin(), d)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        // d atan2(y, x) = (x dy - y dx) / (x^2 + y^2)
        let y = self;
        let inv = (x.re * x.re + y.re * y.re).recip();
        let mut eps = y.eps;
        for (e, dx) in eps.iter_mut().zip(x.eps) {
            *e = (x.re * *e - y.re * dx) * inv;
        }
        Self {
            re: y.re.atan2(x.re),
            eps,
        }
    }
    #[inline(always)]
    fn tanh(self) -> Self {
        let t = self.re.tanh();
        self.chain(t, T::cst(1.0) - t * t)
    }
}
