//! A minimal 3-vector over any [`Real`], for the generic model code.
//!
//! The public f64 API speaks nalgebra; this type only exists so that dual
//! numbers can flow through the geometry without nalgebra's scalar traits.
use crate::real::{Real, Single};
use core::ops::{Add, Mul, Neg, Sub};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct V3<T> {
    pub x: T,
    pub y: T,
    pub z: T,
}

impl<T: Real> V3<T> {
    #[inline(always)]
    pub fn new(x: T, y: T, z: T) -> Self {
        Self { x, y, z }
    }
    #[inline(always)]
    pub fn cst(x: f64, y: f64, z: f64) -> Self {
        Self::new(T::cst(x), T::cst(y), T::cst(z))
    }
    #[inline(always)]
    pub fn dot(self, o: Self) -> T {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    #[inline(always)]
    pub fn norm(self) -> T {
        self.dot(self).sqrt()
    }
    #[inline(always)]
    pub fn scale(self, s: T) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
    #[inline(always)]
    pub fn map<U>(self, f: impl Fn(T) -> U) -> V3<U> {
        V3 {
            x: f(self.x),
            y: f(self.y),
            z: f(self.z),
        }
    }
    /// The same vector in nalgebra's type.
    #[inline(always)]
    pub fn na(self) -> nalgebra::Vector3<T>
    where
        T: nalgebra::Scalar,
    {
        nalgebra::Vector3::new(self.x, self.y, self.z)
    }
}

impl<T: Single> V3<T> {
    /// The value part, as nalgebra's f64 vector.
    #[inline(always)]
    pub fn re(self) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::new(self.x.re(), self.y.re(), self.z.re())
    }
}

impl<T: nalgebra::Scalar + Copy> V3<T> {
    #[inline(always)]
    pub fn from_na(v: &nalgebra::Vector3<T>) -> Self {
        Self {
            x: v.x,
            y: v.y,
            z: v.z,
        }
    }
}

impl<T: Real> Add for V3<T> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl<T: Real> Sub for V3<T> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl<T: Real> Neg for V3<T> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y, -self.z)
    }
}
impl<T: Real> Mul<f64> for V3<T> {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: f64) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
}
