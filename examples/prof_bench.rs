//! The stepping of one controller of the default `uuv-gym bench --suite disturbance`, for
//! profilers (callgrind, perf): 100 envs of the suite's group, 10-s decisions, park mode,
//! `THREADS` threads (default 1), `STEPS` decisions (default 300, the whole episodes),
//! controller `BASELINE` (default opsmc_do). `cargo run --release --example prof_bench`
use std::time::Instant;
use uuv_gym::config::EnvArgs;
use uuv_gym::env::ActionMode;
use uuv_gym::vec_env::{Autoreset, Batch, EnvOut};

fn var<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let baseline: String = var("BASELINE", "opsmc_do".to_string());
    let args: EnvArgs = serde_json::from_value(serde_json::json!({
        "baseline": baseline,
        "decision_period": 10.0,
        "max_episode_steps": 300,
        "scenario": "random",
        "path": ["polyline", "sinusoid", "helix"],
        "disturbance": ["fourier", "gauss-markov", "steps"],
        "disturbance_scale": [0.5, 1.5],
        "perturbation": 0.0,
        "max_along_offset": 20.0,
        "max_cross_offset": 50.0,
        "max_depth_offset": 10.0,
        "max_heading_error": std::f64::consts::FRAC_PI_4,
        "speed_range": [3.0, 7.0],
        "max_cross_track": 500.0,
        "max_depth_error": 100.0
    }))
    .expect("the suite's env arguments");
    let p = args.params(ActionMode::Residual).expect("valid arguments");
    let n = 100;
    let threads = var("THREADS", 1usize);
    let mut b = Batch::new(p, n, 1000, Autoreset::Park, threads).expect("a batch");
    let d = b.obs_dim();
    let act = vec![0.0f32; n * 3];
    let mut obs = vec![0.0f32; n * d];
    let mut fo = vec![0.0f32; n * d];
    let mut out = vec![EnvOut::default(); n];
    let t0 = Instant::now();
    for _ in 0..var("STEPS", 300usize) {
        b.step(&act, &mut obs, &mut fo, &mut out).expect("a step");
    }
    let iae: f64 = out.iter().map(|o| o.info.metrics.iae[0]).sum();
    println!(
        "{:.3} s, sum of IAE x_e {iae:.6e}",
        t0.elapsed().as_secs_f64()
    );
}
