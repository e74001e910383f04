//! The transcendental kernels of `uuv_gym::math::kernels`: accuracy against `std` on dense grids
//! and at special values (the measured maximum ulp error of each kernel is printed, run
//! with `--nocapture` to see it), and bitwise equality of the `Lanes<4>` / `Lanes<8>`
//! versions (also compiled under `avx2` / `avx512f`) with the `f64` version.

use proptest::prelude::*;
use uuv_gym::math::kernels;
use uuv_gym::math::lanes::{Lanes, Real};

// ---------------------------------------------------------------------------------------
// helpers
// ---------------------------------------------------------------------------------------

/// splitmix64: a small deterministic generator.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    /// ±10^u, u uniform in [lo, hi].
    fn log_mag(&mut self, lo: f64, hi: f64) -> f64 {
        let v = 10f64.powf(self.uniform(lo, hi));
        if self.next() & 1 == 1 {
            -v
        } else {
            v
        }
    }
}

/// Distance in ulp between two results: 0 for two NaNs, `u64::MAX` for a NaN and a
/// number and for zeros of opposite signs, else the distance of the ordered bit patterns.
fn ulp(a: f64, b: f64) -> u64 {
    if a.is_nan() || b.is_nan() {
        return if a.is_nan() && b.is_nan() {
            0
        } else {
            u64::MAX
        };
    }
    if a == 0.0 && b == 0.0 {
        return if a.to_bits() == b.to_bits() {
            0
        } else {
            u64::MAX
        };
    }
    let ord = |x: f64| -> i128 {
        let b = x.to_bits();
        if b >> 63 == 1 {
            -((b & 0x7FFF_FFFF_FFFF_FFFF) as i128)
        } else {
            b as i128
        }
    };
    (ord(a) - ord(b)).unsigned_abs() as u64
}

/// Max ulp error of `f` against `g` over `xs`, asserted <= `bound`; prints it.
fn check1(
    name: &str,
    f: impl Fn(f64) -> f64,
    g: impl Fn(f64) -> f64,
    xs: &[f64],
    bound: u64,
) -> u64 {
    let mut worst = (0u64, 0.0f64);
    for &x in xs {
        let (a, b) = (f(x), g(x));
        let d = ulp(a, b);
        assert!(
            d <= bound,
            "{name}({x:e} = {:#x}): {a:e} vs std {b:e}, {d} ulp",
            x.to_bits()
        );
        if d > worst.0 {
            worst = (d, x);
        }
    }
    println!(
        "{name:8} max {} ulp over {} points (at x = {:e}: {:e}, std {:e})",
        worst.0,
        xs.len(),
        worst.1,
        f(worst.1),
        g(worst.1)
    );
    worst.0
}

/// Max ulp error of `f` against `g` over pairs, asserted <= `bound(x, y)`; prints it.
fn check2(
    name: &str,
    f: impl Fn(f64, f64) -> f64,
    g: impl Fn(f64, f64) -> f64,
    xs: &[(f64, f64)],
    bound: impl Fn(f64, f64) -> u64,
) -> u64 {
    let mut worst = (0u64, (0.0f64, 0.0f64));
    for &(x, y) in xs {
        let (a, b) = (f(x, y), g(x, y));
        let d = ulp(a, b);
        assert!(
            d <= bound(x, y),
            "{name}({x:e}, {y:e}): {a:e} vs std {b:e}, {d} ulp"
        );
        if d > worst.0 {
            worst = (d, (x, y));
        }
    }
    let (x, y) = worst.1;
    println!(
        "{name:8} max {} ulp over {} points (at {x:e}, {y:e}: {:e}, std {:e})",
        worst.0,
        xs.len(),
        f(x, y),
        g(x, y)
    );
    worst.0
}

const N: usize = 400_000;

/// Special values common to every kernel.
fn specials() -> Vec<f64> {
    let mut v = vec![
        0.0,
        -0.0,
        f64::MIN_POSITIVE,
        f64::MIN_POSITIVE / 3.0,
        f64::from_bits(1),
        f64::MAX,
        f64::EPSILON,
        1e-300,
        1e-20,
        1e-8,
        0.5,
        1.0,
        2.0,
        std::f64::consts::PI,
        std::f64::consts::FRAC_PI_2,
        std::f64::consts::FRAC_PI_4,
        10.0,
        100.0,
        1e6,
        1e10,
        1e15,
        1e22,
        1e100,
        1e300,
        f64::INFINITY,
        f64::NAN,
    ];
    let neg: Vec<f64> = v.iter().map(|x| -x).collect();
    v.extend(neg);
    v
}

fn grid(rng: &mut Rng, n: usize, a: f64, b: f64) -> Vec<f64> {
    (0..n).map(|_| rng.uniform(a, b)).collect()
}

fn logs(rng: &mut Rng, n: usize, lo: f64, hi: f64) -> Vec<f64> {
    (0..n).map(|_| rng.log_mag(lo, hi)).collect()
}

/// Random bit patterns (every exponent, NaN and inf included).
fn raw_bits(rng: &mut Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| f64::from_bits(rng.next())).collect()
}

// ---------------------------------------------------------------------------------------
// accuracy against std
// ---------------------------------------------------------------------------------------

#[test]
fn sin_cos_vs_std() {
    let mut rng = Rng(1);
    let mut xs = grid(&mut rng, N, -10.0, 10.0);
    xs.extend(logs(&mut rng, N, -12.0, 22.0));
    xs.extend(logs(&mut rng, N / 4, 22.0, 308.0));
    xs.extend(raw_bits(&mut rng, N / 4));
    // multiples of pi/2 (as doubles), small and large k
    xs.extend((1..200_000).map(|k| k as f64 * std::f64::consts::FRAC_PI_2));
    xs.extend((0..100_000).map(|_| {
        let k = (rng.next() >> (4 + rng.next() % 60)) as f64;
        k * std::f64::consts::FRAC_PI_2
    }));
    // neighbours of 2^23 (the Payne-Hanek threshold) and of pi/4 multiples
    xs.extend((0..2000).map(|i| f64::from_bits(8_388_608f64.to_bits() - 1000 + i)));
    xs.extend((1..20_000).map(|k| k as f64 * std::f64::consts::FRAC_PI_4));
    // the closest double to a multiple of pi/2 known (Kahan, Muller): 6381956970095103 2^797
    xs.extend(specials());
    let ms = check1("sin", kernels::sin, f64::sin, &xs, 2);
    let mc = check1("cos", kernels::cos, f64::cos, &xs, 2);
    assert!(
        ms <= 1 && mc <= 1,
        "measured bound in the module table exceeded"
    );
    // The double closest to a multiple of pi/2 (Kahan, Muller): 6381956970095103 2^797,
    // cos = -4.6871659242546276e-19 (mpmath, 3000 bits; glibc is 8 ulp off here).
    let x = 6_381_956_970_095_103.0 * 2f64.powi(797);
    assert_eq!(kernels::cos(x), -4.687_165_924_254_628e-19);
    assert_eq!(kernels::sin(x), 1.0);
    // exact special values
    assert_eq!(kernels::sin(-0.0f64).to_bits(), (-0.0f64).to_bits());
    assert_eq!(kernels::sin(0.0f64).to_bits(), 0);
    assert_eq!(kernels::cos(-0.0f64), 1.0);
    for x in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN, -f64::NAN] {
        let (s, c) = kernels::sin_cos(x);
        assert_eq!(
            (s.to_bits(), c.to_bits()),
            (f64::NAN.to_bits(), f64::NAN.to_bits())
        );
    }
    // odd / even bit for bit; finite for every finite x
    for &x in &xs {
        let (s, c) = kernels::sin_cos(x);
        let (sn, cn) = kernels::sin_cos(-x);
        if x.is_finite() {
            assert_eq!(s.to_bits(), (-sn).to_bits());
            assert_eq!(c.to_bits(), cn.to_bits());
        }
        if x.is_finite() {
            assert!(s.abs() <= 1.0 && c.abs() <= 1.0, "{x:e}");
        }
    }
}

#[test]
fn atan_atan2_vs_std() {
    let mut rng = Rng(2);
    let mut xs = grid(&mut rng, N, -4.0, 4.0);
    xs.extend(logs(&mut rng, N, -300.0, 300.0));
    xs.extend(raw_bits(&mut rng, N / 4));
    xs.extend(specials());
    let m = check1("atan", kernels::atan, f64::atan, &xs, 2);
    assert!(m <= 1);
    let mut ps: Vec<(f64, f64)> = (0..N)
        .map(|_| {
            let t = rng.uniform(-4.0, 4.0);
            let r = rng.log_mag(-5.0, 5.0).abs();
            (r * t.sin(), r * t.cos())
        })
        .collect();
    ps.extend((0..N).map(|_| (rng.log_mag(-300.0, 300.0), rng.log_mag(-300.0, 300.0))));
    ps.extend((0..N / 4).map(|_| (f64::from_bits(rng.next()), f64::from_bits(rng.next()))));
    let sp = specials();
    for &y in &sp {
        for &x in &sp {
            ps.push((y, x));
        }
    }
    let m = check2("atan2", kernels::atan2, f64::atan2, &ps, |_, _| 2);
    assert!(m <= 1);
    // special cases bit for bit (C99 Annex F)
    for &y in &sp {
        for &x in &sp {
            let exact = y == 0.0
                || x == 0.0
                || y.is_infinite()
                || x.is_infinite()
                || y.is_nan()
                || x.is_nan();
            if exact {
                let (a, b) = (kernels::atan2(y, x), y.atan2(x));
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "atan2({y:e}, {x:e}) = {a:e}, std {b:e}"
                );
            }
        }
    }
}

#[test]
fn asin_vs_std() {
    let mut rng = Rng(3);
    let mut xs = grid(&mut rng, N, -1.0, 1.0);
    xs.extend(
        logs(&mut rng, N / 2, -310.0, 0.0)
            .into_iter()
            .filter(|x| x.abs() <= 1.0),
    );
    // near ±1
    xs.extend((0..N / 2).map(|_| {
        let v = 1.0 - 10f64.powf(rng.uniform(-16.5, -0.3));
        if rng.next() & 1 == 1 {
            -v
        } else {
            v
        }
    }));
    xs.extend((0..5000).map(|i| f64::from_bits(1f64.to_bits() - i)));
    xs.extend([
        0.5,
        -0.5,
        0.975,
        -0.975,
        1.0 + f64::EPSILON,
        -1.0 - f64::EPSILON,
        2.0,
        -1e300,
    ]);
    xs.extend(specials());
    let m = check1("asin", kernels::asin, f64::asin, &xs, 2);
    assert!(m <= 1);
    assert_eq!(kernels::asin(-0.0f64).to_bits(), (-0.0f64).to_bits());
    assert_eq!(kernels::asin(1.0f64), std::f64::consts::FRAC_PI_2);
    assert_eq!(kernels::asin(-1.0f64), -std::f64::consts::FRAC_PI_2);
    assert!(kernels::asin(1.0 + f64::EPSILON).is_nan());
}

#[test]
fn exp_expm1_tanh_vs_std() {
    let mut rng = Rng(4);
    let mut xs = grid(&mut rng, N, -750.0, 712.0);
    xs.extend(grid(&mut rng, N / 2, -2.0, 2.0));
    xs.extend(logs(&mut rng, N, -320.0, 3.0));
    xs.extend(raw_bits(&mut rng, N / 8));
    xs.extend([
        709.782712893384,
        709.7827128933841,
        -745.1332191019411,
        -745.1332191019412,
        -708.4,
        -708.39,
    ]);
    xs.extend(specials());
    let m = check1("exp", kernels::exp, f64::exp, &xs, 2);
    assert!(m <= 1);
    let m = check1("expm1", kernels::expm1, f64::exp_m1, &xs, 2);
    assert!(m <= 1);
    let mut ts = grid(&mut rng, N, -25.0, 25.0);
    ts.extend(grid(&mut rng, N / 2, -1.2, 1.2));
    ts.extend(logs(&mut rng, N, -320.0, 3.0));
    ts.extend(specials());
    // std's tanh is itself up to 2 ulp off (e.g. at -0.485569314603025, where this
    // kernel is 0.25 ulp from the exact value and glibc 1.75 ulp): bound 3 against std.
    check1("tanh", kernels::tanh, f64::tanh, &ts, 3);
    assert_eq!(kernels::exp(0.0f64), 1.0);
    assert_eq!(kernels::exp(f64::NEG_INFINITY), 0.0);
    assert_eq!(kernels::exp(f64::INFINITY), f64::INFINITY);
    assert_eq!(kernels::exp(1000.0f64), f64::INFINITY);
    assert_eq!(kernels::exp(-1000.0f64).to_bits(), 0);
    assert_eq!(kernels::expm1(-0.0f64).to_bits(), (-0.0f64).to_bits());
    assert_eq!(kernels::tanh(-0.0f64).to_bits(), (-0.0f64).to_bits());
    assert_eq!(kernels::tanh(f64::NEG_INFINITY), -1.0);
    for x in [f64::NAN, -f64::NAN] {
        for v in [kernels::exp(x), kernels::expm1(x), kernels::tanh(x)] {
            assert_eq!(v.to_bits(), f64::NAN.to_bits());
        }
    }
}

#[test]
fn ln_vs_std() {
    let mut rng = Rng(5);
    let mut xs: Vec<f64> = logs(&mut rng, N, -308.0, 308.0)
        .into_iter()
        .map(f64::abs)
        .collect();
    xs.extend(grid(&mut rng, N, 0.0, 10.0));
    // subnormals
    xs.extend((0..N / 4).map(|_| f64::from_bits(rng.next() >> 12)));
    // near 1
    xs.extend((0..N / 2).map(|_| 1.0 + rng.log_mag(-16.0, -0.5)));
    xs.extend((0..4000).map(|i| f64::from_bits(1f64.to_bits() - 2000 + i)));
    xs.extend(raw_bits(&mut rng, N / 8));
    xs.extend(specials());
    let m = check1("ln", kernels::ln, f64::ln, &xs, 2);
    assert!(m <= 1);
    assert_eq!(kernels::ln(1.0f64).to_bits(), 0);
    assert_eq!(kernels::ln(0.0f64), f64::NEG_INFINITY);
    assert_eq!(kernels::ln(-0.0f64), f64::NEG_INFINITY);
    assert_eq!(kernels::ln(f64::INFINITY), f64::INFINITY);
    assert_eq!(kernels::ln(-1.0f64).to_bits(), f64::NAN.to_bits());
}

#[test]
fn pow_vs_std() {
    let mut rng = Rng(6);
    // the range of gain scheduling
    let ps: Vec<(f64, f64)> = (0..N)
        .map(|_| (rng.uniform(1.0, 100.0), rng.uniform(-1.0, 1.0)))
        .collect();
    let m = check2("pow", kernels::pow, f64::powf, &ps, |_, _| 2);
    assert!(m <= 1);
    let ps: Vec<(f64, f64)> = (0..N)
        .map(|_| (rng.log_mag(-3.0, 3.0).abs(), rng.uniform(-4.0, 4.0)))
        .collect();
    let m = check2("pow wide", kernels::pow, f64::powf, &ps, |_, _| 2);
    assert!(m <= 1);
    // the documented bound 2 + |y|/128 ulp everywhere (|y ln x| up to the overflow limit)
    let mut ps: Vec<(f64, f64)> = (0..N)
        .map(|_| {
            let x = rng.log_mag(-300.0, 300.0).abs();
            let lim = 740.0 / x.ln().abs();
            (x, rng.uniform(-lim, lim))
        })
        .collect();
    ps.extend((0..N / 4).map(|_| (f64::from_bits(rng.next() >> 1), f64::from_bits(rng.next()))));
    let sp = specials();
    for &y in &sp {
        for &x in &sp {
            ps.push((x, y));
        }
    }
    check2("pow all", kernels::pow, f64::powf, &ps, |_, y| {
        if y.is_finite() {
            2u64.saturating_add((y.abs() / 32.0).ceil() as u64)
        } else {
            2
        }
    });
    assert_eq!(kernels::pow(1.0f64, f64::NAN), 1.0);
    assert_eq!(kernels::pow(f64::NAN, 0.0f64), 1.0);
    assert_eq!(kernels::pow(2.0f64, 10.0), 1024.0);
    assert_eq!(kernels::pow(-2.0f64, 0.5).to_bits(), f64::NAN.to_bits());
    assert_eq!(kernels::pow(-2.0f64, 3.0), -8.0);
    assert_eq!(kernels::pow(-0.0f64, -3.0), f64::NEG_INFINITY);
    assert_eq!(kernels::pow(-1.0f64, f64::INFINITY), 1.0);
    // negative x, integer y
    let ps: Vec<(f64, f64)> = (0..N / 4)
        .map(|_| {
            (
                -rng.log_mag(-3.0, 3.0).abs(),
                (rng.uniform(-60.0, 60.0)).round(),
            )
        })
        .collect();
    check2("pow x<0", kernels::pow, f64::powf, &ps, |_, _| 4);
}

#[test]
fn hypot_vs_std() {
    let mut rng = Rng(7);
    let mut ps: Vec<(f64, f64)> = (0..N)
        .map(|_| (rng.uniform(-10.0, 10.0), rng.uniform(-10.0, 10.0)))
        .collect();
    ps.extend((0..N).map(|_| (rng.log_mag(-320.0, 308.0), rng.log_mag(-320.0, 308.0))));
    ps.extend((0..N).map(|_| {
        let a = rng.log_mag(-320.0, 308.0);
        (a, a * rng.log_mag(-20.0, 0.0))
    }));
    ps.extend((0..N / 4).map(|_| (f64::from_bits(rng.next()), f64::from_bits(rng.next()))));
    let sp = specials();
    for &y in &sp {
        for &x in &sp {
            ps.push((x, y));
        }
    }
    let m = check2("hypot", kernels::hypot, f64::hypot, &ps, |_, _| 2);
    assert!(m <= 1);
    assert_eq!(kernels::hypot(f64::INFINITY, f64::NAN), f64::INFINITY);
    assert_eq!(kernels::hypot(f64::NAN, f64::NEG_INFINITY), f64::INFINITY);
    assert_eq!(kernels::hypot(f64::MAX, f64::MAX), f64::INFINITY);
    assert_eq!(kernels::hypot(3e-320f64, 4e-320), 5e-320);
}

// ---------------------------------------------------------------------------------------
// lanes against scalar, bit for bit
// ---------------------------------------------------------------------------------------

#[derive(Clone, Copy, Debug)]
enum K {
    Sin,
    Cos,
    Atan,
    Atan2,
    Asin,
    Exp,
    Expm1,
    Tanh,
    Ln,
    Pow,
    Hypot,
}
const ALL: [K; 11] = [
    K::Sin,
    K::Cos,
    K::Atan,
    K::Atan2,
    K::Asin,
    K::Exp,
    K::Expm1,
    K::Tanh,
    K::Ln,
    K::Pow,
    K::Hypot,
];

#[inline(always)]
fn apply<R: Real>(k: K, a: R, b: R) -> R {
    match k {
        K::Sin => kernels::sin(a),
        K::Cos => kernels::cos(a),
        K::Atan => kernels::atan(a),
        K::Atan2 => kernels::atan2(a, b),
        K::Asin => kernels::asin(a),
        K::Exp => kernels::exp(a),
        K::Expm1 => kernels::expm1(a),
        K::Tanh => kernels::tanh(a),
        K::Ln => kernels::ln(a),
        K::Pow => kernels::pow(a, b),
        K::Hypot => kernels::hypot(a, b),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn apply_avx2(k: K, a: Lanes<4>, b: Lanes<4>) -> Lanes<4> {
    apply(k, a, b)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn apply_avx512(k: K, a: Lanes<8>, b: Lanes<8>) -> Lanes<8> {
    apply(k, a, b)
}

/// Inputs mixing special values, random bit patterns and each kernel's usual range.
fn lane_inputs(rng: &mut Rng, n: usize) -> Vec<(f64, f64)> {
    let sp = specials();
    (0..n)
        .map(|_| {
            let mut pick = || match rng.next() % 6 {
                0 => sp[(rng.next() % sp.len() as u64) as usize],
                1 => f64::from_bits(rng.next()),
                2 => rng.uniform(-1.0, 1.0),
                3 => rng.uniform(-10.0, 10.0),
                4 => rng.uniform(0.0, 100.0),
                _ => rng.log_mag(-300.0, 300.0),
            };
            (pick(), pick())
        })
        .collect()
}

fn compare_lanes<const L: usize>(
    k: K,
    ins: &[(f64, f64)],
    f: impl Fn(K, Lanes<L>, Lanes<L>) -> Lanes<L>,
) {
    for c in ins.chunks_exact(L) {
        let a = Lanes::<L>(std::array::from_fn(|i| c[i].0));
        let b = Lanes::<L>(std::array::from_fn(|i| c[i].1));
        let r = f(k, a, b);
        for (i, (&(x, y), &v)) in c.iter().zip(r.0.iter()).enumerate() {
            let s = apply::<f64>(k, x, y);
            assert_eq!(
                v.to_bits(),
                s.to_bits(),
                "{k:?} lane {i} of {L}: ({x:e}, {y:e}) -> {v:e} vs scalar {s:e}"
            );
        }
    }
}

#[test]
fn lanes_match_scalar_bitwise() {
    let mut rng = Rng(8);
    let ins = lane_inputs(&mut rng, 40_000);
    for k in ALL {
        compare_lanes::<4>(k, &ins, apply);
        compare_lanes::<8>(k, &ins, apply);
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2.
                compare_lanes::<4>(k, &ins, |k, a, b| unsafe { apply_avx2(k, a, b) });
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F.
                compare_lanes::<8>(k, &ins, |k, a, b| unsafe { apply_avx512(k, a, b) });
            }
        }
    }
    // NaN results are the canonical NaN in every lane
    let x = Lanes::<4>([f64::NAN, -f64::NAN, f64::INFINITY, 1.0]);
    let s = kernels::sin(x);
    assert_eq!(s.0[0].to_bits(), f64::NAN.to_bits());
    assert_eq!(s.0[1].to_bits(), f64::NAN.to_bits());
    assert_eq!(s.0[2].to_bits(), f64::NAN.to_bits());
    assert_eq!(s.0[3], kernels::sin(1.0f64));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Any inputs, specials included: the lane versions give the scalar bits.
    #[test]
    fn prop_lanes_bitwise(a in prop::array::uniform8(prop::num::f64::ANY), b in prop::array::uniform8(prop::num::f64::ANY)) {
        let ins: Vec<(f64, f64)> = a.iter().copied().zip(b.iter().copied()).collect();
        for k in ALL {
            compare_lanes::<8>(k, &ins, apply);
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2.
                compare_lanes::<4>(k, &ins, |k, a, b| unsafe { apply_avx2(k, a, b) });
            }
        }
    }

    /// Any f64: within the documented bounds of std.
    #[test]
    fn prop_vs_std(x in prop::num::f64::ANY, y in prop::num::f64::ANY) {
        prop_assert!(ulp(kernels::sin(x), x.sin()) <= 2);
        prop_assert!(ulp(kernels::cos(x), x.cos()) <= 2);
        prop_assert!(ulp(kernels::atan2(y, x), y.atan2(x)) <= 2);
        prop_assert!(ulp(kernels::exp(x), x.exp()) <= 2);
        prop_assert!(ulp(kernels::ln(x), x.ln()) <= 2);
        prop_assert!(ulp(kernels::tanh(x), x.tanh()) <= 3);
        prop_assert!(ulp(kernels::asin(x), x.asin()) <= 2);
        prop_assert!(ulp(kernels::hypot(x, y), x.hypot(y)) <= 2);
        let (s, c) = kernels::sin_cos(x);
        if x.is_finite() {
            prop_assert!((s * s + c * c - 1.0).abs() <= 4.0 * f64::EPSILON);
        }
    }
}

// ---------------------------------------------------------------------------------------
// microbenchmark (not a test): cargo test --release --test kernels -- --ignored --nocapture
// ---------------------------------------------------------------------------------------

/// Sum of `k` over the packs (the loop of a batch step: inputs from memory, results
/// used), every lane summed at the end.
#[inline(always)]
fn run<R: Real>(k: K, xs: &[R], ys: &[R]) -> f64 {
    let mut acc = R::splat(0.0);
    for (&x, &y) in xs.iter().zip(ys) {
        acc += apply(k, x, y);
    }
    (0..R::LANES).map(|i| acc.lane(i)).sum()
}

#[inline(never)]
fn run_f64(k: K, xs: &[f64], ys: &[f64]) -> f64 {
    run(k, xs, ys)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_avx2(k: K, xs: &[Lanes<4>], ys: &[Lanes<4>]) -> f64 {
    run(k, xs, ys)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn run_avx512(k: K, xs: &[Lanes<8>], ys: &[Lanes<8>]) -> f64 {
    run(k, xs, ys)
}

#[inline(never)]
fn run_std(k: K, xs: &[f64], ys: &[f64]) -> f64 {
    let f = |x: f64, y: f64| -> f64 {
        match k {
            K::Sin => x.sin(),
            K::Cos => x.cos(),
            K::Atan => x.atan(),
            K::Atan2 => x.atan2(y),
            K::Asin => x.asin(),
            K::Exp => x.exp(),
            K::Expm1 => x.exp_m1(),
            K::Tanh => x.tanh(),
            K::Ln => x.ln(),
            K::Pow => x.powf(y),
            K::Hypot => x.hypot(y),
        }
    };
    xs.iter().zip(ys).map(|(&x, &y)| f(x, y)).sum()
}

#[test]
#[ignore]
fn bench_kernels() {
    use std::hint::black_box;
    use std::time::Instant;
    let mut rng = Rng(9);
    let n = 4096;
    // The best of 9 timings (the machine may be shared), in ns per value.
    let time = |f: &dyn Fn() -> f64| -> f64 {
        let reps = 50;
        black_box(f());
        (0..9)
            .map(|_| {
                let t = Instant::now();
                for _ in 0..reps {
                    black_box(f());
                }
                t.elapsed().as_nanos() as f64 / (reps * n) as f64
            })
            .fold(f64::INFINITY, f64::min)
    };
    println!(
        "ns per value: {:8} {:>8} {:>8} {:>14} {:>16}",
        "kernel", "std", "f64", "Lanes<4> avx2", "Lanes<8> avx512"
    );
    for k in ALL {
        let (xs, ys): (Vec<f64>, Vec<f64>) = (0..n)
            .map(|_| {
                let (x, y) = (rng.uniform(-3.0, 3.0), rng.uniform(-1.0, 1.0));
                match k {
                    K::Asin => (x / 3.0, y),
                    K::Ln | K::Pow => (x.abs() * 33.0 + 1.0, y),
                    _ => (x, y),
                }
            })
            .unzip();
        let t_std = time(&|| run_std(k, black_box(&xs), &ys));
        let t_f64 = time(&|| run_f64(k, black_box(&xs), &ys));
        let pack = |v: &[f64], l: usize| -> Vec<[f64; 8]> {
            v.chunks_exact(l)
                .map(|c| std::array::from_fn(|i| c[i % l]))
                .collect()
        };
        let x4: Vec<Lanes<4>> = pack(&xs, 4)
            .iter()
            .map(|a| Lanes([a[0], a[1], a[2], a[3]]))
            .collect();
        let y4: Vec<Lanes<4>> = pack(&ys, 4)
            .iter()
            .map(|a| Lanes([a[0], a[1], a[2], a[3]]))
            .collect();
        let x8: Vec<Lanes<8>> = pack(&xs, 8).into_iter().map(Lanes).collect();
        let y8: Vec<Lanes<8>> = pack(&ys, 8).into_iter().map(Lanes).collect();
        let mut t4 = f64::NAN;
        let mut t8 = f64::NAN;
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2.
                t4 = time(&|| unsafe { run_avx2(k, black_box(&x4), &y4) });
            }
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU has AVX-512F.
                t8 = time(&|| unsafe { run_avx512(k, black_box(&x8), &y8) });
            }
        }
        let _ = (&x8, &y8);
        println!(
            "              {:8} {t_std:8.2} {t_f64:8.2} {t4:14.2} {t8:16.2}",
            format!("{k:?}")
        );
    }
}

// ---------------------------------------------------------------------------------------
// bit-identity fingerprint: FNV-1a over the output bits of every kernel
// ---------------------------------------------------------------------------------------

/// Kernel `k` of the fingerprint (0 = sin_cos, both outputs; the others' second output
/// is 0).
#[inline(always)]
fn eval<R: Real>(k: usize, a: R, b: R) -> (R, R) {
    let z = R::splat(0.0);
    match k {
        0 => kernels::sin_cos(a),
        1 => (kernels::sin(a), z),
        2 => (kernels::cos(a), z),
        3 => (kernels::atan(a), z),
        4 => (kernels::atan2(a, b), z),
        5 => (kernels::asin(a), z),
        6 => (kernels::exp(a), z),
        7 => (kernels::expm1(a), z),
        8 => (kernels::tanh(a), z),
        9 => (kernels::ln(a), z),
        10 => (kernels::pow(a, b), z),
        _ => (kernels::hypot(a, b), z),
    }
}
const FP_KERNELS: [&str; 12] = [
    "sin_cos", "sin", "cos", "atan", "atan2", "asin", "exp", "expm1", "tanh", "ln", "pow", "hypot",
];

fn fnv(h: &mut u64, v: f64) {
    for byte in v.to_bits().to_le_bytes() {
        *h ^= byte as u64;
        *h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
}

/// The fingerprint's inputs: every pair of special values, the neighbours (±40 ulp) of
/// each kernel's interval ends and thresholds, dense uniform grids, multiples of pi/4,
/// logarithmic magnitudes over the whole range, and random bit patterns.
fn fingerprint_inputs() -> Vec<(f64, f64)> {
    let mut rng = Rng(0x5EED_F1E6);
    let sp = specials();
    let mut v: Vec<(f64, f64)> = Vec::new();
    for &a in &sp {
        for &b in &sp {
            v.push((a, b));
        }
    }
    let ends = [
        0.0,
        0.29,
        0.38,
        0.4375,
        0.5,
        0.6875,
        0.975,
        1.0,
        1.1875,
        1.5,
        2.0,
        2.4375,
        22.0,
        44.0,
        20.0 * std::f64::consts::LN_2,
        56.0 * std::f64::consts::LN_2,
        38.0,
        40.0,
        709.78,
        709.782712893384,
        710.0,
        745.13,
        745.1332191019411,
        746.0,
        std::f64::consts::SQRT_2,
        std::f64::consts::FRAC_1_SQRT_2,
        2f64.powi(-28),
        2f64.powi(-60),
        2f64.powi(-450),
        2f64.powi(510),
        2f64.powi(-900),
        2f64.powi(900),
        2f64.powi(23),
        2f64.powi(53),
        f64::MIN_POSITIVE,
        0.25 * std::f64::consts::LN_2,
        0.5 * std::f64::consts::LN_2,
        1.5 * std::f64::consts::LN_2,
    ];
    for &e in &ends {
        for d in -40i64..=40 {
            let x = f64::from_bits(e.to_bits().wrapping_add(d as u64));
            for &s in &[1.0, -1.0] {
                let y = rng.uniform(-3.0, 3.0);
                v.push((s * x, y));
                v.push((y, s * x));
            }
        }
    }
    for k in -2000i32..=2000 {
        let x = k as f64 * std::f64::consts::FRAC_PI_4;
        v.push((x, rng.uniform(-1.0, 1.0)));
        v.push((f64::from_bits(x.to_bits() + 1), x));
    }
    let pick = |rng: &mut Rng, c: u64| -> f64 {
        match c {
            0 => rng.uniform(-1.0, 1.0),
            1 => rng.uniform(-4.0, 4.0),
            2 => rng.uniform(-30.0, 30.0),
            3 => rng.uniform(-800.0, 800.0),
            4 => rng.uniform(0.0, 100.0),
            5 => rng.log_mag(-323.0, 308.0),
            6 => rng.log_mag(-10.0, 10.0),
            7 => f64::from_bits(rng.next()),
            _ => sp[(rng.next() % sp.len() as u64) as usize],
        }
    };
    for i in 0..400_000u64 {
        let (ca, cb) = if i < 300_000 {
            (i % 8, (i / 8) % 9)
        } else {
            (rng.next() % 9, rng.next() % 9)
        };
        let a = pick(&mut rng, ca);
        let b = pick(&mut rng, cb);
        v.push((a, b));
    }
    v.truncate(v.len() / 8 * 8);
    v
}

fn fingerprint_with<R: Real>(
    k: usize,
    ins: &[(f64, f64)],
    f: impl Fn(usize, R, R) -> (R, R),
) -> u64 {
    let mut h = 0xCBF2_9CE4_8422_2325u64;
    for c in ins.chunks_exact(R::LANES) {
        let a = R::from_fn(|i| c[i].0);
        let b = R::from_fn(|i| c[i].1);
        let (r0, r1) = f(k, a, b);
        for i in 0..R::LANES {
            fnv(&mut h, r0.lane(i));
            fnv(&mut h, r1.lane(i));
        }
    }
    h
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn eval_avx2(k: usize, a: Lanes<4>, b: Lanes<4>) -> (Lanes<4>, Lanes<4>) {
    eval(k, a, b)
}

/// The FNV-1a hash of every kernel's output bits over [`fingerprint_inputs`], recorded
/// from the select-everything version of the kernels: any change of any output bit (in
/// `f64` or in `Lanes<4>`, portable or AVX2) fails here.
#[test]
fn fingerprint_bit_identity() {
    const EXPECTED: [u64; 12] = [
        0xf1c7a586a582309d,
        0x02c77172599fca00,
        0x8d32308f75eacedc,
        0x6848ad75f22dcefd,
        0x7b56474c096b1732,
        0x83a31bd0242547cf,
        0xaefd62920160104d,
        0x9a0e2f5db32e59d3,
        0x45b2948e52433fe9,
        0x89c60d7df6aa6444,
        0x9f55382dbbda3943,
        0x6e764e958758516b,
    ];
    let ins = fingerprint_inputs();
    let mut got = [0u64; 12];
    for k in 0..12 {
        let h1 = fingerprint_with::<f64>(k, &ins, eval);
        let h4 = fingerprint_with::<Lanes<4>>(k, &ins, eval);
        assert_eq!(h1, h4, "{}: Lanes<4> differs from f64", FP_KERNELS[k]);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            let ha = fingerprint_with::<Lanes<4>>(k, &ins, |k, a, b| unsafe { eval_avx2(k, a, b) });
            assert_eq!(h1, ha, "{}: Lanes<4> avx2 differs from f64", FP_KERNELS[k]);
        }
        got[k] = h1;
    }
    println!("fingerprint over {} inputs: {got:#018x?}", ins.len());
    for k in 0..12 {
        assert_eq!(
            got[k], EXPECTED[k],
            "{}: output bits changed",
            FP_KERNELS[k]
        );
    }
}
