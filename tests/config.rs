//! Configuration validation (every error is `CoreError::InvalidParameter` naming the
//! parameter) and the plant-only model perturbation (SPEC Section 2).

mod common;

use serde_json::json;
use uuv_gym::closed_loop::n_samples;
use uuv_gym::config::{from_deserializer, SimulateArgs};
use uuv_gym::control::observer::ObserverGainMode;
use uuv_gym::control::smc::{smc, ControllerKind};
use uuv_gym::physics::disturbance::Disturbance;
use uuv_gym::physics::model::Vehicle;
use uuv_gym::physics::params::{Coefficients, Gains, Perturbation, GAIN_NAMES};
use uuv_gym::Tau;
use uuv_gym::{simulate, ClosedLoop, CoreError, Input, LoopConfig, Scenario};

/// `simulate`'s arguments `v` as the front ends read them: the validated loop, t_final
/// and whether to record.
fn simulate_args(v: serde_json::Value) -> Result<(LoopConfig, f64, bool), CoreError> {
    from_deserializer::<SimulateArgs, _>("simulate", v)?.loop_config()
}

/// Asserts that `r` is an `InvalidParameter` error named `name`, whose message names it.
#[track_caller]
fn assert_invalid<T: std::fmt::Debug>(r: Result<T, CoreError>, name: &str) {
    match r {
        Err(e @ CoreError::InvalidParameter { .. }) => {
            let CoreError::InvalidParameter { name: n, .. } = &e else {
                unreachable!()
            };
            assert_eq!(n, name, "wrong parameter named in {e}");
            assert!(
                e.to_string().contains(name),
                "message {e} does not name {name}"
            );
        }
        other => panic!("expected InvalidParameter {name}, got {other:?}"),
    }
}

/// Both entry points reject `cfg` naming `name`.
#[track_caller]
fn assert_config_invalid(cfg: &LoopConfig, name: &str) {
    assert_invalid(cfg.validate(), name);
    assert_invalid(ClosedLoop::new(cfg), name);
    assert_invalid(simulate(cfg, 1.0, false), name);
}

#[test]
fn default_config_is_valid() {
    LoopConfig::default().validate().unwrap();
    for sc in [Scenario::PaperLine, Scenario::PaperCurve] {
        for c in common::CONTROLLERS {
            LoopConfig::paper(sc, c).validate().unwrap();
        }
    }
}

#[test]
fn dt_must_be_positive_and_finite() {
    for dt in [0.0, -0.1, f64::NAN, f64::INFINITY, -0.0] {
        let cfg = LoopConfig {
            dt,
            ..LoopConfig::default()
        };
        assert_config_invalid(&cfg, "dt");
        assert_invalid(n_samples(10.0, dt), "dt");
    }
}

#[test]
fn n_sub_must_be_at_least_one() {
    let cfg = LoopConfig {
        n_sub: 0,
        ..LoopConfig::default()
    };
    assert_config_invalid(&cfg, "n_sub");
    let cfg = LoopConfig {
        n_sub: 1,
        ..LoopConfig::default()
    };
    cfg.validate().unwrap();
}

#[test]
fn opsmc_weights_must_be_positive() {
    for i in 0..3 {
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let mut cfg = LoopConfig::default();
            cfg.opsmc_weights[i] = bad;
            assert_config_invalid(&cfg, "opsmc_weights");
        }
    }
}

#[test]
fn tau_limits_must_be_positive() {
    for i in 0..3 {
        for bad in [0.0, -5.0, f64::NAN, f64::INFINITY] {
            let mut l = [1e4, 1e4, 1e4];
            l[i] = bad;
            let cfg = LoopConfig {
                tau_limits: Some(l),
                ..LoopConfig::default()
            };
            assert_config_invalid(&cfg, "tau_limits");
        }
    }
}

#[test]
fn tau_limits_saturate_the_applied_input() {
    let lim = [300.0, 200.0, 100.0];
    let cfg = LoopConfig {
        tau_limits: Some(lim),
        ..LoopConfig::default()
    };
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    let mut saturated = 0;
    for _ in 0..100 {
        let s = cl.step(Input::Residual(Tau::ZERO)).unwrap();
        let (tau, base, nom) = (
            s.tau.to_array(),
            s.tau_base.to_array(),
            s.smc.tau.to_array(),
        );
        for (i, l) in lim.iter().enumerate() {
            assert!(tau[i].abs() <= *l);
            assert_eq!(tau[i], base[i]);
            if nom[i].abs() > *l {
                saturated += 1;
            }
        }
    }
    assert!(saturated > 0, "limits never active: the check is vacuous");
}

#[test]
fn gains_are_validated_by_name() {
    let mut g = Gains::paper();
    assert_invalid(g.set("k_foo", 1.0), "gains");
    assert_invalid(g.set("K_U", 1.0), "gains");
    assert_invalid(g.set("k_u", -1.0), "gains[\"k_u\"]");
    assert_invalid(g.set("l_fr", f64::NAN), "gains[\"l_fr\"]");
    assert_eq!(g, Gains::paper(), "a rejected value must not be stored");
    g.set("k_u", 0.3).unwrap();
    assert_eq!(g.controller.k_u, 0.3);
    g.set("k_u", 0.0).unwrap();
    // Every gain field of a config is validated under its own name.
    for (i, name) in GAIN_NAMES.iter().enumerate() {
        let mut a = Gains::paper().as_array();
        a[i] = -0.5;
        let cfg = LoopConfig {
            gains: Gains::from_array(a),
            ..LoopConfig::default()
        };
        assert_config_invalid(&cfg, &format!("gains[{name:?}]"));
    }
}

#[test]
fn perturbation_is_validated_by_name() {
    let mut p = Perturbation::none();
    assert_invalid(p.set("X_foo", 0.1), "perturbation");
    assert_invalid(p.set("x_udot", 0.1), "perturbation");
    for bad in [-1.0, -1.5, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert_invalid(p.set("X_udot", bad), "perturbation[\"X_udot\"]");
        assert_invalid(p.set("W", bad), "perturbation[\"W\"]");
    }
    assert!(p.is_none(), "a rejected delta must not be stored");
    p.set("X_udot", -0.999).unwrap();
    p.set("I_z", 2.0).unwrap();
    assert!(!p.is_none());
}

#[test]
fn config_with_a_bad_perturbation_delta_is_rejected() {
    // `Perturbation`'s deltas are public fields, so a config can carry a delta <= -1 that
    // `Perturbation::set` would refuse; SPEC Section 2's perturbation c (1 + delta) then
    // flips or zeroes a coefficient (here W, hence the mass).
    let mut cfg = LoopConfig::default();
    cfg.perturbation.w = -1.0;
    assert_config_invalid(&cfg, "perturbation[\"W\"]");
}

#[test]
fn option_names_are_validated() {
    // Every name is parsed by the configuration layer, whose messages name the field
    // and list the allowed names.
    for (field, bad) in [
        ("controller", "pid"),
        ("scenario", "paper"),
        ("guidance", "los"),
        ("derivative", "exact"),
        ("observer_gains", "literal"),
        ("disturbance", "wind"),
    ] {
        let e = simulate_args(json!({ field: bad })).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(field) && msg.contains("allowed"), "{msg}");
    }
    let name = |field: &str, v: &str| simulate_args(json!({ field: v })).unwrap();
    for (v, kind) in [
        ("smc", ControllerKind::Smc),
        ("smc_do", ControllerKind::SmcDo),
        ("opsmc_do", ControllerKind::OpsmcDo),
    ] {
        assert_eq!(name("controller", v).0.controller, kind);
    }
    assert_eq!(
        name("scenario", "paper-curve").0.path,
        Scenario::PaperCurve.path()
    );
    assert_eq!(
        name("observer_gains", "literal-gains").0.observer_gains,
        ObserverGainMode::LiteralGains
    );
}

#[test]
fn t_final_is_validated() {
    for t in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert_invalid(n_samples(t, 0.1), "t_final");
        assert_invalid(simulate(&LoopConfig::default(), t, false), "t_final");
    }
    // Rounds to zero samples.
    assert_invalid(n_samples(0.04, 0.1), "t_final");
    // The cap of 1e10 samples is inclusive (the exported `max_samples`).
    assert_eq!(n_samples(1e6, 1e-4).unwrap(), 10_000_000_000);
    assert_invalid(n_samples(1.00001e6, 1e-4), "t_final");
}

// ---- perturbation acts on the plant only ------------------------------------------------

fn perturbed() -> Perturbation {
    let mut p = Perturbation::none();
    p.set("X_udot", 0.3).unwrap();
    p.set("N_r", -0.2).unwrap();
    p.set("Z_w", 0.25).unwrap();
    p.set("W", 0.05).unwrap();
    p
}

#[test]
fn perturbation_leaves_the_nominal_vehicle_alone() {
    let cfg = LoopConfig {
        perturbation: perturbed(),
        disturbance: Disturbance::none(),
        ..LoopConfig::default()
    };
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    assert_eq!(*cl.nominal(), Vehicle::default());
    let plant = Vehicle::new(&Coefficients::nps_auv_ii().perturbed(&cfg.perturbation));
    assert_ne!(plant, Vehicle::default());
    // The controller evaluates its laws on the nominal vehicle at every sample.
    for _ in 0..50 {
        let s = cl.step(Input::Residual(Tau::ZERO)).unwrap();
        let g = &cl.gains().controller;
        let nominal = smc(
            &Vehicle::default(),
            g,
            &s.state,
            &s.refs,
            &s.reference,
            &s.fhat,
        );
        assert_eq!(nominal.tau, s.smc.tau);
        let on_plant = smc(&plant, g, &s.state, &s.refs, &s.reference, &s.fhat);
        assert_ne!(on_plant.tau, s.smc.tau);
    }
    assert_eq!(*cl.nominal(), Vehicle::default());
}

#[test]
fn perturbation_changes_the_results_through_the_plant() {
    let base = LoopConfig {
        disturbance: Disturbance::none(),
        ..LoopConfig::default()
    };
    let pert = LoopConfig {
        perturbation: perturbed(),
        ..base
    };
    let mut a = ClosedLoop::new(&base).unwrap();
    let mut b = ClosedLoop::new(&pert).unwrap();
    // Sample 0 sees the same state, so guidance, controller and observer (all nominal)
    // produce exactly the same outputs.
    let (sa, sb) = (
        a.step(Input::Residual(Tau::ZERO)).unwrap(),
        b.step(Input::Residual(Tau::ZERO)).unwrap(),
    );
    assert_eq!(sa, sb);
    // Then the plants part.
    assert_ne!(a.state(), b.state());
    let mut max_fhat_a: f64 = 0.0;
    let mut max_fhat_b: f64 = 0.0;
    for _ in 0..300 {
        let sa = a.step(Input::Residual(Tau::ZERO)).unwrap();
        let sb = b.step(Input::Residual(Tau::ZERO)).unwrap();
        max_fhat_a = sa.fhat.iter().fold(max_fhat_a, |m, f| m.max(f.abs()));
        max_fhat_b = sb.fhat.iter().fold(max_fhat_b, |m, f| m.max(f.abs()));
    }
    // The nominal observer sees no mismatch on the nominal plant, and sees the model
    // error of the perturbed one as a disturbance.
    assert!(max_fhat_a < 1e-6, "fhat {max_fhat_a} on the nominal plant");
    assert!(
        max_fhat_b > 10.0,
        "fhat {max_fhat_b} on the perturbed plant"
    );
    // And the recorded runs differ.
    let ta = simulate(&base, 100.0, true).unwrap();
    let tb = simulate(&pert, 100.0, true).unwrap();
    assert_ne!(ta.metrics, tb.metrics);
    assert_ne!(ta.final_state, tb.final_state);
    assert_eq!(ta.t[..], tb.t[..]);
}
