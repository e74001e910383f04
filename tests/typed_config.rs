//! The typed configuration (`uuv_gym::config`): shapes (unknown names, types, bools are
//! not numbers, lengths), ranges from the one table with field paths in every message,
//! resource caps, bench suites, the exports, and property tests: random configurations
//! that are accepted never produce a non-finite observation, reward or info over a short
//! episode; rejected ones name the offending field; and episodes end exactly when the
//! closed loop leaves its validity envelope or the error bounds.

use proptest::prelude::*;
use serde_json::{json, Value};
use uuv_gym::batch::limits::{limits, MAX_ENVS};
use uuv_gym::config::{
    arg_docs, defaults, field_names, from_deserializer, from_str_name, keys, observation_layout,
    parse_suite, ranges, EnvArgs, ResetOptions, SimulateArgs, SuiteSpec, BOOL_FIELDS,
};
use uuv_gym::env::{ActionMode, Env, EnvParams, StepInfo};
use uuv_gym::mission::paper::PAPER_DURATION;
use uuv_gym::CoreError;

const MODES: [ActionMode; 3] = [ActionMode::Residual, ActionMode::Gains, ActionMode::Direct];

fn named(e: &CoreError) -> String {
    match e {
        CoreError::InvalidParameter { name, .. } => name.clone(),
        CoreError::Config { path, .. } => path.clone(),
        CoreError::Shape { name, .. } => name.clone(),
    }
}

fn env_args(v: Value) -> Result<EnvParams, CoreError> {
    from_deserializer::<EnvArgs, _>("argument", v).and_then(|a| a.params(ActionMode::Residual))
}

fn reset_options(v: Value) -> Result<uuv_gym::env::ResetPlan, CoreError> {
    from_deserializer::<ResetOptions, _>("options", v).and_then(|o| o.plan())
}

fn simulate_args(v: Value) -> Result<(uuv_gym::LoopConfig, f64, bool), CoreError> {
    from_deserializer::<SimulateArgs, _>("argument", v).and_then(|a| a.loop_config())
}

#[track_caller]
fn rejects<T: std::fmt::Debug>(r: Result<T, CoreError>, name: &str, v: &Value) -> String {
    let e = r.expect_err(&format!("accepted {v}"));
    assert_eq!(named(&e), name, "{v}: {e}");
    let msg = e.to_string();
    assert!(msg.starts_with(&format!("invalid {name}")), "{msg}");
    assert!(msg.len() < 1200, "{msg}");
    msg
}

#[test]
fn env_arguments_are_rejected_with_their_field_path() {
    let cases = [
        // Shapes: unknown names, bools are not numbers, types, lengths, ints that fit.
        (json!({"max_steps": 10}), "max_steps"),
        (json!({"dt": true}), "dt"),
        (json!({"dt": "0.1"}), "dt"),
        (json!({"n_sub": 2.0}), "n_sub"),
        (json!({"n_sub": 0}), "n_sub"),
        (json!({"n_sub": 1001}), "n_sub"),
        (json!({"n_sub": 1u64 << 40}), "n_sub"),
        (json!({"max_episode_steps": 0}), "max_episode_steps"),
        (json!({"max_episode_steps": u64::MAX}), "max_episode_steps"),
        (json!({"num_envs": 10_000_000}), "num_envs"),
        (json!({"num_envs": 0}), "num_envs"),
        (json!({"num_threads": 4096}), "num_threads"),
        (json!({"gains": [1.0]}), "gains"),
        (json!({"gains": {"k_q": 1}}), "gains"),
        (json!({"gains": {"k_u": true}}), "gains.k_u"),
        (json!({"tau_limits": 5.0}), "tau_limits"),
        (json!({"tau_limits": [1, 2]}), "tau_limits"),
        (json!({"opsmc_weights": [1, 2, 3, 4]}), "opsmc_weights"),
        (json!({"residual_scale": [1, 2]}), "residual_scale"),
        (json!({"residual_scale": "big"}), "residual_scale"),
        (json!({"speed_range": 1.0}), "speed_range"),
        (json!({"speed_range": [7, 3]}), "speed_range"),
        (json!({"disturbance_scale": [2, 1]}), "disturbance_scale"),
        (json!({"path": "spiral"}), "path"),
        (json!({"path": []}), "path"),
        (json!({"path": ["helix", 3]}), "path[1]"),
        (
            json!({"path": {"type": "helix", "radius": 1, "omega": 1}}),
            "path",
        ),
        (json!({"disturbance": "wind"}), "disturbance"),
        (json!({"scenario": "paper"}), "scenario"),
        (json!({"baseline": "pid"}), "baseline"),
        (json!({"guidance": "los"}), "guidance"),
        (json!({"derivative": "spline"}), "derivative"),
        (json!({"observer_gains": "big"}), "observer_gains"),
        (json!({"render_mode": "ascii"}), "render_mode"),
        (json!({"autoreset_mode": "sometimes"}), "autoreset_mode"),
        (json!({"decision_period": 0.15}), "decision_period"),
        (json!({"decision_period": 1e5}), "decision_period"),
        (
            json!({"decision_period": 0.3, "dt": 0.2}),
            "decision_period",
        ),
        // The issue's findings: accepted before, non-finite outputs.
        (json!({"tau_max": 1e308, "w_effort": 0}), "tau_max[0]"),
        (json!({"speed_range": [1e308, 1e308]}), "speed_range[0]"),
        (json!({"w_xe": 1e308}), "w_xe"),
        (json!({"residual_scale": 1e308}), "residual_scale[0]"),
        (json!({"gain_range": 1e308}), "gain_range"),
        (json!({"gain_range": 1.0}), "gain_range"),
        (json!({"max_cross_offset": 1e308}), "max_cross_offset"),
        (json!({"max_along_offset": -1}), "max_along_offset"),
        (json!({"gains": {"k_u": 1e308}}), "gains.k_u"),
        (json!({"opsmc_weights": [1e308, 1, 1]}), "opsmc_weights[0]"),
        (json!({"opsmc_weights": [1, 0, 1]}), "opsmc_weights[1]"),
        (json!({"perturbation": 1.0}), "perturbation"),
        (json!({"max_cross_track": 0}), "max_cross_track"),
        (json!({"speed_range": [3, 30]}), "speed_range[1]"),
    ];
    for (v, name) in cases {
        rejects(env_args(v.clone()), name, &v);
    }
    // Messages list what is allowed.
    let v = json!({"foo": 1});
    let msg = rejects(env_args(v.clone()), "foo", &v);
    for name in field_names::<EnvArgs>() {
        assert!(msg.contains(name), "{msg} does not list {name}");
    }
    let v = json!({"path": "spiral"});
    let msg = rejects(env_args(v.clone()), "path", &v);
    for name in ["mix", "paper-line", "polyline", "helix"] {
        assert!(msg.contains(name), "{msg}");
    }
    let v = json!({"gains": {"k_u": 1e308}});
    let msg = rejects(env_args(v.clone()), "gains.k_u", &v);
    assert!(msg.contains("1e308") && msg.contains("[0, 100]"), "{msg}");
    // Values are cut to about 80 characters.
    let long = "x".repeat(100_000);
    for v in [
        json!({"scenario": long}),
        json!({ long.clone(): 1 }),
        json!({"gains": { long.clone(): 1 }}),
    ] {
        let msg = env_args(v).unwrap_err().to_string();
        assert!(
            msg.len() < 1200 && msg.contains("..."),
            "{} chars",
            msg.len()
        );
    }
    // Accepted edge values.
    for v in [
        json!({"gain_range": 1.01, "n_sub": 1000, "num_envs": MAX_ENVS, "speed_range": [0, 25]}),
        json!({"residual_scale": 5, "tau_max": [1, 2, 3], "tau_limits": null, "gains": null}),
        json!({"path": ["helix", "helix"], "disturbance": "mix", "render_mode": "rgb_array"}),
        json!({"autoreset_mode": "same-step", "num_threads": 1024}),
    ] {
        env_args(v.clone()).unwrap_or_else(|e| panic!("{v}: {e}"));
    }
}

#[test]
fn reset_options_are_rejected_with_their_field_path() {
    let path = |v: Value| json!({ "path": v });
    let dist = |v: Value| json!({ "disturbance": v });
    let wp = json!([[0, 0, 0], [100, 0, 0]]);
    let cases = [
        (json!({"seed": 1}), "seed"),
        (json!({"scenario": "paper"}), "scenario"),
        (path(json!({"type": "spiral"})), "path.type"),
        (path(json!({"radius": 1})), "path"),
        (path(json!({"type": "helix", "omega": 0.01})), "path"),
        (
            path(json!({"type": "helix", "radius": 500, "omega": 0.01, "height": 1})),
            "path.height",
        ),
        (
            path(json!({"type": "paper-line", "speed": 1})),
            "path.speed",
        ),
        (
            path(json!({"type": "helix", "radius": 500, "omega": 0})),
            "path.omega",
        ),
        (
            path(json!({"type": "helix", "radius": 100, "omega": 1e300})),
            "path.omega",
        ),
        (
            path(json!({"type": "helix", "radius": 1e5, "omega": 0.5})),
            "path.omega",
        ),
        (
            path(json!({"type": "sinusoid", "speed": 1e308, "amp": 1, "omega": 0.01})),
            "path.speed",
        ),
        (
            path(json!({"type": "sinusoid", "speed": 3, "amp": 1000, "omega": 0.1})),
            "path",
        ),
        (
            path(json!({"type": "sinusoid", "speed": 3, "amp": 1, "omega": 0.1, "p0": [0, 0]})),
            "path.p0",
        ),
        (
            path(json!({"type": "polyline", "waypoints": [[0, 0, 0]], "speeds": 1})),
            "path.waypoints",
        ),
        (
            path(json!({"type": "polyline", "waypoints": [[0, 0, 0], [0, 0, 0]], "speeds": 1})),
            "path.waypoints",
        ),
        (
            path(json!({"type": "polyline", "waypoints": [[0, 0, 0], [0, 0, 50]], "speeds": 1})),
            "path",
        ),
        (
            path(json!({"type": "polyline", "waypoints": wp, "speeds": [1, 2]})),
            "path.speeds",
        ),
        (
            path(json!({"type": "polyline", "waypoints": wp, "speeds": 0})),
            "path.speeds[0]",
        ),
        (
            path(json!({"type": "polyline", "waypoints": [[0, 1e308, 0], [1, 0, 0]], "speeds": 1})),
            "path.waypoints[0][1]",
        ),
        (
            path(json!({"type": "polyline", "waypoints": [[0, 0], [1, 0]], "speeds": 1})),
            "path.waypoints[0]",
        ),
        (dist(json!({"type": "wind"})), "disturbance.type"),
        (dist(json!({})), "disturbance"),
        (
            dist(json!({"type": "none", "scale": 1})),
            "disturbance.scale",
        ),
        (
            dist(json!({"type": "paper", "phases": [0, 0, 0, 0]})),
            "disturbance.phases",
        ),
        (
            dist(json!({"type": "paper", "scale": 1e308})),
            "disturbance.scale",
        ),
        (
            dist(json!({"type": "fourier", "terms": [[4, 0.1, 1, 1]]})),
            "disturbance.terms[0]",
        ),
        (
            dist(json!({"type": "fourier", "terms": [[1.5, 0.1, 1, 1]]})),
            "disturbance.terms[0]",
        ),
        (
            dist(json!({"type": "fourier", "terms": [[0, 0.1, 1e308, 1]]})),
            "disturbance.terms[0][0]",
        ),
        (
            dist(json!({"type": "gauss-markov", "sigma": [-1, 0, 0, 0], "tau": [1, 1, 1, 1]})),
            "disturbance.sigma[0]",
        ),
        (
            dist(json!({"type": "gauss-markov", "sigma": [1, 1, 1, 1], "tau": [1, 0, 1, 1]})),
            "disturbance.tau[1]",
        ),
        (
            dist(json!({"type": "steps", "amplitude": [1, 1, 1], "mean_interval": 10})),
            "disturbance.amplitude",
        ),
        (
            dist(json!({"type": "steps", "amplitude": [1, 1, 1, 1], "mean_interval": 0})),
            "disturbance.mean_interval",
        ),
        (json!({"perturbation": 1.0}), "perturbation"),
        (json!({"perturbation": true}), "perturbation"),
        (json!({"perturbation": [0.1]}), "perturbation"),
        (json!({"perturbation": {"X_foo": 0.1}}), "perturbation"),
        (
            json!({"perturbation": {"X_udot": -1}}),
            "perturbation.X_udot",
        ),
        (json!({"perturbation": {"W": 1e308}}), "perturbation.W"),
        (
            json!({"initial_state": [0, 0, 0, 0, 1e200, 0, 0, 0]}),
            "initial_state[4]",
        ),
        (
            json!({"initial_state": [1e308, 0, 0, 0, 1, 0, 0, 0]}),
            "initial_state[0]",
        ),
        (
            json!({"initial_state": [0, 0, 0, 0, 0, 0, 0]}),
            "initial_state",
        ),
        (json!({"initial_state": "origin"}), "initial_state"),
        (json!({"reset_mask": [1, 0]}), "reset_mask[0]"),
    ];
    for (v, name) in cases {
        rejects(reset_options(v.clone()), name, &v);
    }
    let thirteen: Vec<Value> = (0..13)
        .map(|j| json!([0, 0.01 * (j + 1) as f64, 1, 0]))
        .collect();
    let v = dist(json!({"type": "fourier", "terms": thirteen}));
    rejects(reset_options(v.clone()), "disturbance.terms[12]", &v);
}

#[test]
fn simulate_arguments_and_the_recorded_sample_cap() {
    let cases = [
        (json!({"scenario": "paper"}), "scenario"),
        (json!({"controller": "pid"}), "controller"),
        (json!({"t_final": 3000.0 / 9.9e9}), "t_final"),
        (json!({"dt": 3000.0 / 9.9e9}), "dt"),
        (json!({"dt": 1e-4}), "t_final"),
        (json!({"t_final": 1e300}), "t_final"),
        (json!({"t_final": -1}), "t_final"),
        (json!({"n_sub": 1_000_000}), "n_sub"),
        (json!({"record": 1}), "record"),
        (json!({"gains": {"k_u": 1e308}}), "gains.k_u"),
        (
            json!({"opsmc_weights": [1e308, 1e308, 1e308]}),
            "opsmc_weights[0]",
        ),
        (
            json!({"initial_state": [0, 0, 0, 0, 1e200, 0, 0, 0]}),
            "initial_state[4]",
        ),
        (json!({"perturbation": {"W": 0.1, "Q": 1}}), "perturbation"),
        (json!({"disturbance": "wind"}), "disturbance"),
        (json!({"tau_limits": [1, 2]}), "tau_limits"),
    ];
    for (v, name) in cases {
        rejects(simulate_args(v.clone()), name, &v);
    }
    let v = json!({"dt": 1e-4});
    let msg = rejects(simulate_args(v.clone()), "t_final", &v);
    assert!(msg.contains("GiB") && msg.contains("record"), "{msg}");
    // Unrecorded runs may be longer; the paper default is PAPER_DURATION.
    simulate_args(json!({"dt": 1e-4, "record": false})).unwrap();
    let (cfg, t, record) =
        simulate_args(json!({"scenario": "paper-curve", "controller": "smc"})).unwrap();
    assert_eq!((t, record, cfg.dt), (PAPER_DURATION, true, 0.1));
    assert_eq!(
        cfg,
        uuv_gym::LoopConfig::paper(
            uuv_gym::Scenario::PaperCurve,
            uuv_gym::control::smc::ControllerKind::Smc
        )
    );
}

fn example_suite() -> Value {
    json!({
        "name": "example",
        "description": "as baselines/suites/example.toml",
        "group": [
            {"name": "nominal", "episodes": 20, "seed": 100, "duration": 600,
             "env": {"path": ["helix", "sinusoid"], "disturbance": ["gauss-markov", "steps"],
                     "disturbance_scale": [0.5, 1.5], "perturbation": 0.0}},
            {"name": "limited", "episodes": 20, "seed": 100, "duration": 600,
             "env": {"path": ["helix", "sinusoid"], "disturbance": ["gauss-markov", "steps"],
                     "perturbation": 0.1, "tau_limits": [1.5e4, 1.5e4, 2e4], "max_cross_offset": 20.0}},
        ]
    })
}

#[test]
fn suites_resolve_and_reject_with_group_paths() {
    let s = parse_suite(example_suite()).unwrap();
    assert_eq!(s.group.len(), 2);
    assert_eq!(s.group[1].env.max_cross_offset, 20.0);
    assert_eq!(
        s.group[0].env.speed_range,
        vec![3.0, 7.0],
        "defaults filled"
    );
    // The resolved suite serialises with the same keys and parses again to itself.
    let again: SuiteSpec = serde_json::from_value(serde_json::to_value(&s).unwrap()).unwrap();
    assert_eq!(again, s);
    let v = serde_json::to_value(&s).unwrap();
    assert_eq!(v["group"][0]["env"]["path"], json!(["helix", "sinusoid"]));
    assert_eq!(v["group"][0]["env"]["disturbance_scale"], json!([0.5, 1.5]));
    // A group without env or seed or duration takes the defaults.
    let s = parse_suite(json!({"name": "x", "group": [{"name": "a", "episodes": 1}]})).unwrap();
    assert_eq!((s.group[0].seed, s.group[0].duration), (0, PAPER_DURATION));
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = example_suite();
        f(&mut v);
        v
    };
    let cases: Vec<(Value, &str)> = vec![
        (
            with(&|v| v["group"][1]["env"]["perturbation"] = json!(2)),
            "group[1].env.perturbation",
        ),
        (
            with(&|v| v["group"][1]["env"]["w_xe"] = json!(1)),
            "group[1].env.w_xe",
        ),
        (
            with(&|v| v["group"][0]["env"]["path"] = json!("spiral")),
            "group[0].env.path",
        ),
        (
            with(&|v| v["group"][0]["episodes"] = json!(10_000_000)),
            "group[0].episodes",
        ),
        (
            with(&|v| v["group"][0]["episodes"] = json!(0)),
            "group[0].episodes",
        ),
        (
            with(&|v| v["group"][0]["episodes"] = json!(-1)),
            "group[0].episodes",
        ),
        (
            with(&|v| v["group"][1]["duration"] = json!(1e12)),
            "group[1].duration",
        ),
        (
            with(&|v| v["group"][1]["duration"] = json!(15)),
            "group[1].duration",
        ),
        (
            with(&|v| v["group"][1]["name"] = json!("nominal")),
            "group[1].name",
        ),
        (
            with(&|v| v["group"][1]["name"] = json!("a b")),
            "group[1].name",
        ),
        (
            with(&|v| v["group"][0]["extra"] = json!(1)),
            "group[0].extra",
        ),
        (with(&|v| v["other"] = json!(1)), "other"),
        (with(&|v| v["group"] = json!([])), "group"),
        (json!({"group": []}), "suite"),
    ];
    for (v, name) in cases {
        rejects(parse_suite(v.clone()), name, &v);
    }
    // Episodes x duration over the whole suite.
    let many: Vec<Value> = (0..4)
        .map(|i| json!({"name": format!("g{i}"), "episodes": 500_000, "duration": 10}))
        .collect();
    let v = json!({"name": "big", "group": many});
    rejects(parse_suite(v.clone()), "group[2].episodes", &v);
    let long: Vec<Value> = (0..2)
        .map(|i| json!({"name": format!("g{i}"), "episodes": 1000, "duration": 1e6}))
        .collect();
    let v = json!({"name": "long", "group": long});
    rejects(parse_suite(v.clone()), "group[1].episodes", &v);
}

#[test]
fn suites_keep_the_bench_rules() {
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = example_suite();
        f(&mut v);
        v
    };
    let msg = |v: Value| parse_suite(v).unwrap_err().to_string();
    // Paper-scenario groups run exactly PAPER_DURATION.
    let v = with(&|v| v["group"][0]["env"] = json!({"scenario": "paper-line"}));
    assert_eq!(
        msg(v),
        "invalid group[0].duration: got 600; allowed: 3000 (the paper scenarios always run 3000 s)"
    );
    let v = with(&|v| {
        v["group"][0]["env"] = json!({"scenario": "paper-curve"});
        v["group"][0]["duration"] = json!(PAPER_DURATION);
    });
    parse_suite(v).unwrap();
    // Names: letters, digits and _.- starting with a letter or digit; the suite's too.
    for bad in ["-a", "", "a/b"] {
        let v = with(&|v| v["group"][0]["name"] = json!(bad));
        assert!(msg(v).starts_with("invalid group[0].name: got "));
    }
    let v = with(&|v| v["name"] = json!("my suite"));
    assert!(msg(v).starts_with(r#"invalid name: got "my suite"; allowed: 1 to 64 letters"#));
    let v = with(&|v| v["group"][1]["name"] = json!("nominal"));
    assert!(msg(v).starts_with(r#"invalid group[1].name: got "nominal"; allowed: a name no other"#));
    // Seeds of every episode fit 64 bits.
    let v = with(&|v| v["group"][0]["seed"] = json!(u64::MAX - 5));
    assert!(msg(v).starts_with("invalid group[0].seed: got 18446744073709551610; allowed: "));
    // Results memory: the cap falls with the number of result rows.
    let v = with(&|v| v["group"][0]["episodes"] = json!(1_000_000));
    let one = uuv_gym::config::parse_suite_for(v.clone(), 1);
    assert!(one.is_err(), "1e6 + 20 episodes in the suite");
    let v = with(&|v| v["group"][0]["episodes"] = json!(400_000));
    uuv_gym::config::parse_suite_for(v.clone(), 1).unwrap();
    let e = uuv_gym::config::parse_suite_for(v, 20)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("invalid group[0].episodes: got 400000 (results of about 8.9 GiB for 20 rows); allowed: an integer from 1 to 357913"),
        "{e}"
    );
}

#[test]
fn type_mismatches_show_the_value_and_the_fields_range() {
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = example_suite();
        f(&mut v);
        v
    };
    let msg = |v: Value| parse_suite(v).unwrap_err().to_string();
    let v = with(&|v| v["group"][0]["episodes"] = json!("two"));
    assert_eq!(
        msg(v),
        r#"invalid group[0].episodes: got "two"; allowed: an integer from 1 to 1000000"#
    );
    let v = with(&|v| v["group"][1]["env"]["perturbation"] = json!("x"));
    assert_eq!(
        msg(v),
        r#"invalid group[1].env.perturbation: got "x"; allowed: a finite number in [0, 0.9] (maximum relative delta p)"#
    );
    let v = with(&|v| v["group"][0]["seed"] = json!(1.5));
    assert_eq!(
        msg(v),
        "invalid group[0].seed: got 1.5; allowed: an integer from 0 to 18446744073709551615"
    );
    // A long string is cut.
    let v = with(&|v| v["group"][0]["duration"] = json!("y".repeat(500)));
    let m = msg(v);
    assert!(
        m.starts_with(r#"invalid group[0].duration: got "yyy"#),
        "{m}"
    );
    assert!(
        m.ends_with("allowed: a finite number in [10, 1000000] s (a whole multiple of 10 s)"),
        "{m}"
    );
    assert!(m.len() < 250, "{m}");
    // Deserializers whose own message carries no expected type (pythonize's) get the
    // field's range too.
    assert_eq!(
        uuv_gym::config::field_allowed("group[3].episodes").as_deref(),
        Some("an integer from 1 to 1000000")
    );
    assert_eq!(
        uuv_gym::config::field_allowed("path.speed").as_deref(),
        Some("a finite number in [0.01, 25] m/s (sinusoid: speed > |amp * omega|)")
    );
    assert_eq!(
        uuv_gym::config::field_allowed("gains.l_u").as_deref(),
        Some("a finite number in [0, 20] 1/s, 1/s^2 (observer gains l_u ... l_fr (RK4 stability))")
    );
    assert_eq!(uuv_gym::config::field_allowed("baseline"), None);
    // simulate and env arguments too.
    let v = json!({"n_sub": "four"});
    let e = env_args(v).unwrap_err().to_string();
    assert_eq!(
        e,
        r#"invalid n_sub: got "four"; allowed: an integer from 1 to 1000"#
    );
}

#[test]
fn exports_are_declared_once() {
    let d = serde_json::to_value(defaults()).unwrap();
    assert_eq!(d["paper_duration"], json!(PAPER_DURATION));
    // The defaults are valid arguments that give the defaults back.
    let env: EnvArgs = serde_json::from_value(d["env"].clone()).unwrap();
    assert_eq!(env, EnvArgs::default());
    let sim: SimulateArgs = serde_json::from_value(d["simulate"].clone()).unwrap();
    assert_eq!(sim, SimulateArgs::default());
    let obj = d["env"].as_object().unwrap();
    assert_eq!(obj.keys().count(), field_names::<EnvArgs>().len());
    assert_eq!(d["env"]["path"], json!("mix"));
    assert_eq!(d["env"]["tau_limits"], Value::Null);
    assert_eq!(d["simulate"]["opsmc_weights"], json!([1.0, 0.2, 0.002]));
    let k = serde_json::to_value(keys()).unwrap();
    assert_eq!(k["metrics"].as_array().unwrap().len(), 6);
    assert_eq!(k["reward_terms"][0], json!("reward_tracking"));
    let l = serde_json::to_value(limits()).unwrap();
    for key in [
        "max_envs",
        "max_recorded_samples",
        "max_episodes",
        "max_episode_steps",
        "max_n_sub",
    ] {
        assert!(l[key].as_u64().unwrap() > 0, "{key}");
    }
    // Caps fit a 24-GiB machine.
    let lim = limits();
    assert!((lim.max_envs * lim.bytes_per_env) as f64 <= 8.0 * 1024f64.powi(3));
    assert!((lim.max_recorded_samples * lim.bytes_per_sample) as f64 <= 8.0 * 1024f64.powi(3));
    for r in ranges() {
        assert!(
            r.min.is_finite() && r.max.is_finite() && r.min < r.max,
            "{r:?}"
        );
    }
    assert!(!ranges().is_empty());
    for mode in ["residual", "gains", "direct"] {
        let l = observation_layout(mode).unwrap();
        let m = from_str_name::<ActionMode>("mode", mode).unwrap();
        assert_eq!(l.len(), m.obs_dim());
        assert!(l
            .iter()
            .all(|e| e.scale > 0.0 && e.low < e.high && !e.name.is_empty()));
    }
    assert_eq!(named(&observation_layout("fast").unwrap_err()), "mode");
}

/// Each env argument is declared once: its doc and its range row come from the same
/// declaration as the field, in the field order serde derives.
#[test]
fn env_arguments_document_and_bound_themselves() {
    let names: Vec<&str> = EnvArgs::DOCS.iter().map(|d| d.name).collect();
    assert_eq!(names, field_names::<EnvArgs>());
    assert!(EnvArgs::DOCS
        .iter()
        .all(|d| !d.kind.is_empty() && !d.doc.is_empty()));
    assert_eq!(arg_docs(), EnvArgs::DOCS);
    for r in EnvArgs::RANGES {
        assert!(names.contains(&r.field), "{r:?}");
        assert_eq!(ranges().iter().filter(|x| x.field == r.field).count(), 1);
    }
    // The bool fields are fields of the argument sets.
    let sets = [field_names::<SimulateArgs>(), field_names::<ResetOptions>()];
    for f in BOOL_FIELDS {
        assert!(sets.iter().any(|s| s.contains(&f)), "{f}");
    }
    let mut fields: Vec<&str> = ranges().iter().map(|r| r.field).collect();
    fields.sort_unstable();
    fields.dedup();
    assert_eq!(fields.len(), ranges().len(), "a field with two rows");
    // Every exported choice name parses as that choice.
    let k = serde_json::to_value(keys()).unwrap();
    assert_eq!(k["controllers"], json!(["smc", "smc_do", "opsmc_do"]));
    assert_eq!(k["scenarios"], json!(["paper-line", "paper-curve"]));
    for name in k["env_scenarios"].as_array().unwrap() {
        let args = json!({ "scenario": name });
        assert!(serde_json::from_value::<EnvArgs>(args).is_ok(), "{name}");
    }
    for name in k["autoreset_modes"].as_array().unwrap() {
        let args = json!({ "autoreset_mode": name });
        assert!(serde_json::from_value::<EnvArgs>(args).is_ok(), "{name}");
    }
}

// -- property tests ----------------------------------------------------------------------------

/// A value for a field of the range table: mostly inside, sometimes an extreme.
fn value_for(key: &'static str) -> impl Strategy<Value = (f64, bool)> {
    let r = ranges().iter().find(|r| r.field == key).copied().unwrap();
    prop_oneof![
        12 => (r.min..=r.max).prop_map(|x| (x, true)),
        1 => Just((r.min, true)),
        1 => Just((r.max, true)),
        1 => prop::sample::select(vec![
            f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e308, -1e308, 1e200,
            r.max * 2.0 + 1.0, r.min - 1.0 - r.min.abs(),
        ])
        .prop_map(|x| (x, false)),
    ]
}

const SCALARS: [&str; 14] = [
    "gain_range",
    "perturbation",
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
    "max_cross_track",
    "max_depth_error",
];

fn set(a: &mut EnvArgs, key: &str, x: f64) {
    match key {
        "gain_range" => a.gain_range = x,
        "perturbation" => a.perturbation = x,
        "max_along_offset" => a.max_along_offset = x,
        "max_cross_offset" => a.max_cross_offset = x,
        "max_depth_offset" => a.max_depth_offset = x,
        "max_heading_error" => a.max_heading_error = x,
        "w_xe" => a.w_xe = x,
        "w_ye" => a.w_ye = x,
        "w_ze" => a.w_ze = x,
        "w_effort" => a.w_effort = x,
        "w_action" => a.w_action = x,
        "w_termination" => a.w_termination = x,
        "max_cross_track" => a.max_cross_track = x,
        "max_depth_error" => a.max_depth_error = x,
        _ => unreachable!(),
    }
}

#[derive(Debug, Clone)]
struct Case {
    mode: usize,
    scalars: Vec<(usize, (f64, bool))>,
    speed: [(f64, bool); 2],
    scales: [(f64, bool); 3],
    tau_max: (f64, bool),
    residual: (f64, bool),
    gain: (usize, (f64, bool)),
    opsmc: (f64, bool),
    limits: Option<(f64, bool)>,
    seed: u64,
}

fn case() -> impl Strategy<Value = Case> {
    (
        0..3usize,
        prop::collection::vec(
            (0..SCALARS.len()).prop_flat_map(|i| (Just(i), value_for(SCALARS[i]))),
            0..5,
        ),
        [value_for("speed_range"), value_for("speed_range")],
        [
            value_for("disturbance_scale"),
            value_for("disturbance_scale"),
            value_for("gains.k_*"),
        ],
        value_for("tau_max"),
        value_for("residual_scale"),
        (0..9usize, value_for("gains.k_*")),
        value_for("opsmc_weights"),
        prop::option::of(value_for("tau_limits")),
        any::<u64>(),
    )
        .prop_map(
            |(mode, scalars, speed, scales, tau_max, residual, gain, opsmc, limits, seed)| Case {
                mode,
                scalars,
                speed,
                scales,
                tau_max,
                residual,
                gain,
                opsmc,
                limits,
                seed,
            },
        )
}

/// Runs a short episode of random actions; asserts nothing reported is non-finite.
fn short_episode(
    p: &EnvParams,
    seed: u64,
    plan: &uuv_gym::env::ResetPlan,
) -> Result<(), TestCaseError> {
    let mut env = Env::new(p, seed).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let mut obs = vec![0.0f32; p.mode.obs_dim()];
    env.reset(p, Some(seed), plan, Some(&mut obs))
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    let (lo, hi) = p.obs_bounds();
    let mut x = seed | 1;
    for _ in 0..25 {
        let a: Vec<f32> = (0..p.mode.act_dim())
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                ((x >> 40) as f32 / (1u64 << 24) as f32) * 3.0 - 1.5
            })
            .collect();
        let i: StepInfo = env.step(p, &a, &mut obs);
        let vals = [i.reward, i.t]
            .into_iter()
            .chain(i.terms)
            .chain(i.errors)
            .chain(i.metrics.iae)
            .chain(i.metrics.isv);
        for v in vals {
            prop_assert!(v.is_finite(), "non-finite info {:?}", i);
        }
        for (k, o) in obs.iter().enumerate() {
            prop_assert!(
                o.is_finite() && *o >= lo[k] && *o <= hi[k],
                "obs[{}] = {}",
                k,
                o
            );
        }
        prop_assert!(!i.diverged || i.terminated);
        if !i.terminated {
            prop_assert!(
                env.closed_loop().state_valid(),
                "running outside the envelope"
            );
        }
        if i.terminated || i.truncated {
            break;
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 192, failure_persistence: None, rng_algorithm: prop::test_runner::RngAlgorithm::ChaCha, rng_seed: prop::test_runner::RngSeed::Fixed(0x5eed_0007), ..ProptestConfig::default() })]

    /// Random constructor arguments: accepted ones never give a non-finite output over a
    /// short episode; rejected ones name a field that got an out-of-range value.
    #[test]
    fn env_arguments_accepted_are_finite_rejected_are_named(c in case()) {
        let mut a = EnvArgs { max_episode_steps: 25, ..EnvArgs::default() };
        let mut bad: Vec<String> = Vec::new();
        let mut mark = |ok: bool, name: String| if !ok { bad.push(name) };
        // A field drawn twice keeps its last value.
        let mut last = std::collections::BTreeMap::new();
        for (i, v) in &c.scalars {
            last.insert(*i, *v);
        }
        for (i, (x, ok)) in last {
            set(&mut a, SCALARS[i], x);
            mark(ok, SCALARS[i].to_string());
        }
        a.speed_range = vec![c.speed[0].0.min(c.speed[1].0), c.speed[0].0.max(c.speed[1].0)];
        mark(c.speed[0].1, "speed_range[0]".into());
        mark(c.speed[1].1, "speed_range[1]".into());
        a.disturbance_scale = vec![c.scales[0].0.min(c.scales[1].0), c.scales[0].0.max(c.scales[1].0)];
        mark(c.scales[0].1, "disturbance_scale[0]".into());
        mark(c.scales[1].1, "disturbance_scale[1]".into());
        a.tau_max = uuv_gym::config::Numbers(vec![c.tau_max.0]);
        mark(c.tau_max.1, "tau_max[0]".into());
        a.residual_scale = uuv_gym::config::Numbers(vec![c.residual.0, 1000.0, 1000.0]);
        mark(c.residual.1, "residual_scale[0]".into());
        let gname = uuv_gym::physics::params::GAIN_NAMES[c.gain.0];
        a.gains = Some([(gname.to_string(), c.gain.1 .0)].into());
        mark(c.gain.1 .1, format!("gains.{gname}"));
        a.opsmc_weights = vec![c.opsmc.0, 0.2, 0.002];
        mark(c.opsmc.1, "opsmc_weights[0]".into());
        if let Some((x, ok)) = c.limits {
            a.tau_limits = Some(vec![x, 1e4, 1e4]);
            mark(ok, "tau_limits[0]".into());
        }
        // NaN in a pair makes min/max pick the other: only the sorted pair's names count.
        let mode = MODES[c.mode];
        match a.params(mode) {
            Ok(p) => {
                prop_assert!(bad.iter().all(|b| b.starts_with("speed_range") || b.starts_with("disturbance_scale")), "accepted {:?}", bad);
                short_episode(&p, c.seed, &uuv_gym::env::ResetPlan::default())?;
            }
            Err(e) => {
                let n = named(&e);
                prop_assert!(bad.contains(&n) || n.starts_with("speed_range") || n.starts_with("disturbance_scale"), "{} not among {:?}", e, bad);
            }
        }
    }

    /// Random fixed paths and initial states through reset options.
    #[test]
    fn reset_options_accepted_are_finite(
        kind in 0..3usize,
        speed in value_for("path.speed"), amp in value_for("path.amp"), omega in value_for("path.omega"),
        radius in value_for("path.radius"), climb in value_for("path.climb"),
        u in value_for("initial_state.velocity"), r in value_for("initial_state.r"),
        pos in value_for("initial_state.position"), mode in 0..3usize, seed in any::<u64>(),
    ) {
        let path = match kind {
            0 => json!({"type": "sinusoid", "speed": speed.0, "amp": amp.0, "omega": omega.0}),
            1 => json!({"type": "helix", "radius": radius.0, "omega": omega.0, "climb": climb.0}),
            _ => json!({"type": "polyline", "waypoints": [[0, 0, 10], [pos.0, 500, 20], [pos.0 + 800.0, 900, 20]], "speeds": speed.0}),
        };
        let state = json!([0, 0, 20, 0, u.0, 0, 0, r.0]);
        // JSON has no NaN or infinity: such values arrive as null and are a shape error.
        let v = json!({"path": path, "initial_state": state});
        if let Ok(plan) = reset_options(v) {
            let p = EnvArgs { max_episode_steps: 25, ..EnvArgs::default() }.params(MODES[mode]).unwrap();
            short_episode(&p, seed, &plan)?;
        }
    }

    /// Episodes end exactly when the loop leaves its envelope or the error bounds: random
    /// initial states (inside and outside the envelope) and saturating direct inputs.
    #[test]
    fn termination_follows_the_envelope(
        u in -2.0f64..30.0, v in -12.0f64..12.0, w in -12.0f64..12.0, r in -6.0f64..6.0,
        a in prop::collection::vec(-1.0f32..=1.0, 3), seed in any::<u64>(),
    ) {
        let p = EnvArgs { max_episode_steps: 20, tau_max: uuv_gym::config::Numbers(vec![1e6]), ..EnvArgs::default() }
            .params(ActionMode::Direct).unwrap();
        let plan = reset_options(json!({"initial_state": [0, 0, 20, 0, u, v, w, r]})).unwrap();
        let mut env = Env::new(&p, seed).unwrap();
        env.reset(&p, None, &plan, None).unwrap();
        let start_valid = env.closed_loop().state_valid();
        prop_assert_eq!(env.first_sample().2, !start_valid);
        let mut obs = vec![0.0f32; p.mode.obs_dim()];
        for j in 0..20 {
            let i = env.step(&p, &a, &mut obs);
            if j == 0 && !start_valid {
                prop_assert!(i.diverged && i.terminated);
            }
            let g = env.evaluation().sample.guidance;
            let oob = g.ye.abs() > p.max_cross_track || g.ze.abs() > p.max_depth_error;
            prop_assert_eq!(i.terminated, i.diverged || oob);
            // Leaving the envelope ends the episode as diverged at once; while it runs,
            // the loop is inside.
            if !env.closed_loop().state_valid() {
                prop_assert!(i.diverged && i.terminated);
            }
            if !i.terminated {
                prop_assert!(env.closed_loop().state_valid());
            }
            prop_assert!(i.reward.is_finite() && obs.iter().all(|x| x.is_finite()));
            if i.terminated {
                prop_assert_eq!(i.terms[3], -p.reward.termination);
                break;
            }
        }
    }
}
