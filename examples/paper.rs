//! Runs the paper's two cases with the three controllers and prints the metrics.
//! `cargo run --release --example paper`
use std::time::Instant;
use uuv_gym::control::smc::ControllerKind;
use uuv_gym::{simulate, LoopConfig, Scenario};

fn main() {
    for sc in [Scenario::PaperLine, Scenario::PaperCurve] {
        for c in [
            ControllerKind::Smc,
            ControllerKind::SmcDo,
            ControllerKind::OpsmcDo,
        ] {
            let cfg = LoopConfig::paper(sc, c);
            let t0 = Instant::now();
            let tr = simulate(&cfg, sc.t_final(), false).unwrap();
            let el = t0.elapsed();
            println!(
                "{sc:?} {:9} diverged={} t_end={:7.1} iae={:.4e} {:.4e} {:.4e} isv={:.4e} {:.4e} {:.4e}  {:.2} ms",
                c.name(),
                tr.diverged,
                tr.t_end,
                tr.metrics.iae[0],
                tr.metrics.iae[1],
                tr.metrics.iae[2],
                tr.metrics.isv[0],
                tr.metrics.isv[1],
                tr.metrics.isv[2],
                el.as_secs_f64() * 1e3
            );
        }
    }
}
