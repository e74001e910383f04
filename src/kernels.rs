//! TEMPORARY (not committed): std-based lane-wise stand-ins until the kernels land.
use crate::lanes::Real;
macro_rules! lanewise1 {
    ($name:ident, $f:expr) => {
        #[inline(always)]
        pub fn $name<R: Real>(x: R) -> R {
            let mut o = x;
            for i in 0..R::LANES {
                o.set_lane(i, $f(x.lane(i)));
            }
            o
        }
    };
}
lanewise1!(sin, f64::sin);
lanewise1!(cos, f64::cos);
lanewise1!(asin, f64::asin);
lanewise1!(tanh, f64::tanh);
lanewise1!(exp, f64::exp);
lanewise1!(ln, f64::ln);
#[inline(always)]
pub fn sin_cos<R: Real>(x: R) -> (R, R) {
    let (mut s, mut c) = (x, x);
    for i in 0..R::LANES {
        let (a, b) = x.lane(i).sin_cos();
        s.set_lane(i, a);
        c.set_lane(i, b);
    }
    (s, c)
}
#[inline(always)]
pub fn atan2<R: Real>(y: R, x: R) -> R {
    let mut o = x;
    for i in 0..R::LANES {
        o.set_lane(i, y.lane(i).atan2(x.lane(i)));
    }
    o
}
#[inline(always)]
pub fn hypot<R: Real>(y: R, x: R) -> R {
    let mut o = x;
    for i in 0..R::LANES {
        o.set_lane(i, y.lane(i).hypot(x.lane(i)));
    }
    o
}
#[inline(always)]
pub fn pow<R: Real>(y: R, x: R) -> R {
    let mut o = x;
    for i in 0..R::LANES {
        o.set_lane(i, y.lane(i).powf(x.lane(i)));
    }
    o
}
