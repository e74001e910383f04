//! One run (group, controller) of a `uuv-gym bench` stepped again in Rust alone, for
//! profilers (callgrind, perf): the core configuration, mode, episodes and seed the bench
//! recorded for the run in its results.json, in one batch in park mode as the bench
//! steps it, with zero actions (a classical or zero-residual run; a policy's run is
//! refused). Prints the time and whether every episode's metrics equal the recorded ones
//! bit for bit.
//!
//! ```text
//! uuv-gym bench --suite disturbance --no-plots --out /tmp/b
//! RESULTS=/tmp/b/results.json cargo run --release --example prof_bench
//! ```
//!
//! `GROUP`, `RUN`: indices into `groups` and its `runs` (default 0 and the last run,
//! `opsmc_do` in the default suite); `THREADS` (default 1); `STEPS`: decisions (default
//! the run's, which ends every episode).
use std::time::Instant;
use uuv_gym::batch::{Batch, EnvOut};
use uuv_gym::config::{from_str_name, EnvArgs, METRIC_NAMES};
use uuv_gym::env::ActionMode;
use uuv_gym::Cancel;

fn var<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let never = Cancel::never();
    let path = std::env::var("RESULTS").expect("RESULTS: the path of a bench's results.json");
    let text = std::fs::read_to_string(&path).expect("a readable results.json");
    // Numbers parsed correctly rounded (serde_json's float_roundtrip, a dev feature), so
    // the recorded metrics compare bit for bit.
    let doc: serde_json::Value = serde_json::from_str(&text).expect("results.json is JSON");
    let group = &doc["groups"][var("GROUP", 0usize)];
    let runs = group["runs"].as_array().expect("the group's runs");
    let run = &runs[var("RUN", runs.len() - 1)];
    assert_ne!(
        run["spec"]["kind"], "policy",
        "a policy's run needs its network's actions"
    );
    let episodes = &run["episodes"];
    let seeds: Vec<u64> = serde_json::from_value(episodes["seed"].clone()).expect("seeds");
    assert!(
        seeds.windows(2).all(|w| w[1] == w[0] + 1),
        "consecutive seeds (one batch)"
    );
    // What the bench hands to BatchCore: the run's configuration with the batch's size,
    // threads and park mode, through the same EnvArgs.
    let mut cfg = run["config"].clone();
    cfg["num_envs"] = seeds.len().into();
    cfg["num_threads"] = var("THREADS", 1usize).into();
    cfg["autoreset_mode"] = "park".into();
    let args: EnvArgs = serde_json::from_value(cfg).expect("the run's core configuration");
    let mode = from_str_name::<ActionMode>("mode", run["mode"].as_str().expect("the run's mode"))
        .expect("a mode");
    let p = args.params(mode).expect("valid arguments");
    let (n, threads, autoreset) = args.batch().expect("valid batch arguments");
    let mut b = Batch::new(p, n, seeds[0], autoreset, threads, &never).expect("a batch");
    let (d, a) = (b.obs_dim(), b.act_dim());
    let act = vec![0.0f32; n * a];
    let mut obs = vec![0.0f32; n * d];
    let mut fo = vec![0.0f32; n * d];
    let mut out = vec![EnvOut::default(); n];
    let decisions = run["decisions"].as_u64().expect("the run's decisions") as usize;
    let steps = var("STEPS", decisions);
    let t0 = Instant::now();
    for _ in 0..steps {
        b.step(&act, &mut obs, &mut fo, &mut out, &never)
            .expect("a step");
    }
    let elapsed = t0.elapsed().as_secs_f64();
    let names = METRIC_NAMES;
    let same = out.iter().enumerate().all(|(i, o)| {
        let m = o.info.metrics;
        names
            .iter()
            .zip(m.iae.iter().chain(&m.isv))
            .all(|(k, v)| episodes[*k][i].as_f64() == Some(*v))
    });
    println!(
        "{} {}: {n} episodes, {steps} decisions in {elapsed:.3} s; metrics {} results.json",
        group["name"].as_str().unwrap_or("?"),
        run["controller"].as_str().unwrap_or("?"),
        if steps < decisions {
            "not compared with"
        } else if same {
            "equal to"
        } else {
            "DIFFER from"
        }
    );
}
