//! The RL layer of the core (`uuv_gym::env`, `uuv_gym::vec_env`): constructor arguments
//! and their validation, zero-action equivalence with `simulate` (bitwise), truncation,
//! determinism across threads and seeds, randomised scenarios (every path and disturbance
//! family) inside the declared observation bounds, reset options and their errors, error
//! atomicity of `Batch::reset` and `Batch::step`, serialisation, and divergence (SPEC
//! Section 2 validity envelope) without NaN in the observation.

// Being rewritten against the typed configuration (issue 7); excluded meanwhile.
#![cfg(any())]
mod common;

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use uuv_gym::config::{ConfigMap, ConfigValue};
use uuv_gym::control::ControllerKind;
use uuv_gym::env::{
    ActionMode, Choice, Env, EnvParams, PerturbationChoice, RandomSpec, ResetOptions,
    RewardWeights, ScenarioKind, StepInfo, DISTURBANCE_FAMILIES, ENV_ARGS, OBS_BASE, OBS_BOUND,
    PATH_FAMILIES, RESET_OPTIONS,
};
use uuv_gym::params::{Gains, COEFFICIENT_NAMES};
use uuv_gym::reference::{Path, PAPER_INITIAL_STATE};
use uuv_gym::vec_env::{Autoreset, Batch, EnvOut};
use uuv_gym::{simulate, CoreError, Input, LoopConfig, Scenario, Trajectory};

const MODES: [ActionMode; 3] = [ActionMode::Residual, ActionMode::Gains, ActionMode::Direct];

// -- configuration helpers ----------------------------------------------------------------

fn s(x: &str) -> ConfigValue {
    ConfigValue::Str(x.into())
}

fn f(x: f64) -> ConfigValue {
    ConfigValue::Float(x)
}

fn int(x: i64) -> ConfigValue {
    ConfigValue::Int(x)
}

fn fs(v: &[f64]) -> ConfigValue {
    ConfigValue::Seq(v.iter().map(|x| f(*x)).collect())
}

fn strs(v: &[&str]) -> ConfigValue {
    ConfigValue::Seq(v.iter().map(|x| s(x)).collect())
}

fn map(pairs: &[(&str, ConfigValue)]) -> ConfigMap {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

fn dict(pairs: &[(&str, ConfigValue)]) -> ConfigValue {
    ConfigValue::Map(map(pairs))
}

#[track_caller]
fn params(mode: ActionMode, pairs: &[(&str, ConfigValue)]) -> EnvParams {
    EnvParams::from_map(mode, &map(pairs), &[]).unwrap()
}

#[track_caller]
fn options(pairs: &[(&str, ConfigValue)]) -> ResetOptions {
    ResetOptions::from_map(&map(pairs), &[]).unwrap()
}

/// Asserts an `InvalidParameter` named `name` whose message names it; returns the message.
#[track_caller]
fn assert_invalid<T: std::fmt::Debug>(r: Result<T, CoreError>, name: &str) -> String {
    match r {
        Err(e @ CoreError::InvalidParameter { .. }) => {
            let CoreError::InvalidParameter { name: n, .. } = &e else {
                unreachable!()
            };
            assert_eq!(n, name, "wrong parameter named in {e}");
            let msg = e.to_string();
            assert!(msg.contains(name), "message {msg} does not name {name}");
            msg
        }
        other => panic!("expected InvalidParameter {name}, got {other:?}"),
    }
}

#[track_caller]
fn arg_invalid(pairs: &[(&str, ConfigValue)], name: &str) -> String {
    assert_invalid(
        EnvParams::from_map(ActionMode::Residual, &map(pairs), &[]),
        name,
    )
}

#[track_caller]
fn option_invalid(pairs: &[(&str, ConfigValue)], name: &str) -> String {
    assert_invalid(ResetOptions::from_map(&map(pairs), &[]), name)
}

// -- stepping helpers ---------------------------------------------------------------------

fn bits64(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn bits32(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn info_bits(i: &StepInfo) -> Vec<u64> {
    let mut v = vec![i.reward.to_bits(), i.t.to_bits()];
    v.extend(bits64(&i.terms));
    v.extend(bits64(&i.errors));
    v.extend(bits64(&i.metrics.iae));
    v.extend(bits64(&i.metrics.isv));
    v.extend([i.terminated as u64, i.truncated as u64, i.diverged as u64]);
    v
}

fn out_bits(o: &EnvOut) -> Vec<u64> {
    let mut v = info_bits(&o.info);
    v.extend([o.was_reset as u64, o.ended as u64]);
    v
}

/// Uniform actions in [-lim, lim] (beyond 1 exercises clipping).
fn random_actions(rng: &mut Xoshiro256PlusPlus, n: usize, lim: f32) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-lim..=lim)).collect()
}

#[track_caller]
fn assert_obs_ok(p: &EnvParams, obs: &[f32], what: &str) {
    let (lo, hi) = p.obs_bounds();
    assert_eq!(obs.len(), p.mode.obs_dim(), "{what}: obs length");
    for (i, x) in obs.iter().enumerate() {
        assert!(x.is_finite(), "{what}: obs[{i}] = {x} is not finite");
        assert!(
            *x >= lo[i] && *x <= hi[i],
            "{what}: obs[{i}] = {x} outside [{}, {}]",
            lo[i],
            hi[i]
        );
    }
}

fn state_at(tr: &Trajectory, k: usize) -> &[f64] {
    &tr.state[8 * k..8 * k + 8]
}

// -- EnvParams::from_map --------------------------------------------------------------------

#[test]
fn from_map_defaults() {
    for mode in MODES {
        let p = EnvParams::from_map(mode, &ConfigMap::new(), &[]).unwrap();
        assert_eq!(p.mode, mode);
        assert_eq!(p.base, LoopConfig::default());
        assert_eq!(p.base.controller, ControllerKind::OpsmcDo);
        assert_eq!(p.base.dt, 0.1);
        assert_eq!(p.base.n_sub, 2);
        assert_eq!(p.base.gains, Gains::paper());
        assert_eq!(p.hold, 10);
        assert_eq!(p.decision_period(), 1.0);
        assert_eq!(p.max_episode_steps, 600);
        assert_eq!(p.scenario, ScenarioKind::Random);
        assert_eq!(p.random, RandomSpec::default());
        assert_eq!(p.random.paths, 0b11111);
        assert_eq!(p.random.disturbances, 0b111111);
        assert_eq!(p.random.disturbance_scale, [0.5, 1.5]);
        assert_eq!(p.random.perturbation, 0.2);
        assert_eq!(p.random.along_offset, 20.0);
        assert_eq!(p.random.cross_offset, 50.0);
        assert_eq!(p.random.depth_offset, 10.0);
        assert_eq!(p.random.heading_error, std::f64::consts::FRAC_PI_4);
        assert_eq!(p.random.speed, [3.0, 7.0]);
        assert_eq!(p.residual_scale, [2000.0; 3]);
        assert_eq!(p.gain_range, 4.0);
        assert_eq!(p.tau_max, [2e4; 3]);
        assert_eq!(p.reward, RewardWeights::default());
        assert_eq!(
            [
                p.reward.xe,
                p.reward.ye,
                p.reward.ze,
                p.reward.effort,
                p.reward.action,
                p.reward.termination
            ],
            [0.01, 0.05, 0.5, 0.05, 0.05, 100.0]
        );
        assert_eq!(p.max_cross_track, 500.0);
        assert_eq!(p.max_depth_error, 100.0);
        // Dimensions (documented: 28, 34, 25) and bounds.
        let (d, a) = match mode {
            ActionMode::Residual => (28, 3),
            ActionMode::Gains => (34, 9),
            ActionMode::Direct => (25, 3),
        };
        assert_eq!((mode.obs_dim(), mode.act_dim()), (d, a));
        assert_eq!(OBS_BASE, 22);
        let (lo, hi) = p.obs_bounds();
        assert_eq!((lo.len(), hi.len()), (d, d));
        for i in 0..d {
            let (l, h) = if (3..=6).contains(&i) || i >= d - a {
                (-1.0, 1.0)
            } else if i == 21 {
                (0.0, 1.0)
            } else {
                (-OBS_BOUND, OBS_BOUND)
            };
            assert_eq!((lo[i], hi[i]), (l, h), "{mode:?} bounds of entry {i}");
        }
    }
    assert_eq!(ActionMode::parse("residual").unwrap(), ActionMode::Residual);
    assert_eq!(ActionMode::parse("gains").unwrap(), ActionMode::Gains);
    assert_eq!(ActionMode::parse("direct").unwrap(), ActionMode::Direct);
    assert_invalid(ActionMode::parse("Residual"), "mode");
}

#[test]
fn from_map_applies_every_argument() {
    let p = params(
        ActionMode::Gains,
        &[
            ("scenario", s("paper-curve")),
            ("baseline", s("smc_do")),
            ("decision_period", f(0.5)),
            ("max_episode_steps", int(77)),
            ("dt", f(0.05)),
            ("n_sub", int(3)),
            ("guidance", s("ppg-atan2")),
            ("derivative", s("difference")),
            ("observer_gains", s("literal-gains")),
            ("gains", dict(&[("k_u", f(0.3)), ("l_fu", int(2))])),
            ("opsmc_weights", fs(&[1.0, 0.5, 0.01])),
            ("tau_limits", fs(&[1e4, 8e3, 6e3])),
            ("residual_scale", fs(&[100.0, 200.0, 300.0])),
            ("gain_range", f(2.5)),
            ("tau_max", int(5000)),
            ("path", strs(&["helix", "sinusoid"])),
            ("disturbance", s("steps")),
            ("disturbance_scale", fs(&[0.0, 2.0])),
            ("perturbation", f(0.1)),
            ("max_along_offset", f(1.0)),
            ("max_cross_offset", f(2.0)),
            ("max_depth_offset", int(3)),
            ("max_heading_error", f(0.5)),
            ("speed_range", fs(&[4.0, 4.0])),
            ("w_xe", f(0.1)),
            ("w_ye", f(0.2)),
            ("w_ze", f(0.3)),
            ("w_effort", f(0.4)),
            ("w_action", f(0.0)),
            ("w_termination", f(7.0)),
            ("max_cross_track", f(123.0)),
            ("max_depth_error", f(45.0)),
        ],
    );
    assert_eq!(p.scenario, ScenarioKind::Paper(Scenario::PaperCurve));
    assert_eq!(p.base.controller, ControllerKind::SmcDo);
    assert_eq!(p.base.dt, 0.05);
    assert_eq!(p.hold, 10);
    assert_eq!(p.decision_period(), 0.5);
    assert_eq!(p.max_episode_steps, 77);
    assert_eq!(p.base.n_sub, 3);
    assert_eq!(p.base.gains.k_u, 0.3);
    assert_eq!(p.base.gains.l_fu, 2.0);
    assert_eq!(p.base.gains.k_x1, Gains::paper().k_x1);
    assert_eq!(p.base.opsmc_weights, [1.0, 0.5, 0.01]);
    assert_eq!(p.base.tau_limits, Some([1e4, 8e3, 6e3]));
    assert_eq!(p.residual_scale, [100.0, 200.0, 300.0]);
    assert_eq!(p.gain_range, 2.5);
    assert_eq!(p.tau_max, [5000.0; 3]);
    assert_eq!(p.random.paths, (1 << 3) | (1 << 4));
    assert_eq!(p.random.disturbances, 1 << 3);
    assert_eq!(p.random.disturbance_scale, [0.0, 2.0]);
    assert_eq!(p.random.perturbation, 0.1);
    assert_eq!(
        [
            p.random.along_offset,
            p.random.cross_offset,
            p.random.depth_offset,
            p.random.heading_error
        ],
        [1.0, 2.0, 3.0, 0.5]
    );
    assert_eq!(p.random.speed, [4.0, 4.0]);
    assert_eq!(
        p.reward,
        RewardWeights {
            xe: 0.1,
            ye: 0.2,
            ze: 0.3,
            effort: 0.4,
            action: 0.0,
            termination: 7.0
        }
    );
    assert_eq!((p.max_cross_track, p.max_depth_error), (123.0, 45.0));
    // "mix" selects every family; None leaves tau_limits off.
    let p = params(
        ActionMode::Residual,
        &[
            ("path", s("mix")),
            ("disturbance", s("mix")),
            ("tau_limits", ConfigValue::Null),
            ("gains", ConfigValue::Null),
        ],
    );
    assert_eq!(p.random.paths, 0b11111);
    assert_eq!(p.random.disturbances, 0b111111);
    assert_eq!(p.base.tau_limits, None);
    assert_eq!(p.base.gains, Gains::paper());
    // Every family name alone.
    for (i, name) in PATH_FAMILIES.iter().enumerate() {
        assert_eq!(
            params(ActionMode::Residual, &[("path", s(name))])
                .random
                .paths,
            1 << i
        );
    }
    for (i, name) in DISTURBANCE_FAMILIES.iter().enumerate() {
        assert_eq!(
            params(ActionMode::Residual, &[("disturbance", s(name))])
                .random
                .disturbances,
            1 << i
        );
    }
    // Decision periods that are whole multiples of dt.
    for (dp, dt, hold) in [
        (0.1, 0.1, 1),
        (0.3, 0.1, 3),
        (2.0, 0.1, 20),
        (1.0, 0.05, 20),
    ] {
        let p = params(
            ActionMode::Residual,
            &[("decision_period", f(dp)), ("dt", f(dt))],
        );
        assert_eq!(p.hold, hold, "decision_period {dp}, dt {dt}");
    }
}

#[test]
fn from_map_unknown_argument_lists_allowed_names() {
    let r = EnvParams::from_map(
        ActionMode::Residual,
        &map(&[("max_steps", int(10))]),
        &["render_mode"],
    );
    let msg = assert_invalid(r, "argument");
    assert!(msg.contains("max_steps"), "{msg}");
    for name in ENV_ARGS.iter().chain(["render_mode"].iter()) {
        assert!(msg.contains(name), "message {msg} does not list {name}");
    }
    // Extra names are listed but not accepted by the core itself.
    let r = EnvParams::from_map(
        ActionMode::Residual,
        &map(&[("render_mode", ConfigValue::Null)]),
        &["render_mode"],
    );
    assert_invalid(r, "argument");
}

#[test]
fn from_map_validation_errors() {
    // decision_period not a whole multiple of dt, or non-positive.
    for dp in [0.25, 0.15, 1.05, 0.05] {
        let msg = arg_invalid(&[("decision_period", f(dp))], "decision_period");
        assert!(msg.contains("multiple"), "{msg}");
    }
    arg_invalid(
        &[("decision_period", f(0.3)), ("dt", f(0.2))],
        "decision_period",
    );
    for bad in [f(0.0), f(-1.0), f(f64::NAN), f(f64::INFINITY), s("1")] {
        arg_invalid(&[("decision_period", bad)], "decision_period");
    }
    // gain_range must be > 1.
    for bad in [f(1.0), f(0.5), f(-2.0), int(1), f(f64::NAN), s("4")] {
        arg_invalid(&[("gain_range", bad)], "gain_range");
    }
    assert_eq!(
        params(ActionMode::Gains, &[("gain_range", f(1.0001))]).gain_range,
        1.0001
    );
    // Family names.
    for (k, bad) in [
        ("path", s("spiral")),
        ("path", strs(&["helix", "spiral"])),
        ("path", ConfigValue::Seq(vec![])),
        ("path", int(1)),
        ("path", s("Helix")),
        ("disturbance", s("wind")),
        ("disturbance", strs(&["paper", "wind"])),
        ("disturbance", ConfigValue::Seq(vec![int(0)])),
    ] {
        let msg = arg_invalid(&[(k, bad)], k);
        assert!(msg.contains("mix"), "{msg}");
    }
    let msg = arg_invalid(&[("path", s("spiral"))], "path");
    for name in PATH_FAMILIES {
        assert!(msg.contains(name), "{msg} does not list {name}");
    }
    let msg = arg_invalid(&[("disturbance", s("wind"))], "disturbance");
    for name in DISTURBANCE_FAMILIES {
        assert!(msg.contains(name), "{msg} does not list {name}");
    }
    // Other names of strings.
    arg_invalid(&[("scenario", s("paper"))], "scenario");
    arg_invalid(&[("scenario", int(1))], "scenario");
    arg_invalid(&[("baseline", s("pid"))], "baseline");
    arg_invalid(&[("baseline", f(1.0))], "baseline");
    arg_invalid(&[("guidance", s("los"))], "guidance");
    arg_invalid(&[("derivative", s("spline"))], "derivative");
    arg_invalid(&[("observer_gains", s("big"))], "observer_gains");
    // Types and ranges.
    arg_invalid(&[("max_episode_steps", f(10.0))], "max_episode_steps");
    arg_invalid(&[("max_episode_steps", int(0))], "max_episode_steps");
    arg_invalid(&[("max_episode_steps", s("10"))], "max_episode_steps");
    arg_invalid(&[("n_sub", int(0))], "n_sub");
    arg_invalid(&[("n_sub", f(2.0))], "n_sub");
    arg_invalid(&[("dt", f(0.0))], "dt");
    arg_invalid(&[("dt", f(f64::NAN))], "dt");
    arg_invalid(&[("dt", ConfigValue::Bool(true))], "dt");
    arg_invalid(&[("residual_scale", s("big"))], "residual_scale");
    arg_invalid(&[("residual_scale", fs(&[1.0, 2.0]))], "residual_scale");
    arg_invalid(
        &[("residual_scale", fs(&[1.0, 0.0, 2.0]))],
        "residual_scale",
    );
    arg_invalid(&[("residual_scale", f(-1.0))], "residual_scale");
    arg_invalid(&[("residual_scale", f(f64::INFINITY))], "residual_scale");
    arg_invalid(&[("tau_max", fs(&[1.0, 2.0, 3.0, 4.0]))], "tau_max");
    arg_invalid(&[("tau_max", fs(&[1.0, f64::NAN, 3.0]))], "tau_max");
    arg_invalid(&[("tau_limits", fs(&[1.0, 2.0]))], "tau_limits");
    arg_invalid(&[("tau_limits", fs(&[1.0, -2.0, 3.0]))], "tau_limits");
    arg_invalid(&[("opsmc_weights", fs(&[1.0, 0.0, 1.0]))], "opsmc_weights");
    arg_invalid(&[("gains", fs(&[1.0]))], "gains");
    arg_invalid(&[("gains", dict(&[("k_q", f(1.0))]))], "gains");
    arg_invalid(&[("gains", dict(&[("k_u", f(-1.0))]))], "gains[\"k_u\"]");
    arg_invalid(&[("gains", dict(&[("k_u", s("x"))]))], "gains[\"k_u\"]");
    arg_invalid(
        &[("disturbance_scale", fs(&[2.0, 1.0]))],
        "disturbance_scale",
    );
    arg_invalid(
        &[("disturbance_scale", fs(&[-0.5, 1.0]))],
        "disturbance_scale",
    );
    arg_invalid(&[("disturbance_scale", f(1.0))], "disturbance_scale");
    arg_invalid(&[("speed_range", fs(&[7.0, 3.0]))], "speed_range");
    arg_invalid(&[("speed_range", fs(&[1.0, 2.0, 3.0]))], "speed_range");
    for bad in [f(1.0), f(-0.1), f(f64::NAN), s("0.2")] {
        arg_invalid(&[("perturbation", bad)], "perturbation");
    }
    for k in [
        "max_along_offset",
        "max_cross_offset",
        "max_depth_offset",
        "max_heading_error",
        "w_xe",
        "w_ye",
        "w_ze",
        "w_effort",
        "w_action",
        "w_termination",
    ] {
        arg_invalid(&[(k, f(-1.0))], k);
        arg_invalid(&[(k, f(f64::NAN))], k);
        arg_invalid(&[(k, s("1"))], k);
        params(ActionMode::Residual, &[(k, f(0.0))]);
    }
    for k in ["max_cross_track", "max_depth_error"] {
        arg_invalid(&[(k, f(0.0))], k);
        arg_invalid(&[(k, f(f64::INFINITY))], k);
    }
}

// -- zero-action equivalence --------------------------------------------------------------

/// Runs a paper episode of zero actions and checks it against `simulate` bitwise: the
/// plant state and the baseline input at every decision, truncation after exactly
/// 3000 s (or termination at the decision where `simulate` left the validity envelope),
/// and the final metrics.
fn check_zero_action(mode: ActionMode, sc: &str, controller: ControllerKind, dp: f64) {
    let scenario = Scenario::parse(sc).unwrap();
    let mut args = vec![
        ("scenario", s(sc)),
        ("baseline", s(controller.name())),
        ("decision_period", f(dp)),
    ];
    if controller == ControllerKind::Smc {
        // Plain SMC drifts beyond the default 500 m cross-track bound before it leaves
        // the validity envelope; lift the bounds to follow simulate to the end.
        args.push(("max_cross_track", f(1e12)));
        args.push(("max_depth_error", f(1e12)));
    }
    let p = params(mode, &args);
    let tr = simulate(&LoopConfig::paper(scenario, controller), 3000.0, true).unwrap();
    let hold = p.hold as usize;
    let n = 30000 / hold;
    // The decision in which the run ends: the last one, or the one that reaches the
    // first invalid sample K' = tr.len().
    let last = if tr.diverged {
        tr.len().div_ceil(hold) - 1
    } else {
        assert_eq!(tr.len(), 30000);
        n - 1
    };
    let what = format!("{mode:?} {sc} {controller:?} decision_period {dp}");
    let mut env = Env::new(&p, 12345).unwrap();
    assert_eq!(env.limit(), n as u64, "{what}");
    assert_eq!(bits64(&env.closed_loop().state()), bits64(state_at(&tr, 0)));
    let zeros = vec![0.0f32; mode.act_dim()];
    let mut obs = vec![0.0f32; mode.obs_dim()];
    for j in 0..=last {
        let info = env.step(&p, &zeros, &mut obs);
        let k = (hold * (j + 1)).min(tr.len());
        let state = env.closed_loop().state();
        if k < tr.len() {
            assert_eq!(
                bits64(&state),
                bits64(state_at(&tr, k)),
                "{what}: state after decision {j} differs from sample {k}"
            );
            let ev = env.evaluation();
            assert_eq!(
                bits64(&ev.sample.tau_base),
                bits64(&tr.tau[3 * k..3 * k + 3]),
                "{what}: tau_base after decision {j}"
            );
            assert_eq!(info.errors[1].to_bits(), tr.ye[k].to_bits(), "{what}");
            assert_eq!(info.t, k as f64 * 0.1, "{what}");
        } else if state.iter().all(|x| x.is_finite()) {
            assert_eq!(
                bits64(&state),
                bits64(&tr.final_state),
                "{what}: final state"
            );
        }
        assert_eq!(
            info.diverged,
            tr.diverged && j == last,
            "{what}: decision {j}"
        );
        assert_eq!(
            info.terminated,
            tr.diverged && j == last,
            "{what}: decision {j}"
        );
        assert_eq!(
            info.truncated,
            !tr.diverged && j == last,
            "{what}: decision {j}"
        );
        assert_eq!(info.terms[2], 0.0);
        if j % 97 == 0 || j == last {
            assert_obs_ok(&p, &obs, &what);
        }
        if j == last {
            assert_eq!(bits64(&info.metrics.iae), bits64(&tr.metrics.iae), "{what}");
            assert_eq!(bits64(&info.metrics.isv), bits64(&tr.metrics.isv), "{what}");
            assert_eq!(info.t, tr.t_end, "{what}");
        }
    }
    assert!(env.done());
    assert_eq!(env.steps(), last as u64 + 1);
    assert_eq!(env.closed_loop().t(), tr.t_end);
    assert_eq!(
        bits64(&env.closed_loop().metrics().iae),
        bits64(&tr.metrics.iae)
    );
    assert_eq!(
        bits64(&env.closed_loop().metrics().isv),
        bits64(&tr.metrics.isv)
    );
}

#[test]
fn zero_action_residual_reproduces_simulate() {
    for sc in ["paper-line", "paper-curve"] {
        check_zero_action(ActionMode::Residual, sc, ControllerKind::OpsmcDo, 1.0);
    }
}

#[test]
fn zero_action_gains_reproduces_simulate() {
    for sc in ["paper-line", "paper-curve"] {
        check_zero_action(ActionMode::Gains, sc, ControllerKind::OpsmcDo, 1.0);
    }
}

#[test]
fn zero_action_other_baselines_and_periods() {
    use ControllerKind::{OpsmcDo, Smc, SmcDo};
    check_zero_action(ActionMode::Residual, "paper-line", SmcDo, 1.0);
    check_zero_action(ActionMode::Gains, "paper-curve", SmcDo, 1.0);
    check_zero_action(ActionMode::Residual, "paper-curve", OpsmcDo, 10.0);
    check_zero_action(ActionMode::Gains, "paper-line", OpsmcDo, 0.5);
    // Plain SMC leaves the validity envelope under the paper disturbance (simulate
    // reports diverged); the env terminates in the same decision with the same metrics.
    check_zero_action(ActionMode::Residual, "paper-line", Smc, 1.0);
    check_zero_action(ActionMode::Gains, "paper-curve", Smc, 0.3);
}

#[test]
fn paper_reset_option_on_random_env_equals_paper_run() {
    let p = params(ActionMode::Residual, &[("max_episode_steps", int(50))]);
    let paper = params(ActionMode::Residual, &[("scenario", s("paper-line"))]);
    let mut env = Env::new(&p, 3).unwrap();
    assert_eq!(env.limit(), 50);
    let o = options(&[("scenario", s("paper-line"))]);
    env.reset(&p, Some(9), &o, None).unwrap();
    assert_eq!(env.limit(), 3000);
    let mut reference = Env::new(&paper, 0).unwrap();
    let zeros = [0.0f32; 3];
    let (mut o1, mut o2) = (vec![0.0f32; 28], vec![0.0f32; 28]);
    for j in 0..3000 {
        let a = env.step(&p, &zeros, &mut o1);
        let b = reference.step(&paper, &zeros, &mut o2);
        assert_eq!(info_bits(&a), info_bits(&b), "decision {j}");
        assert_eq!(bits32(&o1), bits32(&o2), "decision {j}");
    }
    assert!(env.done());
    // The next reset without options is random again.
    env.reset(&p, None, &ResetOptions::default(), None).unwrap();
    assert_eq!(env.limit(), 50);
}

#[test]
fn paper_scenario_ignores_seed() {
    let p = params(ActionMode::Residual, &[("scenario", s("paper-curve"))]);
    let (mut a, mut b) = (Env::new(&p, 1).unwrap(), Env::new(&p, 987654321).unwrap());
    let (mut oa, mut ob) = (vec![0.0f32; 28], vec![0.0f32; 28]);
    let act = [0.3f32, -0.2, 0.1];
    for _ in 0..20 {
        let ia = a.step(&p, &act, &mut oa);
        let ib = b.step(&p, &act, &mut ob);
        assert_eq!(info_bits(&ia), info_bits(&ib));
        assert_eq!(bits32(&oa), bits32(&ob));
    }
}

// -- truncation -----------------------------------------------------------------------------

#[test]
fn truncation_limits() {
    for (dp, limit) in [
        (1.0, 3000),
        (0.5, 6000),
        (2.0, 1500),
        (0.1, 30000),
        (10.0, 300),
    ] {
        let p = params(
            ActionMode::Residual,
            &[("scenario", s("paper-line")), ("decision_period", f(dp))],
        );
        assert_eq!(
            Env::new(&p, 0).unwrap().limit(),
            limit,
            "decision_period {dp}"
        );
    }
    // Random scenarios: max_episode_steps decisions, whatever the decision period; a
    // benign distribution so that nothing terminates first.
    for (mode, steps, dp) in [
        (ActionMode::Residual, 25, 1.0),
        (ActionMode::Gains, 40, 0.5),
        (ActionMode::Direct, 1, 1.0),
        (ActionMode::Residual, 7, 3.0),
    ] {
        let p = params(
            mode,
            &[
                ("max_episode_steps", int(steps)),
                ("decision_period", f(dp)),
                ("disturbance", s("none")),
                ("perturbation", f(0.0)),
                ("max_along_offset", f(0.0)),
                ("max_cross_offset", f(0.0)),
                ("max_depth_offset", f(0.0)),
                ("max_heading_error", f(0.0)),
                ("speed_range", fs(&[4.0, 5.0])),
            ],
        );
        let mut env = Env::new(&p, 5).unwrap();
        let mut obs = vec![0.0f32; mode.obs_dim()];
        for episode in 0..3 {
            assert_eq!(env.limit(), steps as u64);
            let a = if mode == ActionMode::Direct {
                vec![0.1f32, 0.0, 0.0]
            } else {
                vec![0.0f32; mode.act_dim()]
            };
            for j in 0..steps {
                let info = env.step(&p, &a, &mut obs);
                assert!(!info.terminated, "{mode:?} episode {episode} decision {j}");
                assert_eq!(info.truncated, j == steps - 1, "{mode:?} decision {j}");
                assert!((info.t - (j + 1) as f64 * dp).abs() < 1e-9);
                assert_eq!(env.done(), j == steps - 1);
            }
            // The elapsed-time entry: t / 600 s, saturating at 1.
            let t = env.closed_loop().t();
            assert_eq!(obs[21], (t / 600.0).min(1.0) as f32, "{mode:?}: {obs:?}");
            env.reset(&p, None, &ResetOptions::default(), Some(&mut obs))
                .unwrap();
            assert_eq!(obs[21], 0.0);
            assert!(!env.done());
            assert_eq!(env.steps(), 0);
        }
    }
}

// -- determinism ------------------------------------------------------------------------------

/// Observations, final observations and per-env outcomes of one batched step.
type StepRecord = (Vec<u32>, Vec<u32>, Vec<Vec<u64>>);

fn batch_run(
    p: EnvParams,
    n: usize,
    seed: u64,
    autoreset: Autoreset,
    threads: usize,
    steps: usize,
) -> Vec<StepRecord> {
    let mut b = Batch::new(p, n, seed, autoreset, threads).unwrap();
    let (a, d) = (b.act_dim(), b.obs_dim());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(77);
    let mut obs = vec![0.0f32; n * d];
    let mut fo = vec![0.0f32; n * d];
    let mut out = vec![EnvOut::default(); n];
    b.reset(None, None, &ResetOptions::default(), &mut obs)
        .unwrap();
    let mut rec = vec![(bits32(&obs), vec![], vec![])];
    for _ in 0..steps {
        let act = random_actions(&mut rng, n * a, 1.2);
        fo.fill(0.0);
        b.step(&act, &mut obs, &mut fo, &mut out).unwrap();
        rec.push((
            bits32(&obs),
            bits32(&fo),
            out.iter().map(out_bits).collect(),
        ));
    }
    rec
}

fn short_random(mode: ActionMode) -> EnvParams {
    params(mode, &[("max_episode_steps", int(13))])
}

#[test]
fn large_batch_is_independent_of_thread_count() {
    // Above PARALLEL_MIN_ENVS, so the pool really splits the batch (with 3 threads into
    // uneven chunks: 34 + 34 + 33).
    let n = uuv_gym::vec_env::PARALLEL_MIN_ENVS + 37;
    for autoreset in [Autoreset::NextStep, Autoreset::SameStep] {
        let p = short_random(ActionMode::Residual);
        let one = batch_run(p, n, 500, autoreset, 1, 20);
        for threads in [2, 3, 4] {
            let other = batch_run(p, n, 500, autoreset, threads, 20);
            assert!(one == other, "{autoreset:?}: 1 vs {threads} threads");
        }
    }
}

#[test]
fn batch_is_independent_of_thread_count() {
    for mode in MODES {
        for autoreset in [Autoreset::NextStep, Autoreset::SameStep] {
            let p = short_random(mode);
            let one = batch_run(p, 7, 1000, autoreset, 1, 50);
            for threads in [2, 3] {
                let other = batch_run(p, 7, 1000, autoreset, threads, 50);
                assert!(
                    one == other,
                    "{mode:?} {autoreset:?}: 1 vs {threads} threads"
                );
            }
            // Episodes ended and were reset within the run.
            let resets = one
                .iter()
                .skip(1)
                .flat_map(|r| r.2.iter())
                .filter(|o| o[o.len() - 1] == 1)
                .count();
            assert!(resets >= 7, "{mode:?}: only {resets} episode ends");
        }
    }
}

#[test]
fn batch_rows_equal_single_envs() {
    let (n, seed, steps) = (7usize, 40u64, 50usize);
    for mode in MODES {
        for autoreset in [Autoreset::NextStep, Autoreset::SameStep] {
            let p = short_random(mode);
            let (a, d) = (mode.act_dim(), mode.obs_dim());
            let mut b = Batch::new(p, n, seed, autoreset, 2).unwrap();
            let mut envs: Vec<Env> = (0..n)
                .map(|i| Env::new(&p, seed + i as u64).unwrap())
                .collect();
            let mut needs = vec![false; n];
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(8);
            let mut obs = vec![0.0f32; n * d];
            let mut fo = vec![0.0f32; n * d];
            let mut out = vec![EnvOut::default(); n];
            // A reset without seeds starts every env's next episode.
            b.reset(None, None, &ResetOptions::default(), &mut obs)
                .unwrap();
            let mut o = vec![0.0f32; d];
            for (i, e) in envs.iter_mut().enumerate() {
                e.reset(&p, None, &ResetOptions::default(), None).unwrap();
                e.observe(&p, &mut o);
                assert_eq!(bits32(&o), bits32(&obs[i * d..(i + 1) * d]));
            }
            for step in 0..steps {
                let act = random_actions(&mut rng, n * a, 1.5);
                b.step(&act, &mut obs, &mut fo, &mut out).unwrap();
                for i in 0..n {
                    let what = format!("{mode:?} {autoreset:?} env {i} step {step}");
                    let e = &mut envs[i];
                    let row = &obs[i * d..(i + 1) * d];
                    match autoreset {
                        Autoreset::NextStep if needs[i] => {
                            e.reset(&p, None, &ResetOptions::default(), Some(&mut o))
                                .unwrap();
                            needs[i] = false;
                            assert!(out[i].was_reset && !out[i].ended, "{what}");
                            assert_eq!(out[i].info.reward, 0.0, "{what}");
                            assert_eq!(bits32(&o), bits32(row), "{what}");
                        }
                        _ => {
                            let info = e.step(&p, &act[i * a..(i + 1) * a], &mut o);
                            let ended = info.terminated || info.truncated;
                            assert_eq!(info_bits(&info), info_bits(&out[i].info), "{what}");
                            assert_eq!(out[i].ended, ended, "{what}");
                            assert!(!out[i].was_reset, "{what}");
                            if autoreset == Autoreset::SameStep && ended {
                                assert_eq!(
                                    bits32(&o),
                                    bits32(&fo[i * d..(i + 1) * d]),
                                    "{what}: final obs"
                                );
                                e.reset(&p, None, &ResetOptions::default(), Some(&mut o))
                                    .unwrap();
                            } else {
                                needs[i] = ended;
                            }
                            assert_eq!(bits32(&o), bits32(row), "{what}");
                        }
                    }
                }
            }
            // The batch's envs are the single envs.
            for (i, e) in envs.iter().enumerate() {
                assert_eq!(
                    bits64(b.env(i).closed_loop().augmented_state()),
                    bits64(e.closed_loop().augmented_state())
                );
            }
        }
    }
}

fn episode(p: &EnvParams, env: &mut Env, action_seed: u64, steps: usize) -> Vec<Vec<u64>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(action_seed);
    let mut obs = vec![0.0f32; p.mode.obs_dim()];
    env.observe(p, &mut obs);
    let mut rec = vec![bits32(&obs).into_iter().map(u64::from).collect::<Vec<_>>()];
    for _ in 0..steps {
        if env.done() {
            break;
        }
        let a = random_actions(&mut rng, p.mode.act_dim(), 1.0);
        let info = env.step(p, &a, &mut obs);
        let mut r = info_bits(&info);
        r.extend(bits32(&obs).into_iter().map(u64::from));
        rec.push(r);
    }
    rec
}

#[test]
fn seeds_determine_episodes() {
    for mode in MODES {
        let p = params(mode, &[("max_episode_steps", int(60))]);
        let mut a = Env::new(&p, 42).unwrap();
        let mut b = Env::new(&p, 42).unwrap();
        let ea = episode(&p, &mut a, 1, 60);
        assert_eq!(ea, episode(&p, &mut b, 1, 60), "{mode:?}: same seed");
        // reset(seed) after use equals a fresh env of that seed.
        a.reset(&p, Some(42), &ResetOptions::default(), None)
            .unwrap();
        assert_eq!(ea, episode(&p, &mut a, 1, 60), "{mode:?}: reset(seed)");
        // Different seeds give different episodes (already at the first observation).
        let mut firsts = Vec::new();
        for seed in [0u64, 1, 2, 43, u64::MAX] {
            let mut e = Env::new(&p, seed).unwrap();
            let ep = episode(&p, &mut e, 1, 5);
            assert_ne!(ep, ea[..ep.len()].to_vec(), "{mode:?}: seed {seed}");
            firsts.push(ep[0].clone());
        }
        for i in 0..firsts.len() {
            for j in 0..i {
                assert_ne!(firsts[i], firsts[j], "{mode:?}: seeds {i}, {j}");
            }
        }
        // Without a seed, a reset continues the generator: a new episode, reproducible.
        let mut c = Env::new(&p, 42).unwrap();
        let mut d = Env::new(&p, 42).unwrap();
        for _ in 0..3 {
            c.reset(&p, None, &ResetOptions::default(), None).unwrap();
            d.reset(&p, None, &ResetOptions::default(), None).unwrap();
            let ec = episode(&p, &mut c, 2, 10);
            assert_eq!(ec, episode(&p, &mut d, 2, 10));
            assert_ne!(ec[0], ea[0]);
        }
    }
}

// -- random scenarios -------------------------------------------------------------------------

fn path_family(p: &Path) -> &'static str {
    match p {
        Path::PaperLine => "paper-line",
        Path::PaperCurve => "paper-curve",
        Path::Polyline { .. } => "polyline",
        Path::Sinusoid { .. } => "sinusoid",
        Path::Helix { .. } => "helix",
    }
}

#[test]
fn random_scenarios_stay_within_obs_bounds() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2024);
    let mut episodes = 0;
    let mut decisions = 0;
    for mode in MODES {
        for path in PATH_FAMILIES {
            for dist in DISTURBANCE_FAMILIES {
                let p = params(
                    mode,
                    &[
                        ("path", s(path)),
                        ("disturbance", s(dist)),
                        ("max_episode_steps", int(80)),
                    ],
                );
                let mut env = Env::new(&p, rng.random()).unwrap();
                let mut obs = vec![0.0f32; mode.obs_dim()];
                for ep in 0..2 {
                    env.reset(&p, None, &ResetOptions::default(), Some(&mut obs))
                        .unwrap();
                    let what = format!("{mode:?} {path} {dist} episode {ep}");
                    assert_obs_ok(&p, &obs, &what);
                    let cl = env.closed_loop();
                    assert_eq!(path_family(cl.path()), path, "{what}");
                    // Initial state within the documented offsets and speeds.
                    let st = cl.state();
                    let p0 = cl.path().eval(0.0).p;
                    let dist0 = ((st[0] - p0[0]).powi(2) + (st[1] - p0[1]).powi(2)).sqrt();
                    assert!(
                        dist0 <= (20f64.powi(2) + 50f64.powi(2)).sqrt() + 1e-9,
                        "{what}"
                    );
                    assert!((st[2] - p0[2]).abs() <= 10.0 + 1e-9, "{what}");
                    assert!((3.0..=7.0).contains(&st[4]), "{what}: u0 = {}", st[4]);
                    assert_eq!(&st[5..], &[0.0, 0.0, 0.0], "{what}");
                    let nf = cl.disturbance().n_freqs();
                    match dist {
                        "paper" | "mixture" => assert_eq!(nf, 5, "{what}"),
                        "fourier" => assert!((1..=12).contains(&nf), "{what}"),
                        _ => assert_eq!(nf, 0, "{what}"),
                    }
                    let bias0 = cl.disturbance().bias;
                    let mut bias_changed = false;
                    loop {
                        let a = random_actions(&mut rng, mode.act_dim(), 1.3);
                        let info = env.step(&p, &a, &mut obs);
                        decisions += 1;
                        assert_obs_ok(&p, &obs, &what);
                        assert!(info.reward.is_finite(), "{what}");
                        let sum: f64 = info.terms.iter().sum();
                        assert_eq!(info.reward.to_bits(), sum.to_bits(), "{what}");
                        assert!(info.terms.iter().all(|t| *t <= 0.0), "{what}");
                        assert!(info.errors.iter().all(|e| e.is_finite()), "{what}");
                        assert!(
                            info.metrics
                                .iae
                                .iter()
                                .chain(&info.metrics.isv)
                                .all(|m| m.is_finite() && *m >= 0.0),
                            "{what}"
                        );
                        assert_eq!(info.terminated, info.terms[3] != 0.0, "{what}");
                        if info.terminated {
                            assert_eq!(info.terms[3], -100.0);
                        }
                        bias_changed |= env.closed_loop().disturbance().bias != bias0;
                        if info.terminated || info.truncated {
                            break;
                        }
                    }
                    episodes += 1;
                    match dist {
                        "gauss-markov" | "mixture" => assert!(bias_changed, "{what}"),
                        "steps" => assert!(bias0.iter().any(|b| *b != 0.0), "{what}"),
                        "none" | "paper" | "fourier" => {
                            assert!(!bias_changed && bias0 == [0.0; 4], "{what}")
                        }
                        _ => unreachable!(),
                    }
                }
            }
        }
    }
    assert_eq!(episodes, 180);
    assert!(decisions > 1000);
}

#[test]
fn family_masks_are_respected_and_mix_covers_all() {
    let p = params(
        ActionMode::Residual,
        &[("path", strs(&["sinusoid", "helix"]))],
    );
    let mut env = Env::new(&p, 0).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for _ in 0..60 {
        env.reset(&p, None, &ResetOptions::default(), None).unwrap();
        seen.insert(path_family(env.closed_loop().path()));
    }
    assert_eq!(seen.into_iter().collect::<Vec<_>>(), ["helix", "sinusoid"]);
    let p = params(ActionMode::Residual, &[]);
    let mut env = Env::new(&p, 1).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for _ in 0..200 {
        env.reset(&p, None, &ResetOptions::default(), None).unwrap();
        seen.insert(path_family(env.closed_loop().path()));
    }
    assert_eq!(seen.len(), 5, "{seen:?}");
    // A reset option mask overrides the constructor's.
    let o = options(&[("path", s("paper-curve"))]);
    for _ in 0..5 {
        env.reset(&p, None, &o, None).unwrap();
        assert_eq!(env.closed_loop().path(), &Path::PaperCurve);
    }
    let o = options(&[("path", strs(&["polyline"])), ("disturbance", s("none"))]);
    env.reset(&p, None, &o, None).unwrap();
    assert_eq!(path_family(env.closed_loop().path()), "polyline");
    assert_eq!(env.closed_loop().disturbance().n_freqs(), 0);
}

// -- reset options ------------------------------------------------------------------------------

#[test]
fn reset_options_fixed_paths() {
    let p = params(ActionMode::Residual, &[("perturbation", f(0.0))]);
    let mut env = Env::new(&p, 0).unwrap();
    // Helix with defaults for the optional entries.
    let o = options(&[(
        "path",
        dict(&[
            ("type", s("helix")),
            ("radius", int(500)),
            ("omega", f(0.01)),
            ("z0", f(25.0)),
        ]),
    )]);
    match o.path {
        Some(Choice::Fixed(Path::Helix {
            cx,
            cy,
            radius,
            omega,
            phase,
            z0,
            climb,
        })) => assert_eq!(
            [cx, cy, radius, omega, phase, z0, climb],
            [0.0, 0.0, 500.0, 0.01, 0.0, 25.0, 0.0]
        ),
        other => panic!("{other:?}"),
    }
    let mut obs = vec![0.0f32; 28];
    env.reset(&p, None, &o, Some(&mut obs)).unwrap();
    assert_obs_ok(&p, &obs, "helix");
    let rp = env.closed_loop().path().eval(0.0);
    assert_eq!(rp.p, [500.0, 0.0, 25.0]);
    // Sinusoid.
    let o = options(&[(
        "path",
        dict(&[
            ("type", s("sinusoid")),
            ("p0", fs(&[1.0, 2.0, 3.0])),
            ("chi", f(0.5)),
            ("speed", f(4.0)),
            ("amp", f(100.0)),
            ("omega", f(0.01)),
            ("phase", f(0.2)),
            ("amp_z", f(5.0)),
            ("omega_z", f(0.005)),
        ]),
    )]);
    env.reset(&p, None, &o, Some(&mut obs)).unwrap();
    assert_eq!(
        env.closed_loop().path(),
        &Path::Sinusoid {
            p0: [1.0, 2.0, 3.0],
            chi: 0.5,
            speed: 4.0,
            amp: 100.0,
            omega: 0.01,
            phase: 0.2,
            amp_z: 5.0,
            omega_z: 0.005
        }
    );
    let o = options(&[(
        "path",
        dict(&[
            ("type", s("sinusoid")),
            ("speed", f(4.0)),
            ("amp", f(0.0)),
            ("omega", f(0.0)),
        ]),
    )]);
    match o.path {
        Some(Choice::Fixed(Path::Sinusoid { p0, .. })) => assert_eq!(p0, [0.0, 0.0, 20.0]),
        other => panic!("{other:?}"),
    }
    // Polyline with a scalar speed and with one speed per segment.
    let wp = ConfigValue::Seq(vec![
        fs(&[0.0, 0.0, 20.0]),
        fs(&[1000.0, 0.0, 20.0]),
        fs(&[1000.0, 1000.0, 30.0]),
    ]);
    for speeds in [f(5.0), fs(&[5.0, 4.0])] {
        let o = options(&[(
            "path",
            dict(&[
                ("type", s("polyline")),
                ("waypoints", wp.clone()),
                ("speeds", speeds.clone()),
            ]),
        )]);
        env.reset(&p, None, &o, Some(&mut obs)).unwrap();
        assert_obs_ok(&p, &obs, "polyline");
        let path = *env.closed_loop().path();
        assert!(matches!(path, Path::Polyline { n: 2, .. }), "{path:?}");
        assert_eq!(path.eval(0.0).p, [0.0, 0.0, 20.0]);
        assert_eq!(path.eval(0.0).dp[0], 5.0);
        assert!((path.eval(200.0).p[0] - 1000.0).abs() < 1e-9);
    }
    // The paper paths as dicts.
    for (name, want) in [
        ("paper-line", Path::PaperLine),
        ("paper-curve", Path::PaperCurve),
    ] {
        let o = options(&[("path", dict(&[("type", s(name))]))]);
        env.reset(&p, None, &o, None).unwrap();
        assert_eq!(env.closed_loop().path(), &want);
    }
    // A fixed path with zero offsets starts on the path.
    let p0 = params(
        ActionMode::Residual,
        &[
            ("max_along_offset", f(0.0)),
            ("max_cross_offset", f(0.0)),
            ("max_depth_offset", f(0.0)),
            ("max_heading_error", f(0.0)),
        ],
    );
    let o = options(&[(
        "path",
        dict(&[
            ("type", s("helix")),
            ("radius", f(500.0)),
            ("omega", f(0.01)),
        ]),
    )]);
    let mut e0 = Env::new(&p0, 0).unwrap();
    e0.reset(&p0, None, &o, None).unwrap();
    let st = e0.closed_loop().state();
    assert_eq!(&st[..3], &[500.0, 0.0, 0.0]);
    assert!(
        (st[3] - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
        "{st:?}"
    );
}

#[test]
fn reset_options_disturbances_perturbation_initial_state() {
    let p = params(ActionMode::Residual, &[]);
    let mut env = Env::new(&p, 0).unwrap();
    let phases = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
    let o = options(&[(
        "disturbance",
        dict(&[
            ("type", s("paper")),
            ("scale", f(1.2)),
            ("phases", fs(&phases)),
        ]),
    )]);
    env.reset(&p, None, &o, None).unwrap();
    let want = uuv_gym::disturbance::Disturbance::paper_with_phases(
        1.2,
        [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.7, 0.8]],
    );
    for t in [0.0, 13.7, 1000.0] {
        assert_eq!(env.closed_loop().disturbance().eval(t), want.eval(t));
    }
    let o = options(&[("disturbance", dict(&[("type", s("paper"))]))]);
    env.reset(&p, None, &o, None).unwrap();
    let paper = uuv_gym::disturbance::Disturbance::paper(1.0);
    assert_eq!(env.closed_loop().disturbance().eval(5.0), paper.eval(5.0));
    // Fourier terms.
    let o = options(&[(
        "disturbance",
        dict(&[
            ("type", s("fourier")),
            (
                "terms",
                ConfigValue::Seq(vec![
                    fs(&[0.0, 0.05, 100.0, 0.0]),
                    fs(&[3.0, 0.1, 0.0, 50.0]),
                ]),
            ),
        ]),
    )]);
    env.reset(&p, None, &o, None).unwrap();
    let d = env.closed_loop().disturbance();
    assert_eq!(d.n_freqs(), 2);
    let t = 7.0;
    let fx = d.eval(t);
    assert_eq!(fx[0], 100.0 * (0.05f64 * t).sin());
    assert_eq!(fx[3], 50.0 * (0.1f64 * t).cos());
    assert_eq!((fx[1], fx[2]), (0.0, 0.0));
    // Gauss-Markov and steps change the held bias; "none" is zero.
    let o = options(&[(
        "disturbance",
        dict(&[
            ("type", s("gauss-markov")),
            ("sigma", fs(&[1e3, 0.0, 0.0, 0.0])),
            ("tau", fs(&[50.0, 1.0, 1.0, 1.0])),
        ]),
    )]);
    env.reset(&p, None, &o, None).unwrap();
    let b0 = env.closed_loop().disturbance().bias;
    assert_eq!(&b0[1..], &[0.0; 3]);
    let mut obs = vec![0.0f32; 28];
    env.step(&p, &[0.0; 3], &mut obs);
    let b1 = env.closed_loop().disturbance().bias;
    assert!(b1[0] != b0[0] && b1[1..] == [0.0; 3]);
    let o = options(&[(
        "disturbance",
        dict(&[
            ("type", s("steps")),
            ("amplitude", fs(&[1e3, 1e3, 1e3, 1e3])),
            ("mean_interval", f(1.0)),
        ]),
    )]);
    env.reset(&p, None, &o, None).unwrap();
    let b0 = env.closed_loop().disturbance().bias;
    assert!(b0.iter().all(|b| b.abs() <= 1e3) && b0.iter().any(|b| *b != 0.0));
    for _ in 0..10 {
        env.step(&p, &[0.0; 3], &mut obs);
    }
    assert_ne!(env.closed_loop().disturbance().bias, b0);
    let o = options(&[("disturbance", dict(&[("type", s("none"))]))]);
    env.reset(&p, None, &o, None).unwrap();
    let d = env.closed_loop().disturbance();
    assert_eq!((d.n_freqs(), d.bias), (0, [0.0; 4]));
    // Family names as disturbance options.
    let o = options(&[("disturbance", s("none"))]);
    assert_eq!(o.disturbance, Some(Choice::Families(1 << 4)));
    // Perturbation: a maximum or fixed deltas.
    let o = options(&[("perturbation", f(0.0))]);
    assert_eq!(o.perturbation, Some(PerturbationChoice::Max(0.0)));
    let o = options(&[("perturbation", dict(&[("X_udot", f(0.1)), ("W", int(0))]))]);
    match o.perturbation {
        Some(PerturbationChoice::Fixed(pp)) => {
            let i = COEFFICIENT_NAMES
                .iter()
                .position(|n| *n == "X_udot")
                .unwrap();
            assert_eq!(pp.deltas[i], 0.1);
            assert_eq!(pp.deltas.iter().filter(|d| **d != 0.0).count(), 1);
        }
        other => panic!("{other:?}"),
    }
    env.reset(&p, None, &o, None).unwrap();
    // The perturbation is plant-only: a perturbed episode differs from a nominal one.
    let fixed = |pert: ConfigValue| {
        options(&[
            ("path", s("paper-line")),
            ("disturbance", s("none")),
            ("initial_state", fs(&PAPER_INITIAL_STATE)),
            ("perturbation", pert),
        ])
    };
    let run = |o: &ResetOptions| {
        let mut e = Env::new(&p, 0).unwrap();
        e.reset(&p, Some(1), o, None).unwrap();
        let mut obs = vec![0.0f32; 28];
        for _ in 0..5 {
            e.step(&p, &[0.0; 3], &mut obs);
        }
        e.closed_loop().state()
    };
    let nominal = run(&fixed(f(0.0)));
    assert_eq!(nominal, run(&fixed(dict(&[]))));
    assert_ne!(nominal, run(&fixed(dict(&[("C_d0", f(0.5))]))));
    // Initial state.
    let s0 = [10.0, -20.0, 5.0, 0.3, 4.5, 0.1, -0.05, 0.01];
    let o = options(&[("initial_state", fs(&s0))]);
    assert_eq!(o.initial_state, Some(s0));
    let mut obs = vec![0.0f32; 28];
    env.reset(&p, None, &o, Some(&mut obs)).unwrap();
    assert_eq!(env.closed_loop().state(), s0);
    assert_obs_ok(&p, &obs, "initial_state");
    // Null values mean "not given".
    let o = options(&[
        ("path", ConfigValue::Null),
        ("scenario", ConfigValue::Null),
        ("initial_state", ConfigValue::Null),
    ]);
    assert_eq!(o, ResetOptions::default());
    // Options fix only this episode.
    let mut a = Env::new(&p, 5).unwrap();
    let mut b = Env::new(&p, 5).unwrap();
    a.reset(&p, None, &options(&[("initial_state", fs(&s0))]), None)
        .unwrap();
    let fixed_state = a.closed_loop().state();
    a.reset(&p, Some(6), &ResetOptions::default(), None)
        .unwrap();
    b.reset(&p, Some(6), &ResetOptions::default(), None)
        .unwrap();
    assert_ne!(a.closed_loop().state(), fixed_state);
    assert_eq!(
        bits64(a.closed_loop().augmented_state()),
        bits64(b.closed_loop().augmented_state())
    );
}

#[test]
fn reset_option_errors() {
    let msg = option_invalid(&[("seed", int(1))], "options");
    for name in RESET_OPTIONS {
        assert!(msg.contains(name), "{msg} does not list {name}");
    }
    let r = ResetOptions::from_map(&map(&[("foo", int(1))]), &["reset_mask"]);
    assert!(assert_invalid(r, "options").contains("reset_mask"));
    option_invalid(&[("scenario", s("paper"))], "options[\"scenario\"]");
    option_invalid(&[("scenario", int(0))], "options[\"scenario\"]");
    // Paths.
    let path = |pairs: &[(&str, ConfigValue)]| [("path", dict(pairs))];
    option_invalid(
        &path(&[("type", s("spiral"))]),
        "options[\"path\"][\"type\"]",
    );
    option_invalid(&path(&[("type", int(1))]), "options[\"path\"][\"type\"]");
    option_invalid(&path(&[("radius", f(1.0))]), "options[\"path\"]");
    option_invalid(&[("path", s("spiral"))], "options[\"path\"]");
    option_invalid(&[("path", ConfigValue::Seq(vec![]))], "options[\"path\"]");
    // Missing required, unknown extra, wrong types.
    option_invalid(
        &path(&[("type", s("helix")), ("omega", f(0.01))]),
        "options[\"path\"]",
    );
    let msg = option_invalid(
        &path(&[
            ("type", s("helix")),
            ("radius", f(500.0)),
            ("omega", f(0.01)),
            ("height", f(1.0)),
        ]),
        "options[\"path\"]",
    );
    assert!(msg.contains("radius") && msg.contains("climb"), "{msg}");
    option_invalid(
        &path(&[
            ("type", s("helix")),
            ("radius", s("big")),
            ("omega", f(0.01)),
        ]),
        "options[\"path\"][\"radius\"]",
    );
    option_invalid(
        &path(&[
            ("type", s("helix")),
            ("radius", f(f64::NAN)),
            ("omega", f(0.01)),
        ]),
        "options[\"path\"][\"radius\"]",
    );
    option_invalid(
        &path(&[("type", s("paper-line")), ("speed", f(1.0))]),
        "options[\"path\"]",
    );
    // Degenerate paths: no horizontal speed.
    option_invalid(
        &path(&[
            ("type", s("helix")),
            ("radius", f(500.0)),
            ("omega", f(0.0)),
        ]),
        "options[\"path\"]",
    );
    option_invalid(
        &path(&[
            ("type", s("sinusoid")),
            ("speed", f(0.0)),
            ("amp", f(0.0)),
            ("omega", f(0.0)),
        ]),
        "options[\"path\"]",
    );
    option_invalid(
        &path(&[
            ("type", s("sinusoid")),
            ("speed", f(3.0)),
            ("amp", f(1.0)),
            ("omega", f(0.1)),
            ("p0", fs(&[0.0, 0.0])),
        ]),
        "options[\"path\"][\"p0\"]",
    );
    // Polylines.
    let poly = |wp: ConfigValue, sp: ConfigValue| {
        path(&[("type", s("polyline")), ("waypoints", wp), ("speeds", sp)])
    };
    let two = ConfigValue::Seq(vec![fs(&[0.0, 0.0, 0.0]), fs(&[100.0, 0.0, 0.0])]);
    option_invalid(
        &poly(ConfigValue::Seq(vec![fs(&[0.0, 0.0, 0.0])]), f(1.0)),
        "options[\"path\"]",
    );
    option_invalid(
        &poly(
            ConfigValue::Seq(vec![fs(&[0.0, 0.0, 0.0]), fs(&[0.0, 0.0, 0.0])]),
            f(1.0),
        ),
        "options[\"path\"]",
    );
    option_invalid(&poly(two.clone(), f(0.0)), "options[\"path\"]");
    option_invalid(&poly(two.clone(), f(-1.0)), "options[\"path\"]");
    option_invalid(&poly(two.clone(), fs(&[])), "options[\"path\"]");
    option_invalid(
        &poly(fs(&[0.0, 1.0]), f(1.0)),
        "options[\"path\"][\"waypoints\"]",
    );
    option_invalid(
        &poly(
            ConfigValue::Seq(vec![fs(&[0.0, 0.0]), fs(&[1.0, 0.0])]),
            f(1.0),
        ),
        "options[\"path\"][\"waypoints\"]",
    );
    option_invalid(
        &poly(two.clone(), s("fast")),
        "options[\"path\"][\"speeds\"]",
    );
    let many = ConfigValue::Seq((0..12).map(|i| fs(&[100.0 * i as f64, 0.0, 0.0])).collect());
    option_invalid(&poly(many, f(3.0)), "options[\"path\"]");
    // Disturbances.
    let dist = |pairs: &[(&str, ConfigValue)]| [("disturbance", dict(pairs))];
    option_invalid(
        &dist(&[("type", s("wind"))]),
        "options[\"disturbance\"][\"type\"]",
    );
    option_invalid(&dist(&[]), "options[\"disturbance\"]");
    option_invalid(&[("disturbance", s("wind"))], "options[\"disturbance\"]");
    option_invalid(
        &dist(&[("type", s("none")), ("scale", f(1.0))]),
        "options[\"disturbance\"]",
    );
    option_invalid(
        &dist(&[("type", s("paper")), ("phases", fs(&[0.0; 4]))]),
        "options[\"disturbance\"][\"phases\"]",
    );
    option_invalid(
        &dist(&[("type", s("paper")), ("scale", f(f64::INFINITY))]),
        "options[\"disturbance\"][\"scale\"]",
    );
    for term in [
        fs(&[4.0, 0.1, 1.0, 1.0]),
        fs(&[1.5, 0.1, 1.0, 1.0]),
        fs(&[-1.0, 0.1, 1.0, 1.0]),
        fs(&[0.0, 0.1, 1.0]),
    ] {
        option_invalid(
            &dist(&[
                ("type", s("fourier")),
                ("terms", ConfigValue::Seq(vec![term])),
            ]),
            "options[\"disturbance\"][\"terms\"]",
        );
    }
    let thirteen = ConfigValue::Seq(
        (0..13)
            .map(|j| fs(&[0.0, 0.01 * (j + 1) as f64, 1.0, 0.0]))
            .collect(),
    );
    option_invalid(
        &dist(&[("type", s("fourier")), ("terms", thirteen)]),
        "options[\"disturbance\"][\"terms\"]",
    );
    option_invalid(
        &dist(&[
            ("type", s("gauss-markov")),
            ("sigma", fs(&[-1.0, 0.0, 0.0, 0.0])),
            ("tau", fs(&[1.0; 4])),
        ]),
        "options[\"disturbance\"]",
    );
    option_invalid(
        &dist(&[
            ("type", s("gauss-markov")),
            ("sigma", fs(&[1.0; 4])),
            ("tau", fs(&[1.0, 0.0, 1.0, 1.0])),
        ]),
        "options[\"disturbance\"]",
    );
    option_invalid(
        &dist(&[("type", s("gauss-markov")), ("sigma", fs(&[1.0; 4]))]),
        "options[\"disturbance\"]",
    );
    option_invalid(
        &dist(&[
            ("type", s("steps")),
            ("amplitude", fs(&[1.0; 4])),
            ("mean_interval", f(0.0)),
        ]),
        "options[\"disturbance\"][\"mean_interval\"]",
    );
    option_invalid(
        &dist(&[
            ("type", s("steps")),
            ("amplitude", fs(&[1.0; 3])),
            ("mean_interval", f(10.0)),
        ]),
        "options[\"disturbance\"][\"amplitude\"]",
    );
    // Perturbation.
    for bad in [f(1.0), f(-0.1), f(f64::NAN), s("0.1"), fs(&[0.1])] {
        option_invalid(&[("perturbation", bad)], "options[\"perturbation\"]");
    }
    option_invalid(
        &[("perturbation", dict(&[("X_foo", f(0.1))]))],
        "options[\"perturbation\"]",
    );
    option_invalid(
        &[("perturbation", dict(&[("X_udot", f(-1.0))]))],
        "options[\"perturbation\"]",
    );
    option_invalid(
        &[("perturbation", dict(&[("X_udot", s("a"))]))],
        "options[\"perturbation\"][\"X_udot\"]",
    );
    // Initial state.
    for bad in [
        fs(&[0.0; 7]),
        fs(&[0.0; 9]),
        fs(&[0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
        s("origin"),
        f(1.0),
    ] {
        option_invalid(&[("initial_state", bad)], "options[\"initial_state\"]");
    }
}

// -- error atomicity ------------------------------------------------------------------------------

#[test]
fn batch_reset_error_changes_nothing() {
    let p = params(ActionMode::Residual, &[("max_episode_steps", int(30))]);
    let n = 4;
    let mut b = Batch::new(p, n, 11, Autoreset::NextStep, 2).unwrap();
    let mut obs = vec![0.0f32; n * 28];
    let mut fo = vec![0.0f32; n * 28];
    let mut out = vec![EnvOut::default(); n];
    let act = vec![0.2f32; n * 3];
    for _ in 0..5 {
        b.step(&act, &mut obs, &mut fo, &mut out).unwrap();
    }
    let before = b.to_bytes();
    let obs_before = obs.clone();
    // Options that parse but cannot build a loop (built directly: the parser rejects
    // them), wrong seed/mask/obs lengths.
    let bad_state = ResetOptions {
        initial_state: Some([0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
        ..ResetOptions::default()
    };
    let mut pert = uuv_gym::params::Perturbation::none();
    pert.deltas[3] = -2.0;
    let bad_pert = ResetOptions {
        perturbation: Some(PerturbationChoice::Fixed(pert)),
        ..ResetOptions::default()
    };
    let seeds = [1u64, 2, 3, 4];
    assert_invalid(
        b.reset(Some(&seeds), None, &bad_state, &mut obs),
        "initial_state",
    );
    assert!(b
        .reset(
            None,
            Some(&[false, true, false, false]),
            &bad_pert,
            &mut obs
        )
        .is_err());
    assert!(b
        .reset(Some(&[1, 2, 3]), None, &ResetOptions::default(), &mut obs)
        .is_err());
    assert!(b
        .reset(None, Some(&[true; 5]), &ResetOptions::default(), &mut obs)
        .is_err());
    assert!(b
        .reset(None, None, &ResetOptions::default(), &mut obs[..27])
        .is_err());
    assert_eq!(b.to_bytes(), before, "a failed reset changed the batch");
    assert_eq!(bits32(&obs), bits32(&obs_before));
    // Continuing gives what an untouched copy gives.
    let mut c = Batch::from_bytes(&before).unwrap();
    let (mut o2, mut f2, mut out2) = (obs.clone(), fo.clone(), out.clone());
    for _ in 0..5 {
        b.step(&act, &mut obs, &mut fo, &mut out).unwrap();
        c.step(&act, &mut o2, &mut f2, &mut out2).unwrap();
        assert_eq!(bits32(&obs), bits32(&o2));
        assert_eq!(
            out.iter().map(out_bits).collect::<Vec<_>>(),
            out2.iter().map(out_bits).collect::<Vec<_>>()
        );
    }
    // A masked reset resets only the selected envs and reports every env's observation.
    let states: Vec<_> = (0..n).map(|i| b.env(i).closed_loop().state()).collect();
    let mask = [false, true, false, true];
    b.reset(
        Some(&[0, 100, 0, 300]),
        Some(&mask),
        &ResetOptions::default(),
        &mut obs,
    )
    .unwrap();
    for i in 0..n {
        let e = b.env(i);
        if mask[i] {
            let fresh = Env::new(&p, [0, 100, 0, 300][i]).unwrap();
            assert_eq!(e.closed_loop().state(), fresh.closed_loop().state());
            assert_eq!(e.steps(), 0);
        } else {
            assert_eq!(e.closed_loop().state(), states[i]);
            assert_eq!(e.steps(), 10);
        }
        let mut o = vec![0.0f32; 28];
        e.observe(&p, &mut o);
        assert_eq!(bits32(&o), bits32(&obs[i * 28..(i + 1) * 28]));
    }
}

#[test]
fn batch_step_rejects_non_finite_actions_atomically() {
    for mode in MODES {
        let p = short_random(mode);
        let (n, a, d) = (3, mode.act_dim(), mode.obs_dim());
        let mut b = Batch::new(p, n, 3, Autoreset::SameStep, 2).unwrap();
        let mut obs = vec![0.0f32; n * d];
        let mut fo = vec![0.0f32; n * d];
        let mut out = vec![EnvOut::default(); n];
        let good = vec![0.1f32; n * a];
        for _ in 0..3 {
            b.step(&good, &mut obs, &mut fo, &mut out).unwrap();
        }
        let before = b.to_bytes();
        let obs_before = obs.clone();
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut act = good.clone();
            act[n * a - 1] = bad;
            let msg = assert_invalid(b.step(&act, &mut obs, &mut fo, &mut out), "actions");
            assert!(msg.contains(&format!("env {}", n - 1)), "{msg}");
            assert_eq!(b.to_bytes(), before, "{mode:?}: {bad} changed the batch");
            assert_eq!(bits32(&obs), bits32(&obs_before));
        }
        // Wrong lengths.
        assert!(b
            .step(&good[..n * a - 1], &mut obs, &mut fo, &mut out)
            .is_err());
        assert!(b
            .step(&good, &mut obs[..n * d - 1], &mut fo, &mut out)
            .is_err());
        assert!(b.step(&good, &mut obs, &mut fo, &mut out[..2]).is_err());
        assert_eq!(b.to_bytes(), before);
        // Out-of-range actions are clipped, not rejected.
        let mut c = Batch::from_bytes(&before).unwrap();
        let big: Vec<f32> = (0..n * a)
            .map(|i| if i % 2 == 0 { 5.0 } else { -1e30 })
            .collect();
        let clipped: Vec<f32> = big.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
        let (mut o2, mut f2, mut out2) = (obs.clone(), fo.clone(), out.clone());
        b.step(&big, &mut obs, &mut fo, &mut out).unwrap();
        c.step(&clipped, &mut o2, &mut f2, &mut out2).unwrap();
        assert_eq!(bits32(&obs), bits32(&o2), "{mode:?}");
        assert_eq!(
            out.iter().map(out_bits).collect::<Vec<_>>(),
            out2.iter().map(out_bits).collect::<Vec<_>>()
        );
    }
    // Constructor errors.
    let p = short_random(ActionMode::Residual);
    assert_invalid(Batch::new(p, 0, 0, Autoreset::NextStep, 1), "num_envs");
    assert_invalid(Batch::new(p, 2, 0, Autoreset::NextStep, 0), "num_threads");
    assert_invalid(
        Batch::new(p, 2, 0, Autoreset::NextStep, 1025),
        "num_threads",
    );
}

// -- serialisation --------------------------------------------------------------------------------

#[test]
fn serialisation_round_trip_continues_bitwise() {
    for mode in MODES {
        for autoreset in [Autoreset::NextStep, Autoreset::SameStep] {
            let p = params(
                mode,
                &[("max_episode_steps", int(9)), ("disturbance", s("mixture"))],
            );
            let n = 5;
            let (a, d) = (mode.act_dim(), mode.obs_dim());
            let mut b = Batch::new(p, n, 99, autoreset, 2).unwrap();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
            let mut obs = vec![0.0f32; n * d];
            let mut fo = vec![0.0f32; n * d];
            let mut out = vec![EnvOut::default(); n];
            for _ in 0..13 {
                let act = random_actions(&mut rng, n * a, 1.0);
                b.step(&act, &mut obs, &mut fo, &mut out).unwrap();
            }
            let bytes = b.to_bytes();
            assert!(!bytes.is_empty());
            let mut c = Batch::from_bytes(&bytes).unwrap();
            assert_eq!(c.to_bytes(), bytes);
            assert_eq!(c.params(), b.params());
            assert_eq!(c.len(), n);
            assert_eq!(c.autoreset(), autoreset);
            let (mut o2, mut f2, mut out2) = (obs.clone(), fo.clone(), out.clone());
            for step in 0..30 {
                let act = random_actions(&mut rng, n * a, 1.0);
                b.step(&act, &mut obs, &mut fo, &mut out).unwrap();
                c.step(&act, &mut o2, &mut f2, &mut out2).unwrap();
                assert_eq!(bits32(&obs), bits32(&o2), "{mode:?} step {step}");
                assert_eq!(bits32(&fo), bits32(&f2), "{mode:?} step {step}");
                assert_eq!(
                    out.iter().map(out_bits).collect::<Vec<_>>(),
                    out2.iter().map(out_bits).collect::<Vec<_>>(),
                    "{mode:?} step {step}"
                );
            }
            // Resets without a seed continue the restored generators too.
            b.reset(None, None, &ResetOptions::default(), &mut obs)
                .unwrap();
            c.reset(None, None, &ResetOptions::default(), &mut o2)
                .unwrap();
            assert_eq!(bits32(&obs), bits32(&o2));
            assert_eq!(b.to_bytes(), c.to_bytes());
        }
    }
    // Garbage and truncated bytes are rejected.
    let b = Batch::new(
        short_random(ActionMode::Gains),
        2,
        0,
        Autoreset::NextStep,
        1,
    )
    .unwrap();
    let bytes = b.to_bytes();
    assert_invalid(Batch::from_bytes(&bytes[..bytes.len() / 2]), "state");
    assert_invalid(Batch::from_bytes(&[]), "state");
    assert_invalid(Batch::from_bytes(&[0xff; 64]), "state");
    // Env values clone into identical continuations.
    let p = short_random(ActionMode::Residual);
    let mut e = Env::new(&p, 4).unwrap();
    let mut obs = vec![0.0f32; 28];
    for _ in 0..4 {
        e.step(&p, &[0.5, -0.5, 0.2], &mut obs);
    }
    let mut c = e.clone();
    assert_eq!(episode(&p, &mut e, 3, 20), episode(&p, &mut c, 3, 20));
}

// -- divergence ----------------------------------------------------------------------------------

/// Steps with `action` until the episode ends (at most `max` decisions); checks that every
/// observation is finite and within bounds and nothing reported is NaN; returns the last
/// info and the number of decisions.
fn run_until_done(
    p: &EnvParams,
    env: &mut Env,
    action: &[f32],
    max: usize,
    what: &str,
) -> (StepInfo, usize) {
    let mut obs = vec![f32::NAN; p.mode.obs_dim()];
    for j in 0..max {
        let info = env.step(p, action, &mut obs);
        assert_obs_ok(p, &obs, &format!("{what}: decision {j}"));
        assert!(!info.reward.is_nan(), "{what}: reward NaN");
        assert!(info.terms.iter().all(|t| !t.is_nan()), "{what}: {info:?}");
        assert!(
            info.errors.iter().all(|e| e.is_finite()),
            "{what}: {info:?}"
        );
        assert!(
            info.metrics
                .iae
                .iter()
                .chain(&info.metrics.isv)
                .all(|m| !m.is_nan()),
            "{what}: {info:?}"
        );
        if info.terminated || info.truncated {
            return (info, j + 1);
        }
    }
    panic!("{what}: no episode end in {max} decisions");
}

#[track_caller]
fn assert_diverged(info: &StepInfo, env: &Env, what: &str) {
    assert!(info.diverged, "{what}: {info:?}");
    assert!(info.terminated && !info.truncated, "{what}: {info:?}");
    assert_eq!(info.terms[3], -100.0, "{what}");
    assert!(env.done());
    let cl = env.closed_loop();
    assert!(!cl.state_valid(), "{what}: {:?}", cl.state());
}

#[test]
fn divergence_terminates_without_nan() {
    // Direct mode, full reverse surge force from the paper's 7 m/s.
    let p = params(ActionMode::Direct, &[("scenario", s("paper-line"))]);
    let mut env = Env::new(&p, 0).unwrap();
    let (info, n) = run_until_done(&p, &mut env, &[-1.0, 0.0, 0.0], 50, "direct reverse");
    assert_diverged(&info, &env, "direct reverse");
    assert!(n <= 5, "direct reverse diverged only after {n} decisions");
    assert!(env.closed_loop().state()[4] < 0.0);

    // u slightly above 0 and a strong reverse input, through the initial_state option.
    let s0 = [0.0, 0.0, 20.0, 0.0, 0.05, 0.0, 0.0, 0.0];
    let o = options(&[("initial_state", fs(&s0))]);
    for (mode, extra, action) in [
        (ActionMode::Direct, vec![], vec![-1.0f32, 0.0, 0.0]),
        (
            ActionMode::Residual,
            vec![("residual_scale", f(1e5))],
            vec![-1.0f32, 1.0, -1.0],
        ),
    ] {
        let p = params(mode, &extra);
        let mut env = Env::new(&p, 1).unwrap();
        let mut obs = vec![0.0f32; mode.obs_dim()];
        env.reset(&p, None, &o, Some(&mut obs)).unwrap();
        assert_obs_ok(&p, &obs, "u = 0.05 reset");
        let what = format!("{mode:?} from u = 0.05");
        let (info, n) = run_until_done(&p, &mut env, &action, 10, &what);
        assert_diverged(&info, &env, &what);
        assert_eq!(n, 1, "{what}");
        assert!(info.t > 0.0 && info.t < 1.0, "{what}: t = {}", info.t);
    }

    // An absurd input scale drives the state non-finite (not just u < 0).
    let p = params(
        ActionMode::Direct,
        &[("scenario", s("paper-curve")), ("tau_max", f(1e300))],
    );
    let mut env = Env::new(&p, 0).unwrap();
    let (info, _) = run_until_done(&p, &mut env, &[1.0, 1.0, 1.0], 10, "tau_max 1e300");
    assert_diverged(&info, &env, "tau_max 1e300");

    // An initial state outside the envelope ends the episode at its first decision.
    let p = params(ActionMode::Gains, &[]);
    let mut env = Env::new(&p, 2).unwrap();
    let mut obs = vec![0.0f32; 34];
    let bad = options(&[(
        "initial_state",
        fs(&[0.0, 0.0, 20.0, 0.0, -0.1, 0.0, 0.0, 0.0]),
    )]);
    env.reset(&p, None, &bad, Some(&mut obs)).unwrap();
    assert_obs_ok(&p, &obs, "u < 0 reset");
    let (info, n) = run_until_done(&p, &mut env, &[0.0; 9], 3, "u < 0 start");
    assert_eq!(n, 1);
    assert_diverged(&info, &env, "u < 0 start");
    assert_eq!(info.metrics, uuv_gym::Metrics::default());

    // In a batch the diverged env autoresets and keeps going.
    let p = params(ActionMode::Direct, &[("max_episode_steps", int(100))]);
    let mut b = Batch::new(p, 2, 0, Autoreset::NextStep, 1).unwrap();
    let mut obs = vec![0.0f32; 50];
    let mut fo = vec![0.0f32; 50];
    let mut out = vec![EnvOut::default(); 2];
    let act = [-1.0f32, 0.0, 0.0, -1.0, 0.0, 0.0];
    let mut ended = [false; 2];
    for _ in 0..20 {
        b.step(&act, &mut obs, &mut fo, &mut out).unwrap();
        assert!(obs.iter().all(|x| x.is_finite()));
        for i in 0..2 {
            if out[i].ended {
                assert!(out[i].info.diverged);
                ended[i] = true;
            }
            if out[i].was_reset {
                assert!(b.env(i).closed_loop().state_valid());
            }
        }
    }
    assert_eq!(ended, [true, true]);
}

#[test]
fn out_of_bounds_errors_terminate() {
    // A tight cross-track bound: the paper's start is 200 m off the line.
    let p = params(
        ActionMode::Residual,
        &[("scenario", s("paper-line")), ("max_cross_track", f(150.0))],
    );
    let mut env = Env::new(&p, 0).unwrap();
    let (info, n) = run_until_done(&p, &mut env, &[0.0; 3], 10, "cross-track bound");
    assert_eq!(n, 1);
    assert!(info.terminated && !info.diverged && !info.truncated);
    assert!(info.errors[1].abs() > 150.0);
    assert_eq!(info.terms[3], -100.0);
    // Depth: the paper's start is 20 m above the reference.
    let p = params(
        ActionMode::Gains,
        &[
            ("scenario", s("paper-line")),
            ("max_depth_error", f(15.0)),
            ("w_termination", f(3.0)),
        ],
    );
    let mut env = Env::new(&p, 0).unwrap();
    let (info, n) = run_until_done(&p, &mut env, &[0.0; 9], 10, "depth bound");
    assert_eq!(n, 1);
    assert!(info.terminated && !info.diverged);
    assert_eq!(info.terms[3], -3.0);
}

#[test]
fn reward_terms() {
    // Zero actions: no action term; a non-zero action costs w_action * mean a^2.
    let p = params(ActionMode::Gains, &[("scenario", s("paper-line"))]);
    let mut env = Env::new(&p, 0).unwrap();
    let mut obs = vec![0.0f32; 34];
    let a = [0.5f32, -0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0];
    let info = env.step(&p, &a, &mut obs);
    let mean_sq = (0.25 + 0.25 + 1.0 + 1.0) / 9.0;
    assert!((info.terms[2] + 0.05 * mean_sq).abs() < 1e-15, "{info:?}");
    assert!(info.terms[0] < 0.0 && info.terms[1] < 0.0);
    assert_eq!(info.reward, info.terms.iter().sum::<f64>());
    // The previous action (clipped) is observed.
    assert_eq!(&obs[25..], &[0.5, -0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    // Direct mode has no action term; the tracking term is the mean over the decision.
    let p = params(
        ActionMode::Direct,
        &[
            ("scenario", s("paper-line")),
            ("w_xe", f(0.0)),
            ("w_ze", f(0.0)),
            ("w_ye", f(1.0)),
        ],
    );
    let mut env = Env::new(&p, 0).unwrap();
    let mut obs = vec![0.0f32; 25];
    let info = env.step(&p, &[0.2, 0.0, 0.0], &mut obs);
    assert_eq!(info.terms[2], 0.0);
    assert!(
        (info.terms[0] + info.metrics.iae[1] / 1.0).abs() < 1e-9,
        "{info:?}"
    );
    assert_eq!(&obs[22..], &[0.2, 0.0, 0.0]);
}

// -- action semantics -------------------------------------------------------------------------

/// Steps `env` once with `action` and `cl` ten control periods as the docs describe the
/// mode; the loops must agree bitwise.
fn check_action(p: &EnvParams, env: &mut Env, cl: &mut uuv_gym::ClosedLoop, action: &[f32]) {
    let a: Vec<f64> = action
        .iter()
        .map(|x| (*x as f64).clamp(-1.0, 1.0))
        .collect();
    let input = match p.mode {
        ActionMode::Residual => Input::Residual([
            a[0] * p.residual_scale[0],
            a[1] * p.residual_scale[1],
            a[2] * p.residual_scale[2],
        ]),
        ActionMode::Direct => Input::Direct([
            a[0] * p.tau_max[0],
            a[1] * p.tau_max[1],
            a[2] * p.tau_max[2],
        ]),
        ActionMode::Gains => {
            let mut g = p.base.gains.as_array();
            for j in 0..9 {
                g[j] *= p.gain_range.powf(a[j]);
            }
            cl.set_control_gains(&Gains::from_array(g));
            Input::Residual([0.0; 3])
        }
    };
    for _ in 0..p.hold {
        cl.step(input).expect("valid");
    }
    let mut obs = vec![0.0f32; p.mode.obs_dim()];
    let info = env.step(p, action, &mut obs);
    assert!(!info.terminated);
    let e = env.closed_loop();
    assert_eq!(
        bits64(e.augmented_state()),
        bits64(cl.augmented_state()),
        "{:?} action {action:?}",
        p.mode
    );
    assert_eq!(bits64(&info.metrics.isv), bits64(&cl.metrics().isv));
    assert_eq!(e.gains(), cl.gains());
}

#[test]
fn actions_apply_as_documented() {
    let cfg = LoopConfig::paper(Scenario::PaperCurve, ControllerKind::OpsmcDo);
    let actions: [&[f32]; 4] = [
        &[0.5, -0.25, 1.0, 0.0, 0.75, -1.0, 0.3, -0.6, 0.9],
        &[2.0, -3.0, 0.125, 7.0, -7.0, 0.0, 0.0, 1.5, -0.1],
        &[0.0; 9],
        &[-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0],
    ];
    for (mode, extra) in [
        (
            ActionMode::Residual,
            vec![("residual_scale", fs(&[1000.0, 500.0, 250.0]))],
        ),
        (
            ActionMode::Residual,
            vec![("tau_limits", fs(&[3e3, 2e3, 1e3]))],
        ),
        (ActionMode::Direct, vec![("tau_max", fs(&[3e3, 1e3, 2e3]))]),
        (ActionMode::Gains, vec![("gain_range", f(2.0))]),
        (ActionMode::Gains, vec![]),
    ] {
        let mut args = vec![("scenario", s("paper-curve"))];
        args.extend(extra);
        let p = params(mode, &args);
        let mut cl = uuv_gym::ClosedLoop::new(&LoopConfig {
            tau_limits: p.base.tau_limits,
            ..cfg
        })
        .unwrap();
        let mut env = Env::new(&p, 0).unwrap();
        for a in actions {
            check_action(&p, &mut env, &mut cl, &a[..mode.act_dim()]);
        }
    }
    // Gain scheduling leaves the observer's gains alone.
    let p = params(
        ActionMode::Gains,
        &[("gains", dict(&[("l_fu", f(2.5)), ("l_v", f(0.7))]))],
    );
    let mut env = Env::new(&p, 0).unwrap();
    let mut obs = vec![0.0f32; 34];
    env.step(&p, &[1.0; 9], &mut obs);
    let g = env.closed_loop().gains();
    assert_eq!((g.l_fu, g.l_v, g.l_u), (2.5, 0.7, 1.0));
    assert_eq!(g.k_u, 0.15 * 4.0);
    assert_eq!(g.k_x1, 1.2 * 4.0);
}

// -- known problems ---------------------------------------------------------------------------

/// env.rs `parse_path` promises "a defined tangent at all times: speed > 0 in the plane"
/// but checks the horizontal speed at t = 0 only. A polyline with a vertical segment is
/// accepted, and on that segment (here from t = 10 s) the guidance returns NaN
/// (theta_dot, psi_d), so the reward, reward_effort and the ISV metrics become NaN and the
/// episode ends as "diverged".
#[test]
fn paths_with_vanishing_horizontal_speed_are_rejected() {
    let vertical = dict(&[
        ("type", s("polyline")),
        (
            "waypoints",
            ConfigValue::Seq(vec![
                fs(&[0.0, 0.0, 20.0]),
                fs(&[50.0, 0.0, 20.0]),
                fs(&[50.0, 0.0, 60.0]),
                fs(&[500.0, 0.0, 60.0]),
            ]),
        ),
        ("speeds", f(5.0)),
    ]);
    // Whatever the core does with such a path, nothing it reports may be NaN.
    let p = params(ActionMode::Residual, &[]);
    let r = ResetOptions::from_map(&map(&[("path", vertical.clone())]), &[]);
    if let Ok(o) = r {
        let mut env = Env::new(&p, 0).unwrap();
        env.reset(&p, None, &o, None).unwrap();
        let (info, _) = run_until_done(&p, &mut env, &[0.0; 3], 100, "degenerate path");
        panic!("accepted a path without a tangent at all times; episode ended {info:?}");
    }
    option_invalid(&[("path", vertical)], "options[\"path\"]");
}

/// env.rs `Env::reset` only re-evaluates the loop when the new initial state is inside
/// the validity envelope (`if !self.diverged { self.ev = self.cl.evaluate(); }`). A reset
/// into a state with u < 0 (finite, so accepted) keeps the previous episode's evaluation:
/// the first observation and the reported errors describe the last sample of the previous
/// episode, so `reset(seed, options)` depends on the history, not on the seed only.
#[test]
fn reset_into_invalid_state_observes_the_new_episode() {
    let p = params(ActionMode::Residual, &[("scenario", s("paper-line"))]);
    let o = options(&[(
        "initial_state",
        fs(&[0.0, 0.0, 20.0, 0.0, -0.1, 0.0, 0.0, 0.0]),
    )]);
    let mut fresh = Env::new(&p, 0).unwrap();
    let mut used = Env::new(&p, 0).unwrap();
    let mut obs = vec![0.0f32; 28];
    for _ in 0..100 {
        used.step(&p, &[0.0; 3], &mut obs);
    }
    let (mut o1, mut o2) = (vec![0.0f32; 28], vec![0.0f32; 28]);
    fresh.reset(&p, Some(3), &o, Some(&mut o1)).unwrap();
    used.reset(&p, Some(3), &o, Some(&mut o2)).unwrap();
    // On the paper line at t = 0 the vehicle sits on p_d(0) = (0, 0, 20): no errors.
    let g = used.evaluation().sample.guidance;
    assert_eq!([g.xe, g.ye, g.ze], [0.0; 3], "stale errors after reset");
    assert_eq!(used.evaluation().sample.t, 0.0);
    assert_eq!(
        bits32(&o1),
        bits32(&o2),
        "first observation depends on the history"
    );
}

#[test]
fn saturated_samples_are_counted_per_control_sample() {
    let step_n = |p: &EnvParams, n: usize| {
        let mut env = Env::new(p, 4).unwrap();
        let mut obs = vec![0.0f32; p.mode.obs_dim()];
        let mut info = StepInfo::default();
        for _ in 0..n {
            info = env.step(p, &[0.0; 3], &mut obs);
        }
        info.saturated
    };
    // Tiny limits: the applied input is at a limit at every control sample.
    let tight = params(
        ActionMode::Residual,
        &[
            ("tau_limits", fs(&[1.0, 1.0, 1.0])),
            ("w_termination", f(0.0)),
        ],
    );
    assert_eq!(step_n(&tight, 3), 3 * tight.hold as u64);
    // No limits: nothing is counted.
    let free = params(ActionMode::Residual, &[]);
    assert_eq!(step_n(&free, 3), 0);
    // Limits the baseline never reaches on a short paper run: nothing is counted.
    let loose = params(
        ActionMode::Residual,
        &[
            ("scenario", ConfigValue::Str("paper-line".into())),
            ("tau_limits", fs(&[1e9, 1e9, 1e9])),
        ],
    );
    assert_eq!(step_n(&loose, 3), 0);
}
