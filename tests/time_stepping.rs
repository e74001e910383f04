//! Time stepping (SPEC Section 8): classical RK4 under zero-order hold converges at
//! fourth order in h = dt / n_sub; the time base t_k = k dt is a product; K =
//! round(t_final / dt).

mod common;

use common::CONTROLLERS;
use uuv_gym::closed_loop::{n_samples, N_AUG};
use uuv_gym::control::filter::DerivativeMode;
use uuv_gym::control::smc::ControllerKind;
use uuv_gym::physics::disturbance::Disturbance;
use uuv_gym::Tau;
use uuv_gym::{simulate, ClosedLoop, Input, LoopConfig, Scenario};

/// Runs `n` samples and returns the augmented state at t_n (plant, observer, filters).
fn run(cfg: &LoopConfig, n: u64) -> [f64; N_AUG] {
    let mut cl = ClosedLoop::new(cfg).unwrap();
    for _ in 0..n {
        cl.step(Input::Residual(Tau::ZERO)).expect("stays valid");
    }
    *cl.augmented_state()
}

/// Max-norm error of components `range` of the runs with n_sub = 1, 2, 4, 8 against
/// n_sub = 64 (whose own error is 8^4 = 4096 times smaller than that of n_sub = 8).
fn errors(base: &LoopConfig, n: u64, range: std::ops::Range<usize>) -> [f64; 4] {
    let reference = run(&LoopConfig { n_sub: 64, ..*base }, n);
    let mut out = [0.0; 4];
    for (e, n_sub) in out.iter_mut().zip([1, 2, 4, 8]) {
        let x = run(&LoopConfig { n_sub, ..*base }, n);
        *e = range
            .clone()
            .map(|i| (x[i] - reference[i]).abs())
            .fold(0.0, f64::max);
    }
    out
}

#[track_caller]
fn assert_fourth_order(e: [f64; 4], what: &str) {
    for w in e.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (12.0..=20.0).contains(&ratio),
            "{what}: error ratio {ratio} when h halves (errors {e:?}); RK4 gives ~16"
        );
    }
    // The finest error is well above round-off, so the ratios are meaningful.
    assert!(e[3] > 1e-12, "{what}: errors {e:?} at round-off level");
}

#[test]
fn rk4_global_error_falls_16x_per_halving() {
    // 20 s of the paper curve (theta' != 0) with every controller, both derivative modes
    // and the paper disturbance (evaluated at the RK stage times): dt is fixed, so the
    // control sequence is the same function of the state and only h changes.
    for c in CONTROLLERS {
        for derivative in [DerivativeMode::Filter, DerivativeMode::Difference] {
            for (dist, dname) in [
                (Disturbance::none(), "none"),
                (Disturbance::paper(1.0), "paper"),
            ] {
                let base = LoopConfig {
                    derivative,
                    disturbance: dist,
                    ..LoopConfig::paper(Scenario::PaperCurve, c)
                };
                let what = format!("{} {derivative:?} {dname}", c.name());
                assert_fourth_order(errors(&base, 200, 0..8), &format!("{what} plant"));
            }
        }
    }
}

#[test]
fn rk4_observer_and_filter_states_converge_at_fourth_order() {
    let base = LoopConfig::paper(Scenario::PaperLine, ControllerKind::OpsmcDo);
    // Observer disturbance estimates (N, N m) and command-filter states.
    assert_fourth_order(errors(&base, 200, 12..16), "fhat");
    assert_fourth_order(errors(&base, 200, 16..20), "filter");
}

#[test]
fn sample_times_are_k_times_dt() {
    // 5000 samples of dt = 0.1 (no disturbance, to stay inside the envelope cheaply).
    let cfg = common::quiet(Scenario::PaperLine, ControllerKind::SmcDo);
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    let mut accumulated = 0.0;
    let mut differs = 0;
    for k in 0..5000u64 {
        assert_eq!(cl.k(), k);
        assert_eq!(cl.t().to_bits(), (k as f64 * 0.1).to_bits());
        let s = cl.step(Input::Residual(Tau::ZERO)).unwrap();
        assert_eq!(
            s.t.to_bits(),
            (k as f64 * 0.1).to_bits(),
            "t_k at k = {k}: {} vs {}",
            s.t,
            k as f64 * 0.1
        );
        // The reference is evaluated at t_k.
        assert_eq!(s.reference, cfg.path.eval(k as f64 * 0.1));
        if s.t != accumulated {
            differs += 1;
        }
        accumulated += 0.1;
    }
    // Accumulating dt would have drifted: the product is not a tautology here.
    assert!(
        differs > 1000,
        "only {differs} samples differ from a running sum"
    );
}

#[test]
fn disturbance_is_recorded_at_t_k() {
    let cfg = LoopConfig::paper(Scenario::PaperCurve, ControllerKind::OpsmcDo);
    let d = Disturbance::paper(1.0);
    let tr = simulate(&cfg, 200.0, true).unwrap();
    for k in (0..tr.len()).step_by(97) {
        let t = k as f64 * cfg.dt;
        assert_eq!(tr.t[k].to_bits(), t.to_bits());
        // SPEC Section 9 written out.
        let f = [
            4e3 * ((0.02 * t).sin() + (0.05 * t).cos()),
            1e3 * ((0.01 * t).sin() + (0.04 * t).cos()),
            2e3 * ((0.01 * t).sin() + (0.04 * t).cos()),
            3e3 * ((0.05 * t).sin() + (0.03 * t).cos()),
        ];
        let ev = d.eval(t);
        for i in 0..4 {
            assert!((tr.f[4 * k + i] - f[i]).abs() <= 1e-9, "f[{i}] at t = {t}");
            assert!((ev[i] - f[i]).abs() <= 1e-9, "eval f[{i}] at t = {t}");
        }
    }
}

#[test]
fn number_of_samples_is_rounded() {
    assert_eq!(n_samples(3000.0, 0.1).unwrap(), 30000);
    assert_eq!(n_samples(1.0, 0.1).unwrap(), 10);
    assert_eq!(n_samples(0.26, 0.1).unwrap(), 3);
    assert_eq!(n_samples(0.24, 0.1).unwrap(), 2);
    assert_eq!(n_samples(30.04, 0.1).unwrap(), 300);
    assert_eq!(n_samples(29.96, 0.1).unwrap(), 300);
    assert_eq!(n_samples(0.7, 0.25).unwrap(), 3);
    // 0.3 / 0.1 = 2.9999999999999996 in floating point: rounding (not truncation) gives 3.
    let (a, b) = (std::hint::black_box(0.3f64), std::hint::black_box(0.1f64));
    assert!(a / b < 3.0);
    assert_eq!(n_samples(0.3, 0.1).unwrap(), 3);

    let cfg = common::quiet(Scenario::PaperLine, ControllerKind::OpsmcDo);
    for (t_final, k) in [
        (0.26, 3usize),
        (0.3, 3),
        (30.04, 300),
        (29.96, 300),
        (1.0, 10),
    ] {
        let tr = simulate(&cfg, t_final, true).unwrap();
        assert_eq!(tr.len(), k, "t_final = {t_final}");
        assert!(!tr.diverged);
        assert_eq!(tr.t_end.to_bits(), (k as f64 * 0.1).to_bits());
        assert_eq!(tr.state.len(), 8 * k);
        assert_eq!(tr.tau.len(), 3 * k);
        assert_eq!(tr.fhat.len(), 4 * k);
        for (i, t) in tr.t.iter().enumerate() {
            assert_eq!(t.to_bits(), (i as f64 * 0.1).to_bits());
        }
    }
    // With another dt.
    let cfg = LoopConfig { dt: 0.05, ..cfg };
    let tr = simulate(&cfg, 2.01, true).unwrap();
    assert_eq!(tr.len(), 40);
    assert_eq!(tr.t[39].to_bits(), (39.0f64 * 0.05).to_bits());
}

#[test]
fn unrecorded_run_matches_recorded_run() {
    let cfg = LoopConfig::paper(Scenario::PaperCurve, ControllerKind::OpsmcDo);
    let a = simulate(&cfg, 100.0, true).unwrap();
    let b = simulate(&cfg, 100.0, false).unwrap();
    assert!(b.is_empty());
    assert_eq!(a.metrics, b.metrics);
    assert_eq!(a.final_state, b.final_state);
    assert_eq!(a.t_end, b.t_end);
    // Deterministic.
    let c = simulate(&cfg, 100.0, true).unwrap();
    assert_eq!(a.state, c.state);
    assert_eq!(a.tau, c.tau);
}

/// `simulate` keeps one pack layout over the run and the disturbance's sinusoids in it
/// from period to period (no gathering of what the loop carried); `ClosedLoop::step`
/// lays everything out afresh each period. Both give the same bits, over 2.5 anchor
/// spans of the carried sinusoids (exact evaluations at k = 0, 100, 200), with the
/// paper disturbance and with a -0.0 bias (its zero terms are summed too).
#[test]
fn simulate_equals_stepping_period_by_period_bitwise() {
    let n = (5 * uuv_gym::physics::disturbance::ANCHOR_PERIODS / 2) as usize;
    let mut neg = Disturbance::paper(0.5);
    neg.bias = [-0.0, 0.3, -0.0, -0.2];
    for dist in [Disturbance::paper(1.0), neg] {
        for c in CONTROLLERS {
            let cfg = LoopConfig {
                disturbance: dist,
                ..LoopConfig::paper(Scenario::PaperCurve, c)
            };
            let tr = simulate(&cfg, n as f64 * cfg.dt, true).unwrap();
            assert_eq!(tr.len(), n);
            let mut cl = ClosedLoop::new(&cfg).unwrap();
            for k in 0..n {
                let s = cl.step(Input::Residual(Tau::ZERO)).expect("stays valid");
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let what = format!("{} k = {k}", c.name());
                assert_eq!(bits(&s.state), bits(&tr.state[8 * k..8 * k + 8]), "{what}");
                assert_eq!(bits(&s.f), bits(&tr.f[4 * k..4 * k + 4]), "{what}");
                assert_eq!(
                    bits(&s.tau.to_array()),
                    bits(&tr.tau[3 * k..3 * k + 3]),
                    "{what}"
                );
            }
            assert_eq!(cl.metrics(), tr.metrics);
        }
    }
}
