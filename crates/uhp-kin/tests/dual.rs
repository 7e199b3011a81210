//! Our no_std dual numbers against num-dual: implement `Real` for num-dual's
//! types and run the same generic linkage through both.
use nalgebra::Vector2;
use num_dual::{Dual64, DualNum, HyperDual64};
use uhp_kin::{linkage, Dual, Params, Real};

/// num-dual's numbers behind a newtype (the orphan rule forbids `impl Real`
/// for a foreign type directly).
#[derive(Clone, Copy, Debug)]
struct W<T>(T);

macro_rules! impl_real {
    ($t:ty) => {
        impl std::ops::Add for W<$t> {
            type Output = Self;
            fn add(self, o: Self) -> Self {
                W(self.0 + o.0)
            }
        }
        impl std::ops::Sub for W<$t> {
            type Output = Self;
            fn sub(self, o: Self) -> Self {
                W(self.0 - o.0)
            }
        }
        impl std::ops::Mul for W<$t> {
            type Output = Self;
            fn mul(self, o: Self) -> Self {
                W(self.0 * o.0)
            }
        }
        impl std::ops::Div for W<$t> {
            type Output = Self;
            fn div(self, o: Self) -> Self {
                W(self.0 / o.0)
            }
        }
        impl std::ops::Neg for W<$t> {
            type Output = Self;
            fn neg(self) -> Self {
                W(-self.0)
            }
        }
        impl std::ops::AddAssign for W<$t> {
            fn add_assign(&mut self, o: Self) {
                self.0 = self.0 + o.0
            }
        }
        impl std::ops::SubAssign for W<$t> {
            fn sub_assign(&mut self, o: Self) {
                self.0 = self.0 - o.0
            }
        }
        impl std::ops::MulAssign for W<$t> {
            fn mul_assign(&mut self, o: Self) {
                self.0 = self.0 * o.0
            }
        }
        impl std::ops::Add<f64> for W<$t> {
            type Output = Self;
            fn add(self, o: f64) -> Self {
                W(self.0 + o)
            }
        }
        impl std::ops::Sub<f64> for W<$t> {
            type Output = Self;
            fn sub(self, o: f64) -> Self {
                W(self.0 - o)
            }
        }
        impl std::ops::Mul<f64> for W<$t> {
            type Output = Self;
            fn mul(self, o: f64) -> Self {
                W(self.0 * o)
            }
        }
        impl std::ops::Div<f64> for W<$t> {
            type Output = Self;
            fn div(self, o: f64) -> Self {
                W(self.0 / o)
            }
        }
        impl Real for W<$t> {
            type Value = f64;
            fn cst(x: f64) -> Self {
                W(<$t>::from(x))
            }
            fn value(self) -> f64 {
                self.0.re
            }
            fn sin(self) -> Self {
                W(self.0.sin())
            }
            fn cos(self) -> Self {
                W(self.0.cos())
            }
            fn sin_cos(self) -> (Self, Self) {
                let (s, c) = self.0.sin_cos();
                (W(s), W(c))
            }
            fn sqrt(self) -> Self {
                W(self.0.sqrt())
            }
            fn asin(self) -> Self {
                W(self.0.asin())
            }
            fn atan2(self, x: Self) -> Self {
                // atan2(y, x) = 2 atan(y / (sqrt(x^2 + y^2) + x)), valid off the negative x axis.
                let r = (x.0 * x.0 + self.0 * self.0).sqrt();
                W((self.0 / (r + x.0)).atan() * 2.0)
            }
            fn tanh(self) -> Self {
                W(self.0.tanh())
            }
        }
    };
}
impl_real!(Dual64);
impl_real!(HyperDual64);

#[test]
fn first_derivatives_agree_with_num_dual() {
    let p = Params::default();
    for q in [
        Vector2::new(0.1, -0.05),
        Vector2::new(-0.2, 0.15),
        Vector2::new(0.0, 0.28),
    ] {
        for i in 0..2 {
            let ours = {
                let a = if i == 0 {
                    Dual::<f64, 1>::var(q[0], 0)
                } else {
                    Dual::cst(q[0])
                };
                let b = if i == 1 {
                    Dual::<f64, 1>::var(q[1], 0)
                } else {
                    Dual::cst(q[1])
                };
                linkage(&p, a, b).unwrap()
            };
            let theirs = {
                let a = W(if i == 0 {
                    Dual64::from(q[0]).derivative()
                } else {
                    Dual64::from(q[0])
                });
                let b = W(if i == 1 {
                    Dual64::from(q[1]).derivative()
                } else {
                    Dual64::from(q[1])
                });
                linkage(&p, a, b).unwrap()
            };
            for (o, t) in [
                (ours.x_cn.x, theirs.x_cn.x),
                (ours.x_cn.y, theirs.x_cn.y),
                (ours.x_cn.z, theirs.x_cn.z),
                (ours.u_t.x, theirs.u_t.x),
                (ours.u_t.y, theirs.u_t.y),
                (ours.centres[2].z, theirs.centres[2].z),
            ] {
                assert!((o.re - t.0.re).abs() < 1e-14);
                let d = t.0.eps;
                assert!((o.eps[0] - d).abs() < 1e-12, "{} vs {}", o.eps[0], d);
            }
        }
    }
}

#[test]
fn nested_duals_give_the_second_derivatives_of_hyperdual() {
    let p = Params::default();
    let q = Vector2::new(0.12, -0.07);
    type N = Dual<Dual<f64, 1>, 1>;
    // d^2 / (dq0 dq1)
    let a = N::new(Dual::new(q[0], [1.0]), [Dual::cst(0.0)]);
    let b = N::new(Dual::new(q[1], [0.0]), [Dual::cst(1.0)]);
    let ours = linkage(&p, a, b).unwrap();
    let ha = W(HyperDual64::from(q[0]).derivative1());
    let hb = W(HyperDual64::from(q[1]).derivative2());
    let theirs = linkage(&p, ha, hb).unwrap();
    for (o, t) in [
        (ours.x_cn.x, theirs.x_cn.x),
        (ours.x_cn.z, theirs.x_cn.z),
        (ours.u_t.y, theirs.u_t.y),
    ] {
        let d = t.0.eps1eps2;
        assert!(
            (o.eps[0].eps[0] - d).abs() < 1e-10,
            "{} vs {}",
            o.eps[0].eps[0],
            d
        );
    }
}
