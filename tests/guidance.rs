//! PPG guidance (SPEC Section 4): errors, the guards U_min, asin clamp, c_min, u_d_max,
//! psi_d wrapping, and the agreement of "ppg" and "ppg-atan2" at the inner-loop
//! equilibrium.

mod common;

use common::assert_rel;
use std::f64::consts::{FRAC_PI_2, PI};
use uuv_gym::control::guidance::{ppg, GuidanceLaw, C_MIN, U_D_MAX, U_MIN};
use uuv_gym::mission::reference::{Path, RefPoint};
use uuv_gym::physics::model::ssa;
use uuv_gym::physics::params::{Gains, GuidanceGains};

/// A straight reference along +x at speed `speed`, passing the origin at this instant.
fn straight(speed: f64) -> RefPoint {
    RefPoint {
        p: [0.0; 3],
        dp: [speed, 0.0, 0.0],
        ddp: [0.0; 3],
    }
}

/// B of Eq. (7) on a straight path along +x (theta = theta' = 0, xi_y = 0).
fn b_straight(g: &GuidanceGains, ye: f64) -> f64 {
    -g.k_y1 * (g.k_y2 * ye).tanh()
}

/// A of Eq. (7) on a straight path along +x at speed `speed` (xi_x = -speed).
fn a_straight(g: &GuidanceGains, xe: f64, speed: f64) -> f64 {
    -g.k_x1 * (g.k_x2 * xe).tanh() + speed
}

#[test]
fn guard_constants_match_spec() {
    assert_eq!(U_MIN, 0.1);
    assert_eq!(C_MIN, 0.1);
    assert_eq!(U_D_MAX, 10.0);
}

#[test]
fn errors_in_path_frame() {
    // Paper-curve at t = 400 s: theta and theta' nonzero.
    let g = Gains::paper().guidance;
    let t = 400.0;
    let rp = Path::PaperCurve.eval(t);
    let s = [
        rp.p[0] + 12.0,
        rp.p[1] - 30.0,
        rp.p[2] + 2.5,
        0.1,
        5.0,
        0.2,
        0.0,
        0.0,
    ];
    let out = ppg(GuidanceLaw::Ppg, &g, &s, &rp);
    let yd_dot = 250.0 * 0.0025 * (0.0025 * t).cos();
    let yd_ddot = -250.0 * 0.0025 * 0.0025 * (0.0025 * t).sin();
    let theta = yd_dot.atan2(4.5);
    let theta_dot = 4.5 * yd_ddot / (4.5 * 4.5 + yd_dot * yd_dot);
    assert_rel(out.theta, theta, 1e-14, 1e-3, "theta");
    assert_rel(out.theta_dot, theta_dot, 1e-12, 1e-12, "theta'");
    let xe = 12.0 * theta.cos() - 30.0 * theta.sin();
    let ye = -12.0 * theta.sin() - 30.0 * theta.cos();
    assert_rel(out.xe, xe, 1e-12, 1.0, "x_e");
    assert_rel(out.ye, ye, 1e-12, 1.0, "y_e");
    assert_rel(out.ze, 2.5, 1e-12, 1.0, "z_e");
}

#[test]
fn heading_law_normalises_by_u_min_below_it() {
    // U = 0.05 < U_min: B / max(U, U_min) = B / 0.1 (|B| < 0.1 so no clamp), whereas the
    // unguarded B / U would saturate the asin.
    let g = Gains::paper().guidance;
    let ye = 3.0;
    let b = b_straight(&g, ye);
    assert!(b.abs() < U_MIN && (b / 0.05).abs() > 1.0, "B = {b}");
    let s = [0.0, ye, 0.0, 0.0, 0.05, 0.0, 0.0, 0.0];
    let out = ppg(GuidanceLaw::Ppg, &g, &s, &straight(1.0));
    let expected = (b / U_MIN).asin();
    assert_rel(out.psi_d, expected, 1e-14, 1.0, "psi_d with U < U_min");
    assert!(out.psi_d > -FRAC_PI_2 + 0.3);
    // And at standstill (beta = atan2(0, 0) = 0) the law stays finite.
    let s0 = [0.0, ye, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let out0 = ppg(GuidanceLaw::Ppg, &g, &s0, &straight(1.0));
    assert_rel(out0.psi_d, expected, 1e-14, 1.0, "psi_d at U = 0");
    assert!(out0.u_d.is_finite());
}

#[test]
fn heading_law_clamps_the_asin_argument() {
    // U = 0.3 > U_min and |B| ~ 0.62 > U: asin(clamp(B/U)) = -pi/2 (or +pi/2).
    let g = Gains::paper().guidance;
    for (ye, sign) in [(100.0, -1.0), (-100.0, 1.0)] {
        let b = b_straight(&g, ye);
        assert!((b / 0.3).abs() > 2.0);
        let s = [0.0, ye, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0];
        let out = ppg(GuidanceLaw::Ppg, &g, &s, &straight(1.0));
        assert!(out.psi_d.is_finite());
        assert_rel(out.psi_d, sign * FRAC_PI_2, 1e-15, 1.0, "clamped psi_d");
    }
    // With sideslip beta enters: psi_d = theta - beta + asin(clamp(.)).
    let (u, v) = (0.3, 0.05);
    let s = [0.0, 100.0, 0.0, 0.0, u, v, 0.0, 0.0];
    let out = ppg(GuidanceLaw::Ppg, &g, &s, &straight(1.0));
    assert_rel(
        out.psi_d,
        -v.atan2(u) - FRAC_PI_2,
        1e-15,
        1.0,
        "clamped psi_d with sideslip",
    );
}

#[test]
fn speed_law_uses_c_min() {
    // Slow path (0.5 m/s), x_e = 0: A = 0.5. Heading psi = pi/2 across the path gives
    // cos(psi + beta - theta) < 0 < c_min, so c = c_min and u_d = sqrt((A/0.1)^2 - v^2).
    let g = Gains::paper().guidance;
    let (u, v) = (2.0, 0.3);
    let s = [0.0, 0.0, 0.0, FRAC_PI_2, u, v, 0.0, 0.0];
    let out = ppg(GuidanceLaw::Ppg, &g, &s, &straight(0.5));
    let a = a_straight(&g, 0.0, 0.5);
    assert_rel(a, 0.5, 1e-15, 1.0, "A");
    assert!((FRAC_PI_2 + v.atan2(u)).cos() < C_MIN);
    let expected = ((a / C_MIN).powi(2) - v * v).sqrt();
    assert!(expected < U_D_MAX);
    assert_rel(out.u_d, expected, 1e-14, 1.0, "u_d at c = c_min");
    // Slightly off-heading, c above c_min: the plain law applies.
    let psi = 0.3;
    let s = [0.0, 0.0, 0.0, psi, u, v, 0.0, 0.0];
    let out = ppg(GuidanceLaw::Ppg, &g, &s, &straight(0.5));
    let c = (psi + v.atan2(u)).cos();
    assert!(c > C_MIN);
    assert_rel(out.u_d, ((a / c).powi(2) - v * v).sqrt(), 1e-14, 1.0, "u_d");
}

#[test]
fn speed_law_floors_at_zero_and_caps_at_u_d_max() {
    let g = Gains::paper().guidance;
    // Paper line, far behind and heading off: (A/c) ~ 23 m/s > u_d_max.
    let rp = Path::PaperLine.eval(100.0);
    let s = [rp.p[0] - 500.0, 0.0, 20.0, 1.3, 5.0, 0.1, 0.0, 0.0];
    let out = ppg(GuidanceLaw::Ppg, &g, &s, &rp);
    let a = a_straight(&g, -500.0, 5.0);
    let c = (1.3 + 0.1f64.atan2(5.0)).cos();
    assert!(((a / c).powi(2) - 0.01).sqrt() > 2.0 * U_D_MAX);
    assert_eq!(out.u_d, U_D_MAX);
    let out2 = ppg(GuidanceLaw::PpgAtan2, &g, &s, &rp);
    assert!(out2.u_d < U_D_MAX && out2.u_d > 0.0);
    // A far-behind case for ppg-atan2 too: A^2 + B^2 > u_d_max^2 needs a fast path.
    let fast = straight(12.0);
    let s = [0.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0];
    assert_eq!(ppg(GuidanceLaw::PpgAtan2, &g, &s, &fast).u_d, U_D_MAX);
    // |A| < |v|: the radicand is negative and u_d = 0.
    let s = [0.0, 0.0, 0.0, 0.0, 5.0, 2.0, 0.0, 0.0];
    let out = ppg(GuidanceLaw::PpgAtan2, &g, &s, &straight(0.5));
    assert_eq!(out.u_d, 0.0);
}

#[test]
fn psi_d_is_wrapped() {
    // Path heading west (theta close to pi) and a positive asin term: the unwrapped value
    // exceeds pi.
    let g = Gains::paper().guidance;
    let rp = RefPoint {
        p: [0.0; 3],
        dp: [-3.0, 0.01, 0.0],
        ddp: [0.0; 3],
    };
    let theta = 0.01f64.atan2(-3.0);
    // y_e > 0 in the path frame means B < 0; we want B > 0, so y_e < 0: with theta ~ pi
    // the frame's y axis points to -y, so y > 0.
    let s = [0.0, 40.0, 0.0, PI, 4.0, 0.0, 0.0, 0.0];
    for law in [GuidanceLaw::Ppg, GuidanceLaw::PpgAtan2] {
        let out = ppg(law, &g, &s, &rp);
        assert!(out.ye < 0.0);
        let a = -g.k_x1 * (g.k_x2 * out.xe).tanh() - (-(-3.0 * theta.cos() + 0.01 * theta.sin()));
        let b = -g.k_y1 * (g.k_y2 * out.ye).tanh();
        let raw = match law {
            GuidanceLaw::Ppg => theta + (b / 4.0).asin(),
            GuidanceLaw::PpgAtan2 => theta + b.atan2(a),
        };
        assert!(raw > PI, "raw psi_d {raw} should exceed pi for this case");
        assert!(out.psi_d > -PI && out.psi_d <= PI);
        assert_rel(out.psi_d, ssa(raw), 1e-13, 1.0, "wrapped psi_d");
        assert!(out.psi_d < 0.0);
    }
}

/// Builds a state at path-frame errors (xe, ye) from `rp` that sits at the inner-loop
/// equilibrium of Eq. (7): U^2 = A^2 + B^2 and psi + beta - theta = atan2(B, A).
fn equilibrium_state(
    g: &GuidanceGains,
    rp: &RefPoint,
    xe: f64,
    ye: f64,
    v: f64,
) -> ([f64; 8], f64, f64) {
    let [xd, yd] = [rp.dp[0], rp.dp[1]];
    let [xdd, ydd] = [rp.ddp[0], rp.ddp[1]];
    let theta = yd.atan2(xd);
    let theta_dot = (xd * ydd - yd * xdd) / (xd * xd + yd * yd);
    let (st, ct) = theta.sin_cos();
    let xi_x = -(xd * ct + yd * st) + theta_dot * ye;
    let xi_y = -theta_dot * xe;
    let a = -g.k_x1 * (g.k_x2 * xe).tanh() - xi_x;
    let b = -g.k_y1 * (g.k_y2 * ye).tanh() - xi_y;
    let big_u = (a * a + b * b).sqrt();
    let u = (big_u * big_u - v * v).sqrt();
    let beta = v.atan2(u);
    let psi = theta - beta + b.atan2(a);
    let x = rp.p[0] + xe * ct - ye * st;
    let y = rp.p[1] + xe * st + ye * ct;
    ([x, y, rp.p[2] + 1.0, psi, u, v, 0.0, 0.0], psi, u)
}

#[test]
fn ppg_and_atan2_agree_at_equilibrium() {
    let g = Gains::paper().guidance;
    let mut checked = 0;
    for (path, t) in [
        (Path::PaperCurve, 0.0),
        (Path::PaperCurve, 333.3),
        (Path::PaperCurve, 1900.0),
        (Path::PaperLine, 1500.0),
        (Path::PaperLine, 2500.0),
    ] {
        let rp = path.eval(t);
        for (xe, ye, v) in [(15.0, -40.0, 0.2), (-80.0, 12.0, -0.3), (3.0, 0.5, 0.05)] {
            let (s, psi, u) = equilibrium_state(&g, &rp, xe, ye, v);
            let p = ppg(GuidanceLaw::Ppg, &g, &s, &rp);
            let q = ppg(GuidanceLaw::PpgAtan2, &g, &s, &rp);
            // The state was built in the path frame: the errors come back.
            assert_rel(p.xe, xe, 1e-9, 1.0, "x_e");
            assert_rel(p.ye, ye, 1e-9, 1.0, "y_e");
            assert!(ssa(p.psi_d - q.psi_d).abs() < 1e-12, "psi_d {p:?} vs {q:?}");
            assert!(
                ssa(p.psi_d - psi).abs() < 1e-12,
                "psi_d is the present heading"
            );
            assert_rel(p.u_d, q.u_d, 1e-11, 1.0, "u_d ppg vs atan2");
            assert_rel(q.u_d, u, 1e-11, 1.0, "u_d is the present surge");
            checked += 1;
        }
    }
    assert_eq!(checked, 15);
    // Off equilibrium they differ (so the check above is not vacuous).
    let rp = Path::PaperCurve.eval(333.3);
    let (mut s, _, _) = equilibrium_state(&g, &rp, 15.0, -40.0, 0.2);
    s[3] += 0.4;
    s[4] *= 1.3;
    let p = ppg(GuidanceLaw::Ppg, &g, &s, &rp);
    let q = ppg(GuidanceLaw::PpgAtan2, &g, &s, &rp);
    assert!(ssa(p.psi_d - q.psi_d).abs() > 1e-3);
    assert!((p.u_d - q.u_d).abs() > 1e-3);
}

/// The path-angle cache of one loop gives, evaluation by evaluation, the bits of
/// computing the angle afresh: over inputs that repeat, change, flip the sign of a zero
/// (atan2(+0, -1) = pi but atan2(-0, -1) = -pi, equal keys under `==`) and meet NaN.
#[test]
fn angle_cache_gives_the_bits_of_computing_afresh() {
    use uuv_gym::control::guidance::AngleCache;
    let seq: [([f64; 3], [f64; 3]); 9] = [
        ([5.0, 0.0, 0.0], [0.0; 3]),
        ([5.0, 0.0, 0.0], [0.0; 3]),
        ([4.0, 1.0, 0.0], [0.0; 3]),
        ([-1.0, 0.0, 0.0], [0.0; 3]),
        ([-1.0, -0.0, 0.0], [0.0; 3]),
        ([-1.0, -0.0, 0.0], [0.0; 3]),
        ([-1.0, -0.0, 0.0], [0.1, 0.0, 0.0]),
        ([f64::NAN, 1.0, 0.0], [0.0; 3]),
        ([f64::NAN, 1.0, 0.0], [0.0; 3]),
    ];
    let mut cache = AngleCache::<f64>::default();
    for (k, (dp, ddp)) in seq.iter().enumerate() {
        let got = cache.get(dp, ddp).map(f64::to_bits);
        let want = AngleCache::<f64>::default().get(dp, ddp).map(f64::to_bits);
        assert_eq!(got, want, "evaluation {k}: dp {dp:?}, ddp {ddp:?}");
    }
    // The signed zero mattered: theta is +pi, then -pi.
    let mut c = AngleCache::<f64>::default();
    assert_eq!(c.get(&[-1.0, 0.0, 0.0], &[0.0; 3])[0], PI);
    assert_eq!(c.get(&[-1.0, -0.0, 0.0], &[0.0; 3])[0], -PI);
}
