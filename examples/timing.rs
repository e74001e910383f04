//! Median wall time of a 3000-s paper-line opsmc_do run without recording.
//! `cargo run --release --example timing` (`RUNS=1` for one run under a profiler)
use std::time::Instant;
use uuv_gym::control::smc::ControllerKind;
use uuv_gym::{simulate, LoopConfig, Scenario};

fn main() {
    let cfg = LoopConfig::paper(Scenario::PaperLine, ControllerKind::OpsmcDo);
    let runs: usize = std::env::var("RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .filter(|&r| r > 0)
        .unwrap_or(21);
    let mut v = Vec::new();
    for _ in 0..runs {
        let t0 = Instant::now();
        let tr = simulate(&cfg, uuv_gym::mission::paper::PAPER_DURATION, false).unwrap();
        v.push(t0.elapsed().as_secs_f64() * 1e3);
        assert!(!tr.diverged);
    }
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!("median {:.3} ms, min {:.3} ms", v[runs / 2], v[0]);
}
