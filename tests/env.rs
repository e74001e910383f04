//! The RL layer of the core (`uuv_gym::env`, `uuv_gym::batch`): zero-action
//! equivalence with `simulate` (bitwise), truncation, determinism across threads and
//! seeds, randomised scenarios (every path and disturbance family) inside the declared
//! observation bounds, reset options, error atomicity of `Batch::reset` and
//! `Batch::step`, saved state (round trip, corruption), and episode end by the validity
//! envelope, non-finite values and error bounds with nothing non-finite reported.
//! Argument validation is in `tests/typed_config.rs`.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde_json::{json, Value};
use uuv_gym::batch::{Autoreset, Batch, EnvOut};
use uuv_gym::config::{from_deserializer, from_str_name, EnvArgs, ResetOptions};
use uuv_gym::control::smc::ControllerKind;
use uuv_gym::env::observation::layout;
use uuv_gym::env::{
    ActionMode, Choice, Env, EnvParams, ResetPlan, ScenarioKind, StepInfo, OBS_BASE,
};
use uuv_gym::mission::paper::PAPER_DURATION;
use uuv_gym::mission::paper::PAPER_INITIAL_STATE;
use uuv_gym::mission::reference::Path;
use uuv_gym::physics::model::Tau;
use uuv_gym::physics::params::{Gains, COEFFICIENT_NAMES};
use uuv_gym::{simulate, Cancel, CoreError, Input, LoopConfig, Scenario, Trajectory};

/// The token of the batch calls these tests never cancel.
const NEVER: Cancel = Cancel::never();

const MODES: [ActionMode; 3] = [ActionMode::Residual, ActionMode::Gains, ActionMode::Direct];
const PATHS: [&str; 5] = ["paper-line", "paper-curve", "polyline", "sinusoid", "helix"];
const DISTS: [&str; 6] = [
    "paper",
    "fourier",
    "gauss-markov",
    "steps",
    "none",
    "mixture",
];

// -- helpers ------------------------------------------------------------------------------

#[track_caller]
fn params(mode: ActionMode, v: Value) -> EnvParams {
    from_deserializer::<EnvArgs, _>("argument", v)
        .and_then(|a| a.params(mode))
        .unwrap()
}

#[track_caller]
fn plan(v: Value) -> ResetPlan {
    from_deserializer::<ResetOptions, _>("options", v)
        .and_then(|o| o.plan())
        .unwrap()
}

/// A gain by name.
fn g(gains: &Gains, name: &str) -> f64 {
    gains.get(name).unwrap()
}

fn none() -> ResetPlan {
    ResetPlan::default()
}

/// The field named by an error.
fn named(e: &CoreError) -> String {
    match e {
        CoreError::InvalidParameter { name, .. } => name.clone(),
        CoreError::Config { path, .. } => path.clone(),
        CoreError::Shape { name, .. } => name.clone(),
    }
}

#[track_caller]
fn assert_invalid<T: std::fmt::Debug>(r: Result<T, CoreError>, name: &str) -> String {
    let e = r.expect_err("expected an error");
    assert_eq!(named(&e), name, "wrong field named in {e}");
    e.to_string()
}

fn bits64(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn bits32(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn info_bits(i: &StepInfo) -> Vec<u64> {
    let mut v = vec![i.reward.to_bits(), i.t.to_bits(), i.saturated];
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

fn outs(out: &[EnvOut]) -> Vec<Vec<u64>> {
    out.iter().map(out_bits).collect()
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
        assert!(
            x.is_finite() && *x >= lo[i] && *x <= hi[i],
            "{what}: obs[{i}] = {x} outside [{}, {}]",
            lo[i],
            hi[i]
        );
    }
}

/// Everything a step reports is finite (and the reward is the sum of its terms).
#[track_caller]
fn assert_info_finite(i: &StepInfo, what: &str) {
    let all = [i.reward, i.t]
        .into_iter()
        .chain(i.terms)
        .chain(i.errors)
        .chain(i.metrics.iae)
        .chain(i.metrics.isv);
    for x in all {
        assert!(x.is_finite(), "{what}: {i:?}");
    }
    assert_eq!(i.reward.to_bits(), i.terms.iter().sum::<f64>().to_bits());
}

fn state_at(tr: &Trajectory, k: usize) -> &[f64] {
    &tr.state[8 * k..8 * k + 8]
}

fn path_family(p: &Path) -> &'static str {
    match p {
        Path::PaperLine => "paper-line",
        Path::PaperCurve => "paper-curve",
        Path::Polyline { .. } => "polyline",
        Path::Sinusoid { .. } => "sinusoid",
        Path::Helix { .. } => "helix",
    }
}

// -- parameters -----------------------------------------------------------------------------

#[test]
fn defaults_and_arguments_reach_the_runtime_parameters() {
    for mode in MODES {
        let p = params(mode, json!({}));
        assert_eq!((p.mode, p.base), (mode, LoopConfig::default()));
        assert_eq!(
            (p.hold, p.decision_period(), p.max_episode_steps),
            (10, 1.0, 600)
        );
        assert_eq!(p.scenario, ScenarioKind::Random);
        assert!(p.random.paths.is_all() && p.random.disturbances.is_all());
        assert_eq!(p.random.speed, [3.0, 7.0]);
        assert_eq!(
            (p.residual_scale, p.tau_max, p.gain_range),
            ([2e3; 3], [2e4; 3], 4.0)
        );
        assert_eq!(p.reward.termination, 100.0);
        // Dimensions (documented: 28, 34, 25), bounds from the one table.
        let d = match mode {
            ActionMode::Residual => 28,
            ActionMode::Gains => 34,
            ActionMode::Direct => 25,
        };
        assert_eq!(mode.obs_dim(), d);
        let l = layout(mode);
        assert_eq!(l.len(), d);
        let (lo, hi) = p.obs_bounds();
        for (i, e) in l.iter().enumerate() {
            assert_eq!((e.index, e.low, e.high), (i, lo[i], hi[i]));
        }
        assert_eq!(
            (l[21].name.as_str(), l[21].low, l[21].high),
            ("time", 0.0, 1.0)
        );
    }
    let p = params(
        ActionMode::Gains,
        json!({
            "scenario": "paper-curve", "baseline": "smc_do", "decision_period": 0.5,
            "max_episode_steps": 77, "dt": 0.05, "n_sub": 3, "guidance": "ppg-atan2",
            "derivative": "difference", "observer_gains": "literal-gains",
            "gains": {"k_u": 0.3, "l_fu": 2}, "opsmc_weights": [1, 0.5, 0.01],
            "tau_limits": [1e4, 8e3, 6e3], "residual_scale": [100, 200, 300],
            "gain_range": 2.5, "tau_max": 5000, "path": ["sinusoid", "helix", "helix"],
            "disturbance": "steps", "disturbance_scale": [0, 2], "perturbation": 0.1,
            "max_along_offset": 1, "max_cross_offset": 2, "max_depth_offset": 3,
            "max_heading_error": 0.5, "speed_range": [4, 4], "w_xe": 0.1, "w_ye": 0.2,
            "w_ze": 0.3, "w_effort": 0.4, "w_action": 0, "w_termination": 7,
            "max_cross_track": 123, "max_depth_error": 45,
        }),
    );
    assert_eq!(p.scenario, ScenarioKind::Paper(Scenario::PaperCurve));
    assert_eq!(
        (p.base.controller, p.base.n_sub, p.hold),
        (ControllerKind::SmcDo, 3, 10)
    );
    assert_eq!(
        (
            g(&p.base.gains, "k_u"),
            g(&p.base.gains, "l_fu"),
            g(&p.base.gains, "k_x1")
        ),
        (0.3, 2.0, 1.2)
    );
    assert_eq!(p.base.tau_limits, Some([1e4, 8e3, 6e3]));
    assert_eq!(
        (p.residual_scale, p.tau_max),
        ([100.0, 200.0, 300.0], [5e3; 3])
    );
    let fams: Vec<_> = p.random.paths.iter().map(|f| format!("{f:?}")).collect();
    assert_eq!(fams, ["Sinusoid", "Helix"]);
    assert_eq!(p.random.disturbances.len(), 1);
    assert_eq!(
        (p.random.speed, p.random.disturbance_scale),
        ([4.0, 4.0], [0.0, 2.0])
    );
    assert_eq!((p.reward.ze, p.reward.termination), (0.3, 7.0));
    assert_eq!((p.max_cross_track, p.max_depth_error), (123.0, 45.0));
    for (dp, dt, hold) in [
        (0.1, 0.1, 1),
        (0.3, 0.1, 3),
        (2.0, 0.1, 20),
        (1.0, 0.05, 20),
    ] {
        let p = params(
            ActionMode::Residual,
            json!({"decision_period": dp, "dt": dt}),
        );
        assert_eq!(p.hold, hold, "decision_period {dp}, dt {dt}");
    }
}

// -- zero-action equivalence --------------------------------------------------------------

/// Runs a paper episode of zero actions and checks it against `simulate` bitwise: the
/// plant state and the baseline input at every decision, truncation after exactly
/// 3000 s (or termination at the decision where `simulate` left the validity envelope),
/// and the final metrics.
fn check_zero_action(mode: ActionMode, sc: &str, controller: ControllerKind, dp: f64) {
    let scenario = from_str_name::<Scenario>("scenario", sc).unwrap();
    let mut args = json!({"scenario": sc, "baseline": controller.name(), "decision_period": dp});
    if controller == ControllerKind::Smc {
        // Plain SMC drifts beyond the default 500 m cross-track bound before it leaves
        // the validity envelope; lift the bounds to follow simulate to the end.
        args["max_cross_track"] = json!(1e5);
        args["max_depth_error"] = json!(1e4);
    }
    let p = params(mode, args);
    let tr = simulate(
        &LoopConfig::paper(scenario, controller),
        PAPER_DURATION,
        true,
    )
    .unwrap();
    let hold = p.hold as usize;
    let n = 30000 / hold;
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
                "{what}: decision {j}"
            );
            let tb = env.evaluation().sample.tau_base;
            assert_eq!(
                bits64(&tb.to_array()),
                bits64(&tr.tau[3 * k..3 * k + 3]),
                "{what}: {j}"
            );
            assert_eq!(info.errors[1].to_bits(), tr.ye[k].to_bits(), "{what}");
            assert_eq!(info.t, k as f64 * 0.1, "{what}");
        }
        let end = j == last;
        assert_eq!(info.diverged, tr.diverged && end, "{what}: decision {j}");
        assert_eq!(info.terminated, tr.diverged && end, "{what}: decision {j}");
        assert_eq!(info.truncated, !tr.diverged && end, "{what}: decision {j}");
        if j % 97 == 0 || end {
            assert_obs_ok(&p, &obs, &what);
            assert_info_finite(&info, &what);
        }
        if end {
            assert_eq!(bits64(&info.metrics.iae), bits64(&tr.metrics.iae), "{what}");
            assert_eq!(bits64(&info.metrics.isv), bits64(&tr.metrics.isv), "{what}");
            assert_eq!(info.t, tr.t_end, "{what}");
        }
    }
    assert!(env.done());
    assert_eq!(env.steps(), last as u64 + 1);
}

#[test]
fn zero_action_reproduces_simulate() {
    use ControllerKind::{OpsmcDo, Smc, SmcDo};
    for sc in ["paper-line", "paper-curve"] {
        check_zero_action(ActionMode::Residual, sc, OpsmcDo, 1.0);
        check_zero_action(ActionMode::Gains, sc, OpsmcDo, 1.0);
    }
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
fn paper_scenarios_run_the_paper_case_whatever_the_seed() {
    let p = params(ActionMode::Residual, json!({"max_episode_steps": 50}));
    let paper = params(ActionMode::Residual, json!({"scenario": "paper-line"}));
    let mut env = Env::new(&p, 3).unwrap();
    assert_eq!(env.limit(), 50);
    env.reset(&p, Some(9), &plan(json!({"scenario": "paper-line"})), None)
        .unwrap();
    assert_eq!(env.limit(), 3000);
    let mut reference = Env::new(&paper, 987654321).unwrap();
    let act = [0.3f32, -0.2, 0.1];
    let (mut o1, mut o2) = (vec![0.0f32; 28], vec![0.0f32; 28]);
    for j in 0..200 {
        let a = env.step(&p, &act, &mut o1);
        let b = reference.step(&paper, &act, &mut o2);
        assert_eq!(info_bits(&a), info_bits(&b), "decision {j}");
        assert_eq!(bits32(&o1), bits32(&o2), "decision {j}");
    }
    // The next reset without options is random again.
    env.reset(&p, None, &none(), None).unwrap();
    assert_eq!(env.limit(), 50);
}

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
            json!({"scenario": "paper-line", "decision_period": dp}),
        );
        assert_eq!(
            Env::new(&p, 0).unwrap().limit(),
            limit,
            "decision_period {dp}"
        );
    }
    // Random scenarios: max_episode_steps decisions, whatever the decision period.
    for (mode, steps, dp) in [
        (ActionMode::Residual, 25, 1.0),
        (ActionMode::Gains, 40, 0.5),
        (ActionMode::Direct, 1, 1.0),
        (ActionMode::Residual, 7, 3.0),
    ] {
        let p = params(
            mode,
            json!({
                "max_episode_steps": steps, "decision_period": dp, "disturbance": "none",
                "perturbation": 0, "max_along_offset": 0, "max_cross_offset": 0,
                "max_depth_offset": 0, "max_heading_error": 0, "speed_range": [4, 5],
            }),
        );
        let mut env = Env::new(&p, 5).unwrap();
        let mut obs = vec![0.0f32; mode.obs_dim()];
        let a = if mode == ActionMode::Direct {
            vec![0.1f32, 0.0, 0.0]
        } else {
            vec![0.0f32; mode.act_dim()]
        };
        for episode in 0..3 {
            assert_eq!(env.limit(), steps);
            for j in 0..steps {
                let info = env.step(&p, &a, &mut obs);
                assert!(!info.terminated, "{mode:?} episode {episode} decision {j}");
                assert_eq!(info.truncated, j == steps - 1, "{mode:?} decision {j}");
                assert!((info.t - (j + 1) as f64 * dp).abs() < 1e-9);
            }
            // The elapsed-time entry: t / 600 s, saturating at 1.
            let t = env.closed_loop().t();
            assert_eq!(obs[21], (t / 600.0).min(1.0) as f32, "{mode:?}");
            env.reset(&p, None, &none(), Some(&mut obs)).unwrap();
            assert_eq!((obs[21], env.done(), env.steps()), (0.0, false, 0));
        }
    }
}

// -- determinism ------------------------------------------------------------------------------

type StepRecord = (Vec<u32>, Vec<u32>, Vec<Vec<u64>>);

fn batch_run(
    p: EnvParams,
    n: usize,
    autoreset: Autoreset,
    threads: usize,
    steps: usize,
) -> Vec<StepRecord> {
    let mut b = Batch::new(p, n, 500, autoreset, threads, &NEVER).unwrap();
    let (a, d) = (b.act_dim(), b.obs_dim());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(77);
    let (mut obs, mut fo) = (vec![0.0f32; n * d], vec![0.0f32; n * d]);
    let mut out = vec![EnvOut::default(); n];
    b.reset(None, None, &none(), &mut obs, &NEVER).unwrap();
    let mut rec = vec![(bits32(&obs), vec![], vec![])];
    for _ in 0..steps {
        let act = random_actions(&mut rng, n * a, 1.2);
        fo.fill(0.0);
        b.step(&act, &mut obs, &mut fo, &mut out, &NEVER).unwrap();
        rec.push((bits32(&obs), bits32(&fo), outs(&out)));
    }
    rec
}

fn short_random(mode: ActionMode) -> EnvParams {
    params(mode, json!({"max_episode_steps": 13}))
}

#[test]
fn batches_are_independent_of_thread_count() {
    // Above PARALLEL_MIN_ENVS the pool really splits the batch (3 threads: uneven chunks).
    let big = uuv_gym::batch::PARALLEL_MIN_ENVS + 37;
    for autoreset in [Autoreset::NextStep, Autoreset::SameStep] {
        let p = short_random(ActionMode::Residual);
        let one = batch_run(p, big, autoreset, 1, 20);
        for threads in [2, 3] {
            assert!(
                one == batch_run(p, big, autoreset, threads, 20),
                "{threads} threads"
            );
        }
        for mode in MODES {
            let p = short_random(mode);
            let one = batch_run(p, 7, autoreset, 1, 40);
            assert!(
                one == batch_run(p, 7, autoreset, 3, 40),
                "{mode:?} {autoreset:?}"
            );
            let ends = one
                .iter()
                .skip(1)
                .flat_map(|r| r.2.iter())
                .filter(|o| o[o.len() - 1] == 1);
            assert!(ends.count() >= 7, "{mode:?}: too few episode ends");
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
            let mut b = Batch::new(p, n, seed, autoreset, 2, &NEVER).unwrap();
            let mut envs: Vec<Env> = (0..n)
                .map(|i| Env::new(&p, seed + i as u64).unwrap())
                .collect();
            let mut needs = vec![false; n];
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(8);
            let (mut obs, mut fo) = (vec![0.0f32; n * d], vec![0.0f32; n * d]);
            let mut out = vec![EnvOut::default(); n];
            let mut o = vec![0.0f32; d];
            for step in 0..steps {
                let act = random_actions(&mut rng, n * a, 1.5);
                b.step(&act, &mut obs, &mut fo, &mut out, &NEVER).unwrap();
                for i in 0..n {
                    let what = format!("{mode:?} {autoreset:?} env {i} step {step}");
                    let e = &mut envs[i];
                    let row = &obs[i * d..(i + 1) * d];
                    if autoreset == Autoreset::NextStep && needs[i] {
                        e.reset(&p, None, &none(), Some(&mut o)).unwrap();
                        needs[i] = false;
                        assert!(out[i].was_reset && !out[i].ended, "{what}");
                        assert_eq!(out[i].reset_info, e.first_sample(), "{what}");
                    } else {
                        let info = e.step(&p, &act[i * a..(i + 1) * a], &mut o);
                        let ended = info.terminated || info.truncated;
                        assert_eq!(info_bits(&info), info_bits(&out[i].info), "{what}");
                        assert_eq!((out[i].ended, out[i].was_reset), (ended, false), "{what}");
                        if autoreset == Autoreset::SameStep && ended {
                            assert_eq!(bits32(&o), bits32(&fo[i * d..(i + 1) * d]), "{what}");
                            e.reset(&p, None, &none(), Some(&mut o)).unwrap();
                        } else {
                            needs[i] = ended;
                        }
                    }
                    assert_eq!(bits32(&o), bits32(row), "{what}");
                }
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
        let p = params(mode, json!({"max_episode_steps": 60}));
        let mut a = Env::new(&p, 42).unwrap();
        let mut b = Env::new(&p, 42).unwrap();
        let ea = episode(&p, &mut a, 1, 60);
        assert_eq!(ea, episode(&p, &mut b, 1, 60), "{mode:?}: same seed");
        a.reset(&p, Some(42), &none(), None).unwrap();
        assert_eq!(ea, episode(&p, &mut a, 1, 60), "{mode:?}: reset(seed)");
        let firsts: Vec<_> = [0u64, 1, 2, 43, u64::MAX]
            .iter()
            .map(|s| episode(&p, &mut Env::new(&p, *s).unwrap(), 1, 0)[0].clone())
            .collect();
        for i in 0..firsts.len() {
            assert_ne!(firsts[i], ea[0], "{mode:?}");
            for j in 0..i {
                assert_ne!(firsts[i], firsts[j], "{mode:?}: seeds {i}, {j}");
            }
        }
        // Without a seed, a reset continues the generator: a new episode, reproducible.
        let (mut c, mut d) = (Env::new(&p, 42).unwrap(), Env::new(&p, 42).unwrap());
        for _ in 0..3 {
            c.reset(&p, None, &none(), None).unwrap();
            d.reset(&p, None, &none(), None).unwrap();
            let ec = episode(&p, &mut c, 2, 10);
            assert_eq!(ec, episode(&p, &mut d, 2, 10));
            assert_ne!(ec[0], ea[0]);
        }
    }
}

// -- random scenarios -------------------------------------------------------------------------

#[test]
fn random_scenarios_stay_within_obs_bounds() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2024);
    let mut episodes = 0;
    for mode in MODES {
        for path in PATHS {
            for dist in DISTS {
                let p = params(
                    mode,
                    json!({"path": path, "disturbance": dist, "max_episode_steps": 80}),
                );
                let mut env = Env::new(&p, rng.random()).unwrap();
                let mut obs = vec![0.0f32; mode.obs_dim()];
                env.reset(&p, None, &none(), Some(&mut obs)).unwrap();
                let what = format!("{mode:?} {path} {dist}");
                assert_obs_ok(&p, &obs, &what);
                let cl = env.closed_loop();
                assert_eq!(path_family(&cl.path()), path, "{what}");
                let (st, p0) = (cl.state(), cl.path().eval(0.0).p);
                let off = (st[0] - p0[0]).hypot(st[1] - p0[1]);
                assert!(off <= 20f64.hypot(50.0) + 1e-9, "{what}");
                assert!((st[2] - p0[2]).abs() <= 10.0 + 1e-9, "{what}");
                assert!(
                    (3.0..=7.0).contains(&st[4]) && st[5..] == [0.0; 3],
                    "{what}"
                );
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
                    assert_obs_ok(&p, &obs, &what);
                    assert_info_finite(&info, &what);
                    assert!(info.terms.iter().all(|t| *t <= 0.0), "{what}");
                    assert_eq!(info.terminated, info.terms[3] != 0.0, "{what}");
                    bias_changed |= env.closed_loop().disturbance().bias != bias0;
                    if info.terminated || info.truncated {
                        break;
                    }
                }
                episodes += 1;
                match dist {
                    "gauss-markov" | "mixture" => assert!(bias_changed, "{what}"),
                    "steps" => assert!(bias0.iter().any(|b| *b != 0.0), "{what}"),
                    _ => assert!(!bias_changed && bias0 == [0.0; 4], "{what}"),
                }
            }
        }
    }
    assert_eq!(episodes, 90);
}

#[test]
fn family_sets_are_respected_and_mix_covers_all() {
    let draw = |p: &EnvParams, o: &ResetPlan, n: usize| {
        let mut env = Env::new(p, 0).unwrap();
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..n {
            env.reset(p, None, o, None).unwrap();
            seen.insert(path_family(&env.closed_loop().path()));
        }
        seen.into_iter().collect::<Vec<_>>()
    };
    let p = params(ActionMode::Residual, json!({"path": ["sinusoid", "helix"]}));
    assert_eq!(draw(&p, &none(), 60), ["helix", "sinusoid"]);
    let p = params(ActionMode::Residual, json!({}));
    assert_eq!(draw(&p, &none(), 200).len(), 5);
    // A reset option overrides the constructor's families.
    assert_eq!(
        draw(&p, &plan(json!({"path": "paper-curve"})), 5),
        ["paper-curve"]
    );
    let o = plan(json!({"path": ["polyline"], "disturbance": "none"}));
    assert!(matches!(o.disturbance, Some(Choice::Families(f)) if f.len() == 1));
    assert_eq!(draw(&p, &o, 3), ["polyline"]);
}

// -- reset options ------------------------------------------------------------------------------

#[test]
fn reset_options_fix_paths() {
    let p = params(ActionMode::Residual, json!({"perturbation": 0}));
    let mut env = Env::new(&p, 0).unwrap();
    let mut obs = vec![0.0f32; 28];
    let o = plan(json!({"path": {"type": "helix", "radius": 500, "omega": 0.01, "z0": 25}}));
    let want = Path::Helix {
        cx: 0.0,
        cy: 0.0,
        radius: 500.0,
        omega: 0.01,
        phase: 0.0,
        z0: 25.0,
        climb: 0.0,
    };
    assert_eq!(o.path, Some(Choice::Fixed(want)));
    env.reset(&p, None, &o, Some(&mut obs)).unwrap();
    assert_obs_ok(&p, &obs, "helix");
    assert_eq!(env.closed_loop().path().eval(0.0).p, [500.0, 0.0, 25.0]);
    let o = plan(json!({"path": {
        "type": "sinusoid", "p0": [1, 2, 3], "chi": 0.5, "speed": 4, "amp": 100,
        "omega": 0.01, "phase": 0.2, "amp_z": 5, "omega_z": 0.005,
    }}));
    let want = Path::Sinusoid {
        p0: [1.0, 2.0, 3.0],
        chi: 0.5,
        speed: 4.0,
        amp: 100.0,
        omega: 0.01,
        phase: 0.2,
        amp_z: 5.0,
        omega_z: 0.005,
    };
    assert_eq!(o.path, Some(Choice::Fixed(want)));
    let o = plan(json!({"path": {"type": "sinusoid", "speed": 4, "amp": 0, "omega": 0}}));
    assert!(matches!(
        o.path,
        Some(Choice::Fixed(Path::Sinusoid {
            p0: [0.0, 0.0, 20.0],
            ..
        }))
    ));
    // Polyline with a scalar speed and with one speed per segment.
    let wp = json!([[0, 0, 20], [1000, 0, 20], [1000, 1000, 30]]);
    for speeds in [json!(5), json!([5, 4])] {
        let o = plan(json!({"path": {"type": "polyline", "waypoints": wp, "speeds": speeds}}));
        env.reset(&p, None, &o, Some(&mut obs)).unwrap();
        assert_obs_ok(&p, &obs, "polyline");
        let path = env.closed_loop().path();
        assert!(matches!(path, Path::Polyline { n: 2, .. }), "{path:?}");
        assert_eq!(
            (path.eval(0.0).p, path.eval(0.0).dp[0]),
            ([0.0, 0.0, 20.0], 5.0)
        );
        assert!((path.eval(200.0).p[0] - 1000.0).abs() < 1e-9);
    }
    for (name, want) in [
        ("paper-line", Path::PaperLine),
        ("paper-curve", Path::PaperCurve),
    ] {
        env.reset(&p, None, &plan(json!({"path": {"type": name}})), None)
            .unwrap();
        assert_eq!(env.closed_loop().path(), want);
    }
    // A fixed path with zero offsets starts on the path, heading along it.
    let p0 = params(
        ActionMode::Residual,
        json!({"max_along_offset": 0, "max_cross_offset": 0, "max_depth_offset": 0, "max_heading_error": 0}),
    );
    let mut e0 = Env::new(&p0, 0).unwrap();
    e0.reset(
        &p0,
        None,
        &plan(json!({"path": {"type": "helix", "radius": 500, "omega": 0.01}})),
        None,
    )
    .unwrap();
    let st = e0.closed_loop().state();
    assert_eq!(&st[..3], &[500.0, 0.0, 0.0]);
    assert!(
        (st[3] - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
        "{st:?}"
    );
}

#[test]
fn reset_options_fix_disturbances_perturbation_initial_state() {
    use uuv_gym::physics::disturbance::Disturbance;
    let p = params(ActionMode::Residual, json!({}));
    let mut env = Env::new(&p, 0).unwrap();
    let mut obs = vec![0.0f32; 28];
    let phases = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8];
    let o = plan(json!({"disturbance": {"type": "paper", "scale": 1.2, "phases": phases}}));
    env.reset(&p, None, &o, None).unwrap();
    let want =
        Disturbance::paper_with_phases(1.2, [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0.7, 0.8]]);
    for t in [0.0, 13.7, 1000.0] {
        assert_eq!(env.closed_loop().disturbance().eval(t), want.eval(t));
    }
    env.reset(
        &p,
        None,
        &plan(json!({"disturbance": {"type": "paper"}})),
        None,
    )
    .unwrap();
    assert_eq!(
        env.closed_loop().disturbance().eval(5.0),
        Disturbance::paper(1.0).eval(5.0)
    );
    let o = plan(
        json!({"disturbance": {"type": "fourier", "terms": [[0, 0.05, 100, 0], [3, 0.1, 0, 50]]}}),
    );
    env.reset(&p, None, &o, None).unwrap();
    let d = env.closed_loop().disturbance();
    let fx = d.eval(7.0);
    assert_eq!(d.n_freqs(), 2);
    assert_eq!(
        (fx[0], fx[3]),
        (100.0 * (0.05f64 * 7.0).sin(), 50.0 * (0.1f64 * 7.0).cos())
    );
    assert_eq!((fx[1], fx[2]), (0.0, 0.0));
    // Gauss-Markov and steps change the held bias; "none" is zero.
    let o = plan(
        json!({"disturbance": {"type": "gauss-markov", "sigma": [1e3, 0, 0, 0], "tau": [50, 1, 1, 1]}}),
    );
    env.reset(&p, None, &o, None).unwrap();
    let b0 = env.closed_loop().disturbance().bias;
    env.step(&p, &[0.0; 3], &mut obs);
    let b1 = env.closed_loop().disturbance().bias;
    assert!(b1[0] != b0[0] && b0[1..] == [0.0; 3] && b1[1..] == [0.0; 3]);
    let o = plan(
        json!({"disturbance": {"type": "steps", "amplitude": [1e3, 1e3, 1e3, 1e3], "mean_interval": 1}}),
    );
    env.reset(&p, None, &o, None).unwrap();
    let b0 = env.closed_loop().disturbance().bias;
    assert!(b0.iter().all(|b| b.abs() <= 1e3) && b0.iter().any(|b| *b != 0.0));
    for _ in 0..10 {
        env.step(&p, &[0.0; 3], &mut obs);
    }
    assert_ne!(env.closed_loop().disturbance().bias, b0);
    env.reset(
        &p,
        None,
        &plan(json!({"disturbance": {"type": "none"}})),
        None,
    )
    .unwrap();
    let d = env.closed_loop().disturbance();
    assert_eq!((d.n_freqs(), d.bias), (0, [0.0; 4]));
    // The perturbation is plant-only: a perturbed episode differs from a nominal one.
    let run = |pert: Value| {
        let o = plan(json!({
            "path": "paper-line", "disturbance": "none",
            "initial_state": PAPER_INITIAL_STATE, "perturbation": pert,
        }));
        let mut e = Env::new(&p, 0).unwrap();
        e.reset(&p, Some(1), &o, None).unwrap();
        let mut obs = vec![0.0f32; 28];
        for _ in 0..5 {
            e.step(&p, &[0.0; 3], &mut obs);
        }
        e.closed_loop().state()
    };
    let nominal = run(json!(0));
    assert_eq!(nominal, run(json!({})));
    assert_ne!(nominal, run(json!({"C_d0": 0.5})));
    assert!(COEFFICIENT_NAMES.contains(&"C_d0"));
    // Initial state; options fix only this episode; None means "not given".
    let s0 = [10.0, -20.0, 5.0, 0.3, 4.5, 0.1, -0.05, 0.01];
    env.reset(
        &p,
        None,
        &plan(json!({"initial_state": s0})),
        Some(&mut obs),
    )
    .unwrap();
    assert_eq!(env.closed_loop().state(), s0);
    assert_obs_ok(&p, &obs, "initial_state");
    assert_eq!(
        plan(json!({"path": null, "scenario": null, "initial_state": null})),
        none()
    );
    let (mut a, mut b) = (env.clone(), Env::new(&p, 5).unwrap());
    a.reset(&p, Some(6), &none(), None).unwrap();
    b.reset(&p, Some(6), &none(), None).unwrap();
    assert_eq!(
        bits64(a.closed_loop().augmented_state()),
        bits64(b.closed_loop().augmented_state())
    );
}

// -- error atomicity ------------------------------------------------------------------------------

#[test]
fn batch_errors_change_nothing() {
    let p = params(ActionMode::Residual, json!({"max_episode_steps": 30}));
    let n = 4;
    let mut b = Batch::new(p, n, 11, Autoreset::NextStep, 2, &NEVER).unwrap();
    let (mut obs, mut fo) = (vec![0.0f32; n * 28], vec![0.0f32; n * 28]);
    let mut out = vec![EnvOut::default(); n];
    let act = vec![0.2f32; n * 3];
    for _ in 0..5 {
        b.step(&act, &mut obs, &mut fo, &mut out, &NEVER).unwrap();
    }
    let before = b.to_bytes();
    let obs_before = obs.clone();
    // A plan the parser would reject (built directly), wrong seed/mask/obs lengths.
    let bad = ResetPlan {
        initial_state: Some([0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0]),
        ..none()
    };
    assert_invalid(
        b.reset(
            Some(&[Some(1), Some(2), Some(3), Some(4)]),
            None,
            &bad,
            &mut obs,
            &NEVER,
        ),
        "initial_state",
    );
    assert_invalid(
        b.reset(
            Some(&[Some(1), Some(2), Some(3)]),
            None,
            &none(),
            &mut obs,
            &NEVER,
        ),
        "seed",
    );
    assert!(b
        .reset(None, Some(&[true; 5]), &none(), &mut obs, &NEVER)
        .is_err());
    assert!(b
        .reset(None, None, &none(), &mut obs[..27], &NEVER)
        .is_err());
    // Non-finite actions and wrong buffer lengths.
    for x in [f32::NAN, f32::INFINITY] {
        let mut bad = act.clone();
        bad[n * 3 - 1] = x;
        let msg = assert_invalid(b.step(&bad, &mut obs, &mut fo, &mut out, &NEVER), "actions");
        assert!(msg.contains(&format!("env {}", n - 1)), "{msg}");
    }
    assert!(b
        .step(&act[..5], &mut obs, &mut fo, &mut out, &NEVER)
        .is_err());
    assert!(b
        .step(&act, &mut obs, &mut fo, &mut out[..2], &NEVER)
        .is_err());
    assert_eq!(b.to_bytes(), before, "a failed call changed the batch");
    assert_eq!(bits32(&obs), bits32(&obs_before));
    // Out-of-range actions are clipped, not rejected.
    let mut c = Batch::from_bytes(&before, &NEVER).unwrap();
    let big: Vec<f32> = (0..n * 3)
        .map(|i| if i % 2 == 0 { 5.0 } else { -1e30 })
        .collect();
    let clipped: Vec<f32> = big.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
    let (mut o2, mut f2, mut out2) = (obs.clone(), fo.clone(), out.clone());
    b.step(&big, &mut obs, &mut fo, &mut out, &NEVER).unwrap();
    c.step(&clipped, &mut o2, &mut f2, &mut out2, &NEVER)
        .unwrap();
    assert_eq!((bits32(&obs), outs(&out)), (bits32(&o2), outs(&out2)));
    // A masked reset resets only the selected envs and reports every env's observation.
    let states: Vec<_> = (0..n).map(|i| b.env(i).closed_loop().state()).collect();
    let mask = [false, true, false, true];
    b.reset(
        Some(&[Some(0), Some(100), Some(0), Some(300)]),
        Some(&mask),
        &none(),
        &mut obs,
        &NEVER,
    )
    .unwrap();
    for i in 0..n {
        let e = b.env(i);
        if mask[i] {
            let fresh = Env::new(&p, [0, 100, 0, 300][i]).unwrap();
            assert_eq!(
                (e.closed_loop().state(), e.steps()),
                (fresh.closed_loop().state(), 0)
            );
        } else {
            assert_eq!((e.closed_loop().state(), e.steps()), (states[i], 6));
        }
        let mut o = vec![0.0f32; 28];
        e.observe(&p, &mut o);
        assert_eq!(bits32(&o), bits32(&obs[i * 28..(i + 1) * 28]));
    }
    // Constructor errors, before anything is allocated.
    let msg = assert_invalid(
        Batch::new(p, 10_000_000, 0, Autoreset::NextStep, 1, &NEVER),
        "num_envs",
    );
    assert!(msg.contains("GiB"), "{msg}");
    assert_invalid(
        Batch::new(p, 0, 0, Autoreset::NextStep, 1, &NEVER),
        "num_envs",
    );
    assert_invalid(
        Batch::new(p, usize::MAX, 0, Autoreset::NextStep, 1, &NEVER),
        "num_envs",
    );
    assert_invalid(
        Batch::new(p, 2, 0, Autoreset::NextStep, 0, &NEVER),
        "num_threads",
    );
    assert_invalid(
        Batch::new(p, 2, 0, Autoreset::NextStep, 1025, &NEVER),
        "num_threads",
    );
}

// -- saved state --------------------------------------------------------------------------------

#[test]
fn saved_state_round_trips_and_rejects_corruption() {
    for mode in MODES {
        for autoreset in [Autoreset::NextStep, Autoreset::SameStep] {
            let p = params(
                mode,
                json!({"max_episode_steps": 9, "disturbance": "mixture"}),
            );
            let (n, a, d) = (5, mode.act_dim(), mode.obs_dim());
            let mut b = Batch::new(p, n, 99, autoreset, 2, &NEVER).unwrap();
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
            let (mut obs, mut fo) = (vec![0.0f32; n * d], vec![0.0f32; n * d]);
            let mut out = vec![EnvOut::default(); n];
            for _ in 0..13 {
                let act = random_actions(&mut rng, n * a, 1.0);
                b.step(&act, &mut obs, &mut fo, &mut out, &NEVER).unwrap();
            }
            let bytes = b.to_bytes();
            // Written one env at a time, the payload is postcard's encoding of the batch.
            assert_eq!(
                &bytes[8..bytes.len() - 8],
                &postcard::to_stdvec(&b).unwrap()[..]
            );
            assert_eq!(b.to_bytes_interruptible(&NEVER).unwrap(), bytes);
            let mut c = Batch::from_bytes(&bytes, &NEVER).unwrap();
            assert_eq!(
                (c.to_bytes(), c.params(), c.autoreset()),
                (bytes, b.params(), autoreset)
            );
            let (mut o2, mut f2, mut out2) = (obs.clone(), fo.clone(), out.clone());
            for step in 0..30 {
                let act = random_actions(&mut rng, n * a, 1.0);
                b.step(&act, &mut obs, &mut fo, &mut out, &NEVER).unwrap();
                c.step(&act, &mut o2, &mut f2, &mut out2, &NEVER).unwrap();
                assert_eq!(
                    (bits32(&obs), bits32(&fo)),
                    (bits32(&o2), bits32(&f2)),
                    "{step}"
                );
                assert_eq!(outs(&out), outs(&out2), "{mode:?} step {step}");
            }
        }
    }
    // Every truncation and every single-byte change is an error, never a panic.
    let b = Batch::new(
        short_random(ActionMode::Gains),
        2,
        0,
        Autoreset::NextStep,
        1,
        &NEVER,
    )
    .unwrap();
    let bytes = b.to_bytes();
    for len in (0..bytes.len()).step_by(7) {
        assert_invalid(Batch::from_bytes(&bytes[..len], &NEVER), "state");
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    for _ in 0..300 {
        let mut bad = bytes.clone();
        let i = rng.random_range(0..bad.len());
        bad[i] ^= 1 << rng.random_range(0..8);
        let msg = assert_invalid(Batch::from_bytes(&bad, &NEVER), "state");
        assert!(msg.len() < 300, "{msg}");
    }
    assert_invalid(Batch::from_bytes(&[0xff; 64], &NEVER), "state");
    // A wrong format version is named as such.
    let mut v = bytes.clone();
    v[4] = 99;
    assert!(assert_invalid(Batch::from_bytes(&v, &NEVER), "state").contains("version"));
}

// -- episode end ---------------------------------------------------------------------------------

/// Steps with `action` until the episode ends (at most `max` decisions), checking that
/// nothing reported is non-finite or out of bounds; returns the last info and the count.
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
        assert_info_finite(&info, what);
        if info.terminated || info.truncated {
            return (info, j + 1);
        }
    }
    panic!("{what}: no episode end in {max} decisions");
}

#[track_caller]
fn assert_diverged(p: &EnvParams, info: &StepInfo, env: &Env, what: &str) {
    assert!(
        info.diverged && info.terminated && !info.truncated,
        "{what}: {info:?}"
    );
    assert_eq!(info.terms[3], -p.reward.termination, "{what}");
    assert!(env.done());
}

#[test]
fn divergence_terminates_without_non_finite_values() {
    // Direct mode, full reverse surge force from the paper's 7 m/s.
    let p = params(ActionMode::Direct, json!({"scenario": "paper-line"}));
    let mut env = Env::new(&p, 0).unwrap();
    let (info, n) = run_until_done(&p, &mut env, &[-1.0, 0.0, 0.0], 50, "direct reverse");
    assert_diverged(&p, &info, &env, "direct reverse");
    assert!(n <= 5 && !env.closed_loop().state_valid());
    // u slightly above 0 and a strong reverse input.
    let o = plan(json!({"initial_state": [0, 0, 20, 0, 0.05, 0, 0, 0]}));
    for (mode, extra, action) in [
        (ActionMode::Direct, json!({}), vec![-1.0f32, 0.0, 0.0]),
        (
            ActionMode::Residual,
            json!({"residual_scale": 1e5}),
            vec![-1.0f32, 1.0, -1.0],
        ),
    ] {
        let p = params(mode, extra);
        let mut env = Env::new(&p, 1).unwrap();
        env.reset(&p, None, &o, None).unwrap();
        let what = format!("{mode:?} from u = 0.05");
        let (info, n) = run_until_done(&p, &mut env, &action, 10, &what);
        assert_diverged(&p, &info, &env, &what);
        assert!(
            n == 1 && info.t > 0.0 && info.t < 1.0,
            "{what}: t = {}",
            info.t
        );
    }
    // The largest allowed input scales and weights: whatever ends the episode, every
    // reported value is finite.
    let p = params(
        ActionMode::Direct,
        json!({"scenario": "paper-curve", "tau_max": 1e6, "w_effort": 1e3, "w_xe": 1e3, "w_termination": 1e6}),
    );
    let mut env = Env::new(&p, 0).unwrap();
    let (info, _) = run_until_done(&p, &mut env, &[1.0, 1.0, 1.0], 3000, "tau_max 1e6");
    assert!(info.terminated, "{info:?}");
    // An initial state outside the envelope ends the episode at its first decision.
    let p = params(ActionMode::Gains, json!({}));
    let mut env = Env::new(&p, 2).unwrap();
    let mut obs = vec![0.0f32; 34];
    env.reset(
        &p,
        None,
        &plan(json!({"initial_state": [0, 0, 20, 0, -0.1, 0, 0, 0]})),
        Some(&mut obs),
    )
    .unwrap();
    assert_obs_ok(&p, &obs, "u < 0 reset");
    assert!(env.first_sample().2);
    let (info, n) = run_until_done(&p, &mut env, &[0.0; 9], 3, "u < 0 start");
    assert_eq!((n, info.metrics), (1, uuv_gym::Metrics::default()));
    assert_diverged(&p, &info, &env, "u < 0 start");
    // In a batch the diverged env autoresets and keeps going.
    let p = params(ActionMode::Direct, json!({"max_episode_steps": 100}));
    let mut b = Batch::new(p, 2, 0, Autoreset::NextStep, 1, &NEVER).unwrap();
    let (mut obs, mut fo) = (vec![0.0f32; 50], vec![0.0f32; 50]);
    let mut out = vec![EnvOut::default(); 2];
    let mut ended = [false; 2];
    for _ in 0..20 {
        b.step(
            &[-1.0, 0.0, 0.0, -1.0, 0.0, 0.0],
            &mut obs,
            &mut fo,
            &mut out,
            &NEVER,
        )
        .unwrap();
        assert!(obs.iter().all(|x| x.is_finite()));
        for i in 0..2 {
            ended[i] |= out[i].ended && out[i].info.diverged;
            if out[i].was_reset {
                assert!(b.env(i).closed_loop().state_valid());
            }
        }
    }
    assert_eq!(ended, [true, true]);
}

#[test]
fn error_bounds_terminate() {
    // The paper's start is 200 m off the line and 20 m above the reference.
    let p = params(
        ActionMode::Residual,
        json!({"scenario": "paper-line", "max_cross_track": 150}),
    );
    let mut env = Env::new(&p, 0).unwrap();
    let (info, n) = run_until_done(&p, &mut env, &[0.0; 3], 10, "cross-track bound");
    assert!(n == 1 && info.terminated && !info.diverged && info.errors[1].abs() > 150.0);
    assert_eq!(info.terms[3], -100.0);
    let p = params(
        ActionMode::Gains,
        json!({"scenario": "paper-line", "max_depth_error": 15, "w_termination": 3}),
    );
    let mut env = Env::new(&p, 0).unwrap();
    let (info, n) = run_until_done(&p, &mut env, &[0.0; 9], 10, "depth bound");
    assert!(n == 1 && info.terminated && !info.diverged);
    assert_eq!(info.terms[3], -3.0);
}

#[test]
fn reward_terms() {
    let p = params(ActionMode::Gains, json!({"scenario": "paper-line"}));
    let mut env = Env::new(&p, 0).unwrap();
    let mut obs = vec![0.0f32; 34];
    let a = [0.5f32, -0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0];
    let info = env.step(&p, &a, &mut obs);
    let mean_sq = (0.25 + 0.25 + 1.0 + 1.0) / 9.0;
    assert!((info.terms[2] + 0.05 * mean_sq).abs() < 1e-15, "{info:?}");
    assert!(info.terms[0] < 0.0 && info.terms[1] < 0.0);
    // The previous action (clipped) is observed.
    assert_eq!(&obs[25..], &[0.5, -0.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    // Direct mode has no action term; the tracking term is the mean over the decision.
    let p = params(
        ActionMode::Direct,
        json!({"scenario": "paper-line", "w_xe": 0, "w_ze": 0, "w_ye": 1}),
    );
    let mut env = Env::new(&p, 0).unwrap();
    let mut obs = vec![0.0f32; 25];
    let info = env.step(&p, &[0.2, 0.0, 0.0], &mut obs);
    assert_eq!(info.terms[2], 0.0);
    assert!(
        (info.terms[0] + info.metrics.iae[1]).abs() < 1e-9,
        "{info:?}"
    );
    assert_eq!(&obs[OBS_BASE..], &[0.2, 0.0, 0.0]);
}

/// Steps `env` once with `action` and `cl` `hold` control periods as the docs describe
/// the mode; the loops must agree bitwise.
fn check_action(p: &EnvParams, env: &mut Env, cl: &mut uuv_gym::ClosedLoop, action: &[f32]) {
    let a: Vec<f64> = action
        .iter()
        .map(|x| (*x as f64).clamp(-1.0, 1.0))
        .collect();
    let input = match p.mode {
        ActionMode::Residual => Input::Residual(Tau::from_array(
            [0, 1, 2].map(|i| a[i] * p.residual_scale[i]),
        )),
        ActionMode::Direct => {
            Input::Direct(Tau::from_array([0, 1, 2].map(|i| a[i] * p.tau_max[i])))
        }
        ActionMode::Gains => {
            let mut gs = p.base.gains;
            for (j, name) in uuv_gym::env::SCHEDULED_GAINS.iter().enumerate() {
                gs.set(
                    name,
                    g(&p.base.gains, name) * uuv_gym::math::kernels::pow(p.gain_range, a[j]),
                )
                .unwrap();
            }
            cl.set_control_gains(&gs);
            Input::Residual(Tau::ZERO)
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
        "{action:?}"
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
            json!({"residual_scale": [1000, 500, 250]}),
        ),
        (ActionMode::Residual, json!({"tau_limits": [3e3, 2e3, 1e3]})),
        (ActionMode::Direct, json!({"tau_max": [3e3, 1e3, 2e3]})),
        (ActionMode::Gains, json!({"gain_range": 2})),
        (ActionMode::Gains, json!({})),
    ] {
        let mut args = extra;
        args["scenario"] = json!("paper-curve");
        let p = params(mode, args);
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
        json!({"gains": {"l_fu": 2.5, "l_v": 0.7}}),
    );
    let mut env = Env::new(&p, 0).unwrap();
    env.step(&p, &[1.0; 9], &mut [0.0f32; 34]);
    let gs = env.closed_loop().gains();
    assert_eq!((g(gs, "l_fu"), g(gs, "l_v"), g(gs, "l_u")), (2.5, 0.7, 1.0));
    assert_eq!((g(gs, "k_u"), g(gs, "k_x1")), (0.15 * 4.0, 1.2 * 4.0));
    assert_eq!(g(&Gains::paper(), "k_u"), 0.15);
}

#[test]
fn reset_into_invalid_state_observes_the_new_episode() {
    let p = params(ActionMode::Residual, json!({"scenario": "paper-line"}));
    let o = plan(json!({"initial_state": [0, 0, 20, 0, -0.1, 0, 0, 0]}));
    let (mut fresh, mut used) = (Env::new(&p, 0).unwrap(), Env::new(&p, 0).unwrap());
    let mut obs = vec![0.0f32; 28];
    for _ in 0..100 {
        used.step(&p, &[0.0; 3], &mut obs);
    }
    let (mut o1, mut o2) = (vec![0.0f32; 28], vec![0.0f32; 28]);
    fresh.reset(&p, Some(3), &o, Some(&mut o1)).unwrap();
    used.reset(&p, Some(3), &o, Some(&mut o2)).unwrap();
    let g = used.evaluation().sample.guidance;
    assert_eq!(
        ([g.xe, g.ye, g.ze], used.evaluation().sample.t),
        ([0.0; 3], 0.0)
    );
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
        (0..n)
            .map(|_| env.step(p, &[0.0; 3], &mut obs))
            .last()
            .unwrap()
            .saturated
    };
    let tight = params(
        ActionMode::Residual,
        json!({"tau_limits": [1, 1, 1], "w_termination": 0}),
    );
    assert_eq!(step_n(&tight, 3), 3 * tight.hold as u64);
    assert_eq!(step_n(&params(ActionMode::Residual, json!({})), 3), 0);
    let loose = params(
        ActionMode::Residual,
        json!({"scenario": "paper-line", "tau_limits": [1e6, 1e6, 1e6]}),
    );
    assert_eq!(step_n(&loose, 3), 0);
}

#[test]
fn max_obs_dim_is_the_largest_mode() {
    use uuv_gym::env::observation::{obs_dim, MAX_OBS_DIM};
    let dims = [ActionMode::Residual, ActionMode::Gains, ActionMode::Direct].map(obs_dim);
    assert_eq!(MAX_OBS_DIM, *dims.iter().max().unwrap());
}

#[test]
fn reset_takes_a_seed_or_none_per_env() {
    // Seeded envs restart their generator; `None` draws the env's next episode.
    let p = short_random(ActionMode::Residual);
    let (mut a, mut b) = (
        Batch::new(p, 2, 7, Autoreset::NextStep, 1, &NEVER).unwrap(),
        Batch::new(p, 2, 7, Autoreset::NextStep, 1, &NEVER).unwrap(),
    );
    let d = a.obs_dim();
    let (mut oa, mut ob) = (vec![0.0f32; 2 * d], vec![0.0f32; 2 * d]);
    a.reset(Some(&[Some(3), None]), None, &none(), &mut oa, &NEVER)
        .unwrap();
    b.reset(
        Some(&[Some(3), Some(3)]),
        Some(&[true, false]),
        &none(),
        &mut ob,
        &NEVER,
    )
    .unwrap();
    b.reset(None, Some(&[false, true]), &none(), &mut ob, &NEVER)
        .unwrap();
    assert_eq!(bits32(&oa), bits32(&ob));
}

#[test]
fn scheduled_gains_are_the_first_nine_gain_names() {
    // The gains mode scales `Gains::as_array()[..9]` by position.
    assert_eq!(
        uuv_gym::env::args::SCHEDULED_GAINS[..],
        uuv_gym::physics::params::GAIN_NAMES[..9]
    );
}

// -- memory ---------------------------------------------------------------------------------

#[test]
fn heap_parts_stay_within_the_estimate() {
    let p = params(ActionMode::Residual, json!({}));
    let b = Batch::new(p, 600, 3, Autoreset::NextStep, 1, &NEVER).unwrap();
    let heap: Vec<usize> = (0..b.len()).map(|i| b.env(i).heap_bytes()).collect();
    assert!(heap.iter().all(|h| *h <= Env::MAX_HEAP_BYTES));
    // Some envs hold a polyline or sinusoids, some nothing on the heap.
    assert!(heap.contains(&0) && heap.iter().any(|h| *h > 0));
    let per = std::mem::size_of::<Env>() + Env::MAX_HEAP_BYTES;
    assert!(uuv_gym::batch::limits::bytes_per_env() as usize > per);
}

/// A saved state whose checksum is right but whose payload is corrupted loads as an
/// error, or as a batch that steps without panicking (the invariant checks cover the
/// compact path and disturbance, whose indices and lengths could otherwise panic).
#[test]
fn corrupted_payloads_with_valid_checksums_never_panic() {
    fn fnv(bytes: &[u8]) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in bytes {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h
    }
    for (path, dist) in [
        ("polyline", "paper"),
        ("helix", "fourier"),
        ("sinusoid", "mixture"),
    ] {
        let p = params(
            ActionMode::Residual,
            json!({"path": path, "disturbance": dist, "max_episode_steps": 3}),
        );
        let b = Batch::new(p, 1, 5, Autoreset::SameStep, 1, &NEVER).unwrap();
        let bytes = b.to_bytes();
        let body = bytes.len() - 8;
        let (mut loaded, mut obs) = (0, vec![0.0f32; p.mode.obs_dim()]);
        for i in 8..body {
            for bit in [0, 3, 7] {
                let mut bad = bytes.clone();
                bad[i] ^= 1 << bit;
                let sum = fnv(&bad[..body]);
                bad[body..].copy_from_slice(&sum.to_le_bytes());
                if let Ok(mut c) = Batch::from_bytes(&bad, &NEVER) {
                    loaded += 1;
                    let (mut fo, mut out) = (obs.clone(), [EnvOut::default()]);
                    for _ in 0..4 {
                        let _ = c.step(&[0.5; 3], &mut obs, &mut fo, &mut out, &NEVER);
                    }
                }
            }
        }
        assert!(loaded > 0, "{path} {dist}");
    }
}
