//! Disturbance observer (SPEC Section 7) on a constant disturbance: convergence with the
//! default kappa_i = m_ii, the predicted surge decay rate, and the much slower
//! "literal-gains" reading (kappa_i = 1); the guidance / controller / observer gain groups
//! by name, and `set_control_gains` leaving the observer group alone.

mod common;

use common::{SpecCoeffs, CONTROLLERS};
use uuv_gym::config::from_str_name;
use uuv_gym::control::observer::{ObserverGainMode, ScaledGains};
use uuv_gym::control::smc::ControllerKind;
use uuv_gym::physics::disturbance::Disturbance;
use uuv_gym::physics::params::Gains;
use uuv_gym::Tau;
use uuv_gym::{ClosedLoop, Input, LoopConfig, Sample, Scenario};

/// A constant disturbance in all four channels (N, N, N, N m).
const BIAS: [f64; 4] = [2000.0, 500.0, 1000.0, 800.0];

fn run(c: ControllerKind, mode: ObserverGainMode, n: usize) -> Vec<Sample> {
    let mut d = Disturbance::none();
    d.bias = BIAS;
    let cfg = LoopConfig {
        disturbance: d,
        observer_gains: mode,
        ..LoopConfig::paper(Scenario::PaperLine, c)
    };
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    (0..n)
        .map(|_| cl.step(Input::Residual(Tau::ZERO)).unwrap())
        .collect()
}

fn rel_err(s: &Sample, i: usize) -> f64 {
    (s.fhat[i] - BIAS[i]).abs() / BIAS[i]
}

#[test]
fn observer_gains_fold_kappa() {
    let veh = uuv_gym::physics::model::Vehicle::default();
    let g = Gains::paper();
    let d = ScaledGains::new(&g.observer, &veh, ObserverGainMode::Default);
    let l = ScaledGains::new(&g.observer, &veh, ObserverGainMode::LiteralGains);
    assert_eq!(d.l, [1.0; 4]);
    assert_eq!(l.l, [1.0; 4]);
    let c = SpecCoeffs::nominal();
    for (i, m) in [c.m11(), c.m22(), c.m33(), c.i11()].into_iter().enumerate() {
        assert!((d.lk[i] - 1.8 * m).abs() < 1e-9 * m);
    }
    assert_eq!(l.lk, [1.8; 4]);
    for (name, mode) in [
        ("literal-gains", ObserverGainMode::LiteralGains),
        ("default", ObserverGainMode::Default),
    ] {
        let g = from_str_name::<ObserverGainMode>("observer_gains", name).unwrap();
        assert_eq!(g, mode);
    }
}

#[test]
fn spec_surge_poles() {
    // s^2 + (l + d) s + l_f with d the linearised drag 2 r2 C_d0 u / m11: at the speed
    // where d = 0.1 the roots are -0.55 +/- 1.22j (SPEC Section 7 "about 1.23j").
    let (l, lf, d): (f64, f64, f64) = (1.0, 1.8, 0.1);
    let re = -(l + d) / 2.0;
    let im = (lf - re * re).sqrt();
    assert!((re + 0.55).abs() < 1e-12);
    assert!((im - 1.23).abs() < 0.01, "imaginary part {im}");
    // That speed is about 5.4 m/s, the regime of the paper runs.
    let c = SpecCoeffs::nominal();
    let u = d * c.m11() / (2.0 * SpecCoeffs::r(2) * c.c_d0);
    assert!((u - 5.43).abs() < 0.01, "u = {u}");
}

#[test]
fn estimate_converges_on_a_constant_disturbance() {
    // The observer runs, and converges, under every controller (smc records but does not
    // use it).
    for c in CONTROLLERS {
        let ss = run(c, ObserverGainMode::Default, 601);
        // fhat starts at 0 ...
        assert_eq!(ss[0].fhat, [0.0; 4]);
        // ... is not instantaneous (the slowest channel, surge, is still > 1% off at 5 s) ...
        assert!(
            rel_err(&ss[50], 0) > 0.01,
            "{}: {:?}",
            c.name(),
            ss[50].fhat
        );
        // ... and has converged to 1e-8 of f in every channel by 40 s (surge envelope
        // e^{-0.55 t}: 3e-10 at 40 s).
        for s in &ss[400..] {
            assert_eq!(s.f, BIAS);
            for (i, f) in BIAS.iter().enumerate() {
                assert!(
                    rel_err(s, i) < 1e-8,
                    "{} t = {}: fhat[{i}] = {} vs f = {f}",
                    c.name(),
                    s.t,
                    s.fhat[i],
                );
            }
        }
    }
}

#[test]
fn surge_estimate_decays_at_the_predicted_rate() {
    // The surge estimation error obeys e'' + (l_u + d) e' + l_fu e = 0 (linearised, d =
    // 2 r2 C_d0 u / m11), so its envelope decays like exp(-(l_u + d) t / 2). Compare the
    // envelope over [10, 20] s with that over [30, 40] s (each window spans about two
    // periods of the 1.2 rad/s oscillation).
    let c = SpecCoeffs::nominal();
    for ctrl in [ControllerKind::Smc, ControllerKind::SmcDo] {
        let ss = run(ctrl, ObserverGainMode::Default, 401);
        let env = |a: usize, b: usize| {
            ss[a..b]
                .iter()
                .map(|s| (s.fhat[0] - BIAS[0]).abs())
                .fold(0.0, f64::max)
        };
        let measured = (env(100, 200) / env(300, 400)).ln() / 20.0;
        let u_mean = ss[100..400].iter().map(|s| s.state[4]).sum::<f64>() / 300.0;
        let d = 2.0 * SpecCoeffs::r(2) * c.c_d0 * u_mean / c.m11();
        let predicted = (1.0 + d) / 2.0;
        assert!(
            (measured - predicted).abs() < 0.1 * predicted,
            "{}: decay rate {measured}, predicted {predicted} (mean u {u_mean})",
            ctrl.name()
        );
    }
}

#[test]
fn literal_gains_converge_far_more_slowly() {
    // With kappa = 1 the slow pole is about l_f / (m11 (l + d)) = 2.7e-4 1/s in surge
    // (time constant ~3700 s; SPEC quotes l m11 / l_f = 3346 s): after 60 s the estimate
    // has covered only ~1.6% of f.
    let c = SpecCoeffs::nominal();
    let ss = run(ControllerKind::SmcDo, ObserverGainMode::LiteralGains, 601);
    let s = &ss[600];
    let u_mean = ss.iter().map(|s| s.state[4]).sum::<f64>() / ss.len() as f64;
    let d = 2.0 * SpecCoeffs::r(2) * c.c_d0 * u_mean / c.m11();
    let slow = 1.8 / (c.m11() * (1.0 + d));
    let predicted = (-slow * s.t).exp();
    assert!(
        (rel_err(s, 0) - predicted).abs() < 0.001,
        "surge: remaining error {} vs exp(-t / tau) = {predicted}",
        rel_err(s, 0)
    );
    assert!(rel_err(s, 0) > 0.97);
    for i in 1..4 {
        assert!(rel_err(s, i) > 0.99, "channel {i}: {}", rel_err(s, i));
    }
    // Against the default, which has converged to round-off by then.
    let fast = run(ControllerKind::SmcDo, ObserverGainMode::Default, 601);
    for i in 0..4 {
        assert!(rel_err(&fast[600], i) < 1e-10);
    }
    // And the closed loop then behaves as without an observer: smc_do with literal
    // gains tracks the surge reference like smc (the bias pushes u_e to ~f / (m11 k_u)).
    let smc = run(ControllerKind::Smc, ObserverGainMode::Default, 601);
    let ue = |v: &[Sample]| v[600].smc.u_e;
    let steady = BIAS[0] / (c.m11() * 0.15);
    assert!(
        (ue(&smc) - steady).abs() < 0.1 * steady,
        "smc u_e {}",
        ue(&smc)
    );
    assert!((ue(&ss) - ue(&smc)).abs() < 0.05 * steady);
    assert!(ue(&fast).abs() < 0.01 * steady);
}

#[test]
fn gains_by_group_and_name() {
    use uuv_gym::physics::params::GAIN_NAMES;
    let paper = Gains::paper();
    // get/set by name reach the field of that name in its group.
    for (i, name) in GAIN_NAMES.iter().enumerate() {
        let mut g = paper;
        let v = 10.0 + i as f64;
        g.set(name, v).unwrap();
        assert_eq!(g.get(name), Some(v));
        let changed: Vec<&str> = g
            .iter()
            .zip(paper.iter())
            .filter(|(a, b)| a.1 != b.1)
            .map(|(a, _)| a.0)
            .collect();
        assert_eq!(changed, [*name]);
        let group = match &name[..2] {
            "l_" => "observer",
            _ if ["k_x1", "k_x2", "k_y1", "k_y2"].contains(name) => "guidance",
            _ => "controller",
        };
        let same = (
            g.guidance == paper.guidance,
            g.controller == paper.controller,
            g.observer == paper.observer,
        );
        let want = match group {
            "guidance" => (false, true, true),
            "controller" => (true, false, true),
            _ => (true, true, false),
        };
        assert_eq!(same, want, "{name} is a {group} gain");
        assert_eq!(Gains::from_array(g.as_array()), g);
    }
    assert_eq!(paper.get("k_q"), None);
    assert_eq!(paper.controller.k_s1, std::f64::consts::FRAC_PI_4);

    // set_control_gains replaces guidance and controller, never the observer.
    let mut cl = ClosedLoop::new(&LoopConfig::default()).unwrap();
    let mut other = paper;
    for name in GAIN_NAMES {
        other.set(name, 2.0 * paper.get(name).unwrap()).unwrap();
    }
    cl.set_control_gains(&other);
    assert_eq!(cl.gains().guidance, other.guidance);
    assert_eq!(cl.gains().controller, other.controller);
    assert_eq!(cl.gains().observer, paper.observer);
}
