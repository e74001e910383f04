//! Validity envelope (SPEC Sections 2, 10, 11): with the defaults "smc" leaves it (u < 0)
//! at about t = 190 s on both paper paths; the record then holds exactly the samples
//! before, the metrics cover those, and t_end is the divergence time. "smc_do" and
//! "opsmc_do" stay inside for the full 3000 s, OPSMC+DO within a few per cent of SMC+DO.
//!
//! Revision 2 of the envelope: `0 <= u <= 25`, `|v| <= 10`, `|w| <= 10` [m/s],
//! `|r| <= 5` [rad/s], the whole augmented state finite; a non-finite input (`tau_nom`
//! or the applied tau) ends the run at its sample; the state at t_final = K dt is checked
//! too.

mod common;

use uuv_gym::closed_loop::Trajectory;
use uuv_gym::control::smc::ControllerKind;
use uuv_gym::Tau;
use uuv_gym::{simulate, ClosedLoop, CoreError, Input, LoopConfig, Metrics, Scenario};

const PATHS: [Scenario; 2] = [Scenario::PaperLine, Scenario::PaperCurve];

/// Metrics of Eq. (28) recomputed from the recorded arrays.
fn recompute(tr: &Trajectory, dt: f64) -> Metrics {
    let mut m = Metrics::default();
    for k in 0..tr.len() {
        m.iae[0] += tr.xe[k].abs() * dt;
        m.iae[1] += tr.ye[k].abs() * dt;
        m.iae[2] += tr.ze[k].abs() * dt;
        for i in 0..3 {
            m.isv[i] += tr.tau[3 * k + i].powi(2) * dt;
        }
    }
    m
}

#[track_caller]
fn assert_metrics_match(got: &Metrics, want: &Metrics) {
    for i in 0..3 {
        common::assert_rel(got.iae[i], want.iae[i], 1e-12, 1e-300, "IAE");
        common::assert_rel(got.isv[i], want.isv[i], 1e-12, 1e-300, "ISV");
    }
}

fn u_of(tr: &Trajectory, k: usize) -> f64 {
    tr.state[8 * k + 4]
}

#[test]
fn smc_leaves_the_envelope_near_190_s() {
    for sc in PATHS {
        let cfg = LoopConfig::paper(sc, ControllerKind::Smc);
        let tr = simulate(&cfg, sc.t_final(), true).unwrap();
        assert!(tr.diverged, "{sc:?}: smc did not diverge");
        assert!(
            (180.0..=200.0).contains(&tr.t_end),
            "{sc:?}: smc diverged at {} s, SPEC says about 190 s",
            tr.t_end
        );
        // Exactly the samples before the divergence sample are recorded.
        let n = tr.len();
        assert_eq!(tr.t_end.to_bits(), (n as f64 * cfg.dt).to_bits());
        assert_eq!(tr.t[n - 1].to_bits(), ((n - 1) as f64 * cfg.dt).to_bits());
        assert_eq!(tr.state.len(), 8 * n);
        // All recorded samples are valid; the state at t_end is the first with u < 0.
        for k in 0..n {
            assert!(u_of(&tr, k) >= 0.0, "{sc:?}: u < 0 recorded at k = {k}");
            assert!(tr.state[8 * k..8 * k + 8].iter().all(|v| v.is_finite()));
        }
        assert!(tr.final_state.iter().all(|v| v.is_finite()));
        assert!(
            tr.final_state[4] < 0.0,
            "{sc:?}: final state {:?}",
            tr.final_state
        );
        // The cause SPEC Section 10 names: u falls from the cruise speed to below zero.
        assert!(u_of(&tr, n - 1) < 1.0);
        // The metrics cover exactly the recorded samples.
        assert_metrics_match(&tr.metrics, &recompute(&tr, cfg.dt));
        // An unrecorded run reports the same.
        let quiet = simulate(&cfg, sc.t_final(), false).unwrap();
        assert!(quiet.diverged);
        assert_eq!(quiet.t_end, tr.t_end);
        assert_eq!(quiet.metrics, tr.metrics);
        assert_eq!(quiet.final_state, tr.final_state);
    }
}

#[test]
fn closed_loop_stops_at_the_divergence_sample() {
    let cfg = LoopConfig::paper(Scenario::PaperLine, ControllerKind::Smc);
    let tr = simulate(&cfg, 3000.0, true).unwrap();
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    let mut n = 0;
    while cl.step(Input::Residual(Tau::ZERO)).is_some() {
        n += 1;
    }
    assert_eq!(n, tr.len());
    assert!(cl.diverged());
    assert!(!cl.state_valid());
    assert!(cl.state()[4] < 0.0);
    let (k, state, metrics) = (cl.k(), cl.state(), cl.metrics());
    // Further steps do nothing.
    assert!(cl.step(Input::Residual(Tau::ZERO)).is_none());
    assert_eq!((cl.k(), cl.state(), cl.metrics()), (k, state, metrics));
    assert_eq!(metrics, tr.metrics);
}

#[test]
fn observer_controllers_stay_inside_for_3000_s() {
    for sc in PATHS {
        let mut iae = vec![];
        for c in [ControllerKind::SmcDo, ControllerKind::OpsmcDo] {
            let cfg = LoopConfig::paper(sc, c);
            let tr = simulate(&cfg, sc.t_final(), true).unwrap();
            assert!(
                !tr.diverged,
                "{sc:?} {}: diverged at {}",
                c.name(),
                tr.t_end
            );
            assert_eq!(tr.len(), 30000);
            assert_eq!(tr.t_end.to_bits(), (30000.0f64 * 0.1).to_bits());
            assert!((0..tr.len()).all(|k| u_of(&tr, k) >= 0.0));
            assert!(tr.final_state.iter().all(|v| v.is_finite()));
            assert_metrics_match(&tr.metrics, &recompute(&tr, cfg.dt));
            iae.push(tr.metrics.iae);
        }
        // SPEC Section 6: OPSMC+DO behaves almost exactly like SMC+DO, slightly worse.
        let (smc_do, opsmc_do) = (iae[0], iae[1]);
        for (i, tol) in [(0, 0.015), (1, 0.015), (2, 0.03)] {
            let r = opsmc_do[i] / smc_do[i];
            assert!(
                (1.0..=1.0 + tol).contains(&r),
                "{sc:?}: IAE[{i}] opsmc_do / smc_do = {r}"
            );
        }
        let total = |v: [f64; 3]| v[0] + v[1] + v[2];
        let r = total(opsmc_do) / total(smc_do);
        assert!((1.0..=1.015).contains(&r), "{sc:?}: total IAE ratio {r}");
    }
}

#[test]
fn non_finite_initial_state_is_rejected() {
    for i in 0..8 {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut cfg = LoopConfig::default();
            cfg.initial_state[i] = bad;
            for err in [
                ClosedLoop::new(&cfg).err(),
                simulate(&cfg, 10.0, true).err(),
            ] {
                match err {
                    Some(CoreError::InvalidParameter { name, .. }) => {
                        assert_eq!(name, "initial_state")
                    }
                    other => panic!("initial_state[{i}] = {bad}: {other:?}"),
                }
            }
        }
    }
}

#[test]
fn reverse_initial_speed_ends_the_run_at_once() {
    // A finite state outside the envelope is not a configuration error: the run ends at
    // its first sample, flagged diverged, with nothing recorded.
    let mut cfg = LoopConfig::default();
    cfg.initial_state[4] = -0.5;
    let tr = simulate(&cfg, 100.0, true).unwrap();
    assert!(tr.diverged);
    assert!(tr.is_empty());
    assert_eq!(tr.t_end, 0.0);
    assert_eq!(tr.metrics, Metrics::default());
    assert_eq!(tr.final_state, cfg.initial_state);
    // u = 0 is still inside.
    cfg.initial_state[4] = 0.0;
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    assert!(cl.state_valid());
    assert!(cl.step(Input::Residual(Tau::ZERO)).is_some());
}

#[test]
fn a_state_that_becomes_invalid_ends_the_run() {
    // A direct reverse thrust drives u below zero within one period...
    let cfg = LoopConfig::default();
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    let s0 = cl.step(Input::Direct(Tau::new(-6e5, 0.0, 0.0))).unwrap();
    assert_eq!(s0.tau, Tau::new(-6e5, 0.0, 0.0));
    assert!(cl.state()[4] < 0.0);
    let after = (cl.k(), cl.state(), cl.metrics());
    assert!(cl.step(Input::Residual(Tau::ZERO)).is_none());
    assert!(cl.diverged());
    assert_eq!((cl.k(), cl.state(), cl.metrics()), after);
    // The metrics hold the one valid sample.
    let m = cl.metrics();
    common::assert_rel(
        m.isv[0],
        6e5 * 6e5 * 0.1,
        1e-12,
        1.0,
        "ISV of the valid sample",
    );
    assert_eq!(m.isv[1], 0.0);

    // ...and a non-finite input ends the run at its own sample (SPEC revision 2): the
    // state, the sample index and the metrics stay those before it.
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    let before = (cl.k(), cl.state(), cl.metrics());
    assert!(cl
        .step(Input::Direct(Tau::new(f64::INFINITY, 0.0, 0.0)))
        .is_none());
    assert!(cl.diverged());
    assert_eq!((cl.k(), cl.state(), cl.metrics()), before);
}

/// A loop in the paper's Case 1 with OPSMC+DO, started from `state`.
fn from_state(state: [f64; 8]) -> LoopConfig {
    LoopConfig {
        initial_state: state,
        ..LoopConfig::default()
    }
}

#[test]
fn envelope_bounds_are_inclusive_per_velocity() {
    use uuv_gym::physics::model::{
        in_envelope, ENVELOPE_R_MAX, ENVELOPE_U_MAX, ENVELOPE_U_MIN, ENVELOPE_V_MAX, ENVELOPE_W_MAX,
    };
    assert_eq!(
        (
            ENVELOPE_U_MIN,
            ENVELOPE_U_MAX,
            ENVELOPE_V_MAX,
            ENVELOPE_W_MAX,
            ENVELOPE_R_MAX
        ),
        (0.0, 25.0, 10.0, 10.0, 5.0)
    );
    let s0 = uuv_gym::mission::paper::PAPER_INITIAL_STATE;
    assert!(in_envelope(&s0));
    // (index, largest value inside, smallest value outside, same for the negative side)
    for (i, bound) in [(5, 10.0), (6, 10.0), (7, 5.0)] {
        for sign in [1.0, -1.0] {
            let mut s = s0;
            s[i] = sign * bound;
            assert!(in_envelope(&s), "{i}: {} is inside", s[i]);
            let cl = ClosedLoop::new(&from_state(s)).unwrap();
            assert!(cl.state_valid());
            s[i] = sign * bound * (1.0 + f64::EPSILON);
            assert!(!in_envelope(&s), "{i}: {} is outside", s[i]);
            let tr = simulate(&from_state(s), 10.0, true).unwrap();
            assert!(tr.diverged && tr.is_empty() && tr.t_end == 0.0);
            assert_eq!(tr.final_state, s);
        }
    }
    let mut s = s0;
    s[4] = 25.0;
    assert!(in_envelope(&s));
    s[4] = 25.0 * (1.0 + f64::EPSILON);
    assert!(!in_envelope(&s));
    let tr = simulate(&from_state(s), 10.0, true).unwrap();
    assert!(tr.diverged && tr.is_empty());
    // Position and heading are not bounded, only finite.
    let mut s = s0;
    s[0] = 1e12;
    s[3] = -1e3;
    assert!(in_envelope(&s));
    s[2] = f64::NAN;
    assert!(!in_envelope(&s));
}

/// Direct thrust that drives one velocity past its bound within one control period:
/// the run ends at the next sample with the one sample recorded.
#[test]
fn a_run_away_past_each_bound_ends_the_run() {
    // (input, state index, bound): tau_u drives u past 25 m/s, tau_r drives r past
    // 5 rad/s, tau_w drives w past 10 m/s. (Sway is unactuated; its bound is exercised
    // by `envelope_bounds_are_inclusive_per_velocity`.)
    let cases: [(Tau, usize, f64); 3] = [
        (Tau::new(3e6, 0.0, 0.0), 4, 25.0),
        (Tau::new(0.0, 3e6, 0.0), 7, 5.0),
        (Tau::new(0.0, 0.0, 6e6), 6, 10.0),
    ];
    for (tau, i, bound) in cases {
        let mut cl = ClosedLoop::new(&LoopConfig::default()).unwrap();
        let mut n = 0;
        while let Some(s) = cl.step(Input::Direct(tau)) {
            assert_eq!(s.tau, tau);
            assert!(s.state[i].abs() <= bound);
            n += 1;
            assert!(n < 100, "{tau:?}: state {:?} never left", cl.state());
        }
        assert!(cl.diverged());
        assert!(cl.state()[i].abs() > bound, "{tau:?}: {:?}", cl.state());
        assert!(cl.state().iter().all(|v| v.is_finite()));
        // The metrics hold the n recorded samples: finite, and tau^2 dt each.
        let m = cl.metrics();
        assert!(m.is_finite());
        for (isv, t) in m.isv.iter().zip(tau.to_array()) {
            common::assert_rel(*isv, n as f64 * t * t * 0.1, 1e-12, 1e-300, "ISV");
        }
    }
}

#[test]
fn extreme_opsmc_weights_or_gains_give_a_non_finite_input_and_diverge() {
    // Each of these makes tau_nom or the applied tau non-finite at the first sample.
    let mut cases = vec![];
    for w in [
        [1e308, 1e308, 1e308],
        [1e308, 1.0, 1.0],
        [1.0, 1e308, 1e-300],
    ] {
        cases.push(LoopConfig {
            opsmc_weights: w,
            ..LoopConfig::default()
        });
    }
    for name in ["k_u", "k_s1", "k_s2", "k_psi", "k_z"] {
        let mut cfg = LoopConfig::default();
        cfg.gains.set(name, 1e308).unwrap();
        cfg.initial_state[2] = 1.0; // depth error, so the depth law has something to gain
        cfg.initial_state[3] = 0.3; // heading error likewise
        cases.push(cfg);
    }
    for cfg in cases {
        for record in [true, false] {
            let tr = simulate(&cfg, 100.0, record).unwrap();
            let what = (cfg.opsmc_weights, cfg.gains);
            assert!(tr.diverged, "{what:?}");
            assert_eq!(tr.t_end, tr.len() as f64 * cfg.dt, "{what:?}");
            assert!(tr.metrics.is_finite(), "{what:?}");
            assert!(tr.tau.iter().chain(&tr.tau_nom).all(|v| v.is_finite()));
            assert!(tr.final_state.iter().all(|v| v.is_finite()));
        }
    }
}

#[test]
fn a_non_finite_input_mid_run_reports_the_samples_before_it() {
    let cfg = LoopConfig::default();
    let mut cl = ClosedLoop::new(&cfg).unwrap();
    for _ in 0..5 {
        cl.step(Input::Residual(Tau::ZERO)).unwrap();
    }
    let before = (cl.k(), cl.state(), cl.metrics(), *cl.augmented_state());
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for input in [
            Input::Direct(Tau::new(0.0, bad, 0.0)),
            Input::Residual(Tau::new(0.0, 0.0, bad)),
        ] {
            let mut c = cl.clone();
            let ev = c.evaluate();
            assert!(c.advance(&ev, input).is_none());
            assert!(c.diverged());
            assert_eq!(
                (c.k(), c.state(), c.metrics(), *c.augmented_state()),
                before
            );
            assert!(c.step(Input::Residual(Tau::ZERO)).is_none());
        }
    }
    // A finite input whose square overflows the ISV ends the run the same way, so that the
    // metrics of a run that is not flagged diverged are finite.
    let mut c = cl;
    assert!(c.step(Input::Direct(Tau::new(1e200, 0.0, 0.0))).is_none());
    assert!(c.diverged());
    assert_eq!(c.metrics(), before.2);
}

#[test]
fn the_state_at_t_final_is_checked_too() {
    // "smc" on the line: u < 0 at t = 190.0 s. With t_final = 189.9 s the last sample
    // is k = 1898 (t = 189.8 s) and the state at K dt = 189.9 s is already outside.
    let cfg = LoopConfig::paper(Scenario::PaperLine, ControllerKind::Smc);
    let full = simulate(&cfg, 3000.0, true).unwrap();
    let t_div = full.t_end;
    let k_div = full.len();
    let tr = simulate(&cfg, t_div, true).unwrap();
    assert!(tr.diverged, "end state {:?}", tr.final_state);
    assert_eq!(tr.len(), k_div, "all K samples are reported");
    assert_eq!(tr.t_end, full.t_end);
    assert_eq!(tr.final_state, full.final_state);
    assert_eq!(tr.metrics, full.metrics);
    assert!(tr.final_state[4] < 0.0);
    // The case.
    let tr = simulate(&cfg, 189.9, false).unwrap();
    assert!(tr.diverged);
    assert!(tr.final_state[4] < 0.0);
    assert_eq!(tr.t_end.to_bits(), (1899.0f64 * 0.1).to_bits());
    // One sample shorter, the end state is still inside.
    let tr = simulate(&cfg, t_div - cfg.dt, true).unwrap();
    assert!(!tr.diverged);
    assert_eq!(tr.len(), k_div - 1);
    assert!(tr.final_state[4] >= 0.0);
}

/// Every number a sample reports.
fn sample_values(s: &uuv_gym::Sample) -> Vec<f64> {
    let g = &s.guidance;
    let r = &s.refs;
    let mut v = vec![s.t, g.xe, g.ye, g.ze, g.theta, g.theta_dot, g.psi_d, g.u_d];
    v.extend([r.psi, r.r, r.r_dot, r.u, r.u_dot]);
    v.extend([s.smc.u_e, s.smc.psi_e, s.smc.s_psi, s.smc.s_z]);
    v.extend(s.state);
    v.extend(
        s.reference
            .p
            .iter()
            .chain(&s.reference.dp)
            .chain(&s.reference.ddp),
    );
    for tau in [s.smc.tau, s.tau_base, s.tau] {
        v.extend(tau.to_array());
    }
    v.extend(s.f.iter().chain(&s.fhat));
    v
}

#[test]
fn random_perturbed_runs_report_nothing_non_finite() {
    // Property check in the spirit of the issue's +-40 % perturbation episodes: random
    // plant perturbations up to 40 % and random residual inputs of every magnitude up to
    // 1e300. Runs that stay valid report only finite values inside the envelope; runs that
    // leave it stop, with finite metrics.
    use rand::{Rng, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;
    use uuv_gym::physics::model::in_envelope;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(20261215);
    let controllers = [
        ControllerKind::Smc,
        ControllerKind::SmcDo,
        ControllerKind::OpsmcDo,
    ];
    let scales = [0.0, 1e3, 1e4, 1e5, 1e6, 1e150, 1e300];
    let (mut diverged, mut survived) = (0, 0);
    for case in 0..84 {
        let mut cfg = LoopConfig::paper(PATHS[case % 2], controllers[case % 3]);
        for d in cfg.perturbation.values_mut() {
            *d = rng.random_range(-0.4..=0.4);
        }
        let scale = scales[case % scales.len()];
        let mut cl = ClosedLoop::new(&cfg).unwrap();
        for _ in 0..1500 {
            let mut draw = || rng.random_range(-1.0..=1.0) * scale;
            let residual = Tau::new(draw(), draw(), draw());
            let Some(s) = cl.step(Input::Residual(residual)) else {
                break;
            };
            assert!(in_envelope(&s.state), "case {case}: {:?}", s.state);
            let v = sample_values(&s);
            assert!(v.iter().all(|x| x.is_finite()), "case {case}: {s:?}");
            assert!(cl.metrics().is_finite(), "case {case}");
        }
        assert!(cl.metrics().is_finite(), "case {case}");
        if cl.diverged() {
            diverged += 1;
        } else {
            survived += 1;
        }
    }
    // Both outcomes occur, so neither branch of the property is vacuous.
    assert!(
        diverged > 10 && survived > 10,
        "{diverged} diverged, {survived} survived"
    );
}
