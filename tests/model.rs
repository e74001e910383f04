//! Plant model (SPEC Sections 1-2), its coefficients by SPEC name, and the angle wrap
//! `ssa` (SPEC Section 4, "wrap").

mod common;

use common::{assert_rel, SpecCoeffs};
use std::f64::consts::{PI, TAU};
use uuv_gym::physics::model::{scale_factors, ssa, Vehicle};
use uuv_gym::physics::params::{Coefficients, Perturbation, COEFFICIENT_NAMES};
use uuv_gym::Tau;

/// A state away from every symmetry: all velocities nonzero, heading not a multiple of
/// pi/2, so that every term of F_u .. F_r contributes.
const S: [f64; 8] = [12.5, -7.25, 3.0, 0.7, 4.3, -0.45, 0.32, 0.065];
const TAU_IN: [f64; 3] = [2.2e3, -1.1e3, 3.3e3];
const F_IN: [f64; 4] = [350.0, -420.0, 780.0, -260.0];

/// Magnitude scale of each derivative component (sum of the absolute values of the terms
/// that enter it), so that the relative tolerance is not defeated by cancellation.
fn scales(c: &SpecCoeffs, s: &[f64; 8], tau: &[f64; 3], f: &[f64; 4]) -> [f64; 8] {
    let (u, v, w, r) = (s[4], s[5], s[6], s[7]);
    let sum = |t: &[f64]| t.iter().map(|x| x.abs()).sum::<f64>();
    [
        u.abs() + v.abs(),
        u.abs() + v.abs(),
        w.abs(),
        r.abs(),
        (sum(&c.f_u_terms(u, v, w, r)) + tau[0].abs() + f[0].abs()) / c.m11(),
        (sum(&c.f_v_terms(u, v, w, r)) + f[1].abs()) / c.m22(),
        (sum(&c.f_w_terms(u, v, w, r)) + tau[2].abs() + f[2].abs()) / c.m33(),
        (sum(&c.f_r_terms(u, v, w, r)) + tau[1].abs() + f[3].abs()) / c.i11(),
    ]
}

fn check_derivative(veh: &Vehicle, c: &SpecCoeffs, s: &[f64; 8], what: &str) {
    let mut ds = [0.0; 8];
    veh.derivative(s, &Tau::from_array(TAU_IN), &F_IN, &mut ds);
    let expected = c.derivative(s, &TAU_IN, &F_IN);
    let sc = scales(c, s, &TAU_IN, &F_IN);
    for i in 0..8 {
        let err = (ds[i] - expected[i]).abs();
        assert!(
            err <= 1e-12 * sc[i],
            "{what}: ds[{i}] = {:e}, expected {:e} (|diff| {err:e} > 1e-12 * {:e})",
            ds[i],
            expected[i],
            sc[i]
        );
    }
}

#[test]
fn scale_factors_match_spec() {
    let [r2, r3, r4, r5] = scale_factors();
    assert_rel(r2, 14396.125, 1e-14, 1.0, "r2");
    assert_rel(r3, 76299.4625, 1e-14, 1.0, "r3");
    assert_rel(r4, 404387.15125, 1e-14, 1.0, "r4");
    assert_rel(r5, SpecCoeffs::r(5), 1e-14, 1.0, "r5");
    assert!((r5 - 2143251.90).abs() < 0.01, "r5 = {r5}");
}

#[test]
fn effective_inertias_match_spec_printed_values() {
    let veh = Vehicle::default();
    assert_rel(veh.m, 53400.0 / 9.81, 1e-15, 1.0, "m");
    for (name, got, printed) in [
        ("m11", veh.m11, 6023.30),
        ("m22", veh.m22, 9639.90),
        ("m33", veh.m33, 23755.30),
        ("I11", veh.i11, 20874.06),
    ] {
        assert!(
            (got - printed).abs() < 0.01,
            "{name} = {got}, SPEC prints {printed}"
        );
    }
    assert_eq!(veh.inertias(), [veh.m11, veh.m22, veh.m33, veh.i11]);
    // And the same from the independent transcription, to round-off.
    let c = SpecCoeffs::nominal();
    assert_rel(veh.m11, c.m11(), 1e-14, 1.0, "m11");
    assert_rel(veh.m22, c.m22(), 1e-14, 1.0, "m22");
    assert_rel(veh.m33, c.m33(), 1e-14, 1.0, "m33");
    assert_rel(veh.i11, c.i11(), 1e-14, 1.0, "I11");
}

#[test]
fn derivative_matches_hand_computation() {
    check_derivative(
        &Vehicle::default(),
        &SpecCoeffs::nominal(),
        &S,
        "nominal state",
    );
}

#[test]
fn derivative_hydrodynamic_terms_match_spec() {
    let veh = Vehicle::default();
    let c = SpecCoeffs::nominal();
    let (u, v, w, r) = (S[4], S[5], S[6], S[7]);
    assert_rel(veh.f_u(u, v, w, r), c.f_u(u, v, w, r), 1e-12, 1.0, "F_u");
    assert_rel(veh.f_v(u, v, w, r), c.f_v(u, v, w, r), 1e-12, 1.0, "F_v");
    assert_rel(veh.f_w(u, v, w, r), c.f_w(u, v, w, r), 1e-12, 1.0, "F_w");
    assert_rel(veh.f_r(u, v, w, r), c.f_r(u, v, w, r), 1e-12, 1.0, "F_r");
}

#[test]
fn derivative_uses_u_abs_u_drag_and_input_channels() {
    // Reverse surge: hull drag is -r2 C_d0 u|u| (positive for u < 0), not -r2 C_d0 u^2.
    let veh = Vehicle::default();
    let c = SpecCoeffs::nominal();
    let mut s = S;
    s[4] = -2.5;
    check_derivative(&veh, &c, &s, "reverse surge");
    let mut ds = [0.0; 8];
    veh.derivative(
        &[0.0, 0.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0],
        &Tau::ZERO,
        &[0.0; 4],
        &mut ds,
    );
    let drag = SpecCoeffs::r(2) * c.c_d0 * 4.0 / c.m11();
    assert_rel(ds[4], drag, 1e-13, 1.0, "pure reverse-surge drag");
    assert!(ds[4] > 0.0);

    // Input by name: tau.u, tau.r, tau.w drive u', r', w'; f = (f_u, f_v, f_w, f_r).
    let zero = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    for (tau, f, idx, inertia) in [
        (
            Tau {
                u: 1.0,
                ..Tau::ZERO
            },
            [0.0; 4],
            4,
            c.m11(),
        ),
        (
            Tau {
                r: 1.0,
                ..Tau::ZERO
            },
            [0.0; 4],
            7,
            c.i11(),
        ),
        (
            Tau {
                w: 1.0,
                ..Tau::ZERO
            },
            [0.0; 4],
            6,
            c.m33(),
        ),
        (Tau::ZERO, [1.0, 0.0, 0.0, 0.0], 4, c.m11()),
        (Tau::ZERO, [0.0, 1.0, 0.0, 0.0], 5, c.m22()),
        (Tau::ZERO, [0.0, 0.0, 1.0, 0.0], 6, c.m33()),
        (Tau::ZERO, [0.0, 0.0, 0.0, 1.0], 7, c.i11()),
    ] {
        let mut ds = [0.0; 8];
        veh.derivative(&zero, &tau, &f, &mut ds);
        for (i, d) in ds.iter().enumerate() {
            if i == idx {
                assert_rel(*d, 1.0 / inertia, 1e-14, 1e-30, "unit input response");
            } else {
                assert_eq!(*d, 0.0, "tau {tau:?} f {f:?} moved ds[{i}]");
            }
        }
    }
}

#[test]
fn perturbed_vehicle_recomputes_inertias_and_terms() {
    // Each named coefficient, scaled by 1.25, must give the hand-computed derivative of
    // the same coefficient set scaled the same way (this pins the name -> coefficient
    // mapping), and (but for N_prop = 0) a different derivative from the nominal one.
    let nominal = SpecCoeffs::nominal();
    let mut ds0 = [0.0; 8];
    Vehicle::default().derivative(&S, &Tau::from_array(TAU_IN), &F_IN, &mut ds0);
    for name in COEFFICIENT_NAMES {
        let mut p = Perturbation::none();
        p.set(name, 0.25).unwrap();
        let veh = Vehicle::new(&Coefficients::nps_auv_ii().perturbed(&p));
        let c = nominal.scaled(name, 1.25);
        check_derivative(&veh, &c, &S, name);
        assert_rel(veh.m11, c.m11(), 1e-14, 1.0, "perturbed m11");
        assert_rel(veh.m22, c.m22(), 1e-14, 1.0, "perturbed m22");
        assert_rel(veh.m33, c.m33(), 1e-14, 1.0, "perturbed m33");
        assert_rel(veh.i11, c.i11(), 1e-14, 1.0, "perturbed I11");
        let mut ds = [0.0; 8];
        veh.derivative(&S, &Tau::from_array(TAU_IN), &F_IN, &mut ds);
        if name == "N_prop" {
            assert_eq!(ds, ds0, "N_prop is 0: a relative delta cannot change it");
        } else {
            assert_ne!(ds, ds0, "perturbing {name} changed nothing");
        }
    }
    // W changes m and hence every translational inertia.
    let mut p = Perturbation::none();
    p.set("W", 0.1).unwrap();
    let veh = Vehicle::new(&Coefficients::nps_auv_ii().perturbed(&p));
    let base = Vehicle::default();
    assert_rel(veh.m, 1.1 * base.m, 1e-14, 1.0, "perturbed m");
    assert!(veh.m11 > base.m11 && veh.m22 > base.m22 && veh.m33 > base.m33);
    assert_eq!(veh.i11, base.i11);
}

// ---- wrap / ssa -------------------------------------------------------------------------

#[test]
fn ssa_endpoints() {
    assert_eq!(ssa(PI), PI);
    assert_eq!(ssa(-PI), PI);
    assert_eq!(ssa(0.0), 0.0);
    assert_eq!(ssa(TAU), 0.0);
    assert!(ssa(f64::NAN).is_nan());
    // Just above -pi is in range and unchanged.
    let above = f64::from_bits((-PI).to_bits() - 1);
    assert!(above > -PI);
    assert_eq!(ssa(above).to_bits(), above.to_bits());
    // Just above pi wraps to just above -pi.
    let over = f64::from_bits(PI.to_bits() + 1);
    let w = ssa(over);
    assert!(w > -PI && w < -PI + 1e-14, "ssa(pi+ulp) = {w}");
}

#[test]
fn ssa_is_identity_in_range_bit_for_bit() {
    let n = 100_000;
    for i in 0..=n {
        // Covers (-pi, pi] including the exact end pi.
        let a = -PI + TAU * (i as f64 + 0.5) / (n as f64 + 0.5);
        let a = a.min(PI);
        if a > -PI {
            assert_eq!(
                ssa(a).to_bits(),
                a.to_bits(),
                "ssa({a:e}) changed its input"
            );
        }
    }
    for a in [1e-300, -1e-300, 0.5, -0.5, 3.0, -3.0, 3.1, -3.1] {
        assert_eq!(ssa(a).to_bits(), a.to_bits());
    }
}

#[test]
fn ssa_output_range_and_congruence() {
    let mut a = -1.0e4;
    while a < 1.0e4 {
        let w = ssa(a);
        assert!(w > -PI && w <= PI, "ssa({a}) = {w} out of (-pi, pi]");
        let turns = (a - w) / TAU;
        assert!(
            (turns - turns.round()).abs() < 1e-12,
            "ssa({a}) = {w} is not a - 2 pi n"
        );
        a += 0.37;
    }
}

#[test]
fn ssa_large_multiples() {
    for n in [1i64, 2, 3, 7, 100, 12345, 1_000_000, -1, -2, -5, -1_000_000] {
        let nf = n as f64;
        for x in [0.5, -0.5, 2.0, -3.0, 0.0] {
            let a = x + TAU * nf;
            let w = ssa(a);
            assert!(w > -PI && w <= PI, "ssa({a}) = {w}");
            // Round-off of forming a is about |a| eps.
            let tol = 8.0 * a.abs() * f64::EPSILON + 1e-15;
            assert!(
                (w - x).abs() <= tol,
                "ssa({x} + 2 pi {n}) = {w}, expected {x} within {tol:e}"
            );
        }
        // Odd multiples of pi land on +pi or, by round-off of a, just above -pi.
        let a = PI * (2.0 * nf + 1.0);
        let w = ssa(a);
        let tol = 8.0 * a.abs() * f64::EPSILON;
        assert!(w > -PI && w <= PI);
        assert!(
            (w - PI).abs() <= tol || (w + PI).abs() <= tol,
            "ssa((2n+1) pi) = {w} for n = {n}"
        );
    }
    assert!((ssa(-1.5 * PI) - 0.5 * PI).abs() < 1e-15);
    assert!((ssa(1.5 * PI) + 0.5 * PI).abs() < 1e-15);
}

#[test]
fn coefficients_are_named_by_their_spec_spelling() {
    // Each SPEC name reads the field of that name, with the SPEC Section 1 value (the
    // independent table in `common` scaled by 2 at that name only changes that field).
    let c = Coefficients::nps_auv_ii();
    let spec = SpecCoeffs::nominal();
    let fields = |s: &SpecCoeffs| {
        [
            s.x_udot, s.x_rr, s.x_vr, s.x_vv, s.x_ww, s.c_d0, s.y_vdot, s.y_r, s.y_wr, s.y_v,
            s.y_vw, s.z_wdot, s.z_rr, s.z_vr, s.z_w, s.z_vv, s.z_wn, s.n_rdot, s.n_r, s.n_wr,
            s.n_v, s.n_vw, s.n_prop, s.w, s.i_z,
        ]
    };
    for name in COEFFICIENT_NAMES {
        let value = c.get(name).unwrap();
        // Scaling `name` in the independent table changes exactly the field holding
        // the value the core reads under that name (N_prop = 0: scale by adding instead).
        let (a, b) = (fields(&spec), fields(&spec.scaled(name, 2.0)));
        let changed: Vec<usize> = (0..25).filter(|i| a[*i] != b[*i]).collect();
        if name == "N_prop" {
            assert_eq!(value, spec.n_prop);
        } else {
            assert_eq!(changed.len(), 1, "{name}");
            assert_eq!(a[changed[0]], value, "{name}");
        }
        // Perturbation::set and get use the same name.
        let mut p = Perturbation::none();
        p.set(name, 0.5).unwrap();
        assert_eq!(p.get(name), Some(0.5));
        assert_eq!(p.iter().filter(|(_, d)| *d != 0.0).count(), 1);
        assert_eq!(
            Coefficients::nps_auv_ii().perturbed(&p).get(name),
            Some(value * 1.5)
        );
    }
    assert_eq!(c.get("x_udot"), None);
    assert!(Perturbation::none().set("nope", 0.1).is_err());
    let names: Vec<&str> = Perturbation::none().iter().map(|(n, _)| n).collect();
    assert_eq!(names, COEFFICIENT_NAMES);
}

/// `Vehicle::same_bits` (which lets one loop's integration share the plant's and the
/// observer's hydrodynamic terms): true for the nominal coefficients, false when any one
/// nonzero coefficient is perturbed by 1e-9 relative (a change of one ulp can round away
/// in the folded products: X_ww (1 + 2^-52) gives r2 X_ww's bits).
#[test]
fn same_bits_tells_every_perturbed_coefficient() {
    let nominal = Vehicle::new(&Coefficients::nps_auv_ii());
    assert!(nominal.same_bits(&uuv_gym::physics::model::NOMINAL));
    for name in COEFFICIENT_NAMES {
        let mut p = Perturbation::none();
        p.set(name, 1e-9).unwrap();
        let v = Vehicle::new(&Coefficients::nps_auv_ii().perturbed(&p));
        if Coefficients::nps_auv_ii().get(name) == Some(0.0) {
            // N_prop = 0: a relative delta cannot change it.
            assert!(v.same_bits(&nominal), "{name}");
            continue;
        }
        assert!(!v.same_bits(&nominal), "{name}");
        assert!(!nominal.same_bits(&v), "{name}");
    }
}
