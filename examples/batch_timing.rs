//! Env steps per second of a batch of TrackResidual envs with 1 and 2 threads.
//! `cargo run --release --example batch_timing`
use std::time::Instant;
use uuv_gym::batch::{Autoreset, Batch, EnvOut};
use uuv_gym::config::EnvArgs;
use uuv_gym::env::ActionMode;
use uuv_gym::Cancel;

fn main() {
    let never = Cancel::never();
    let p = EnvArgs::default().params(ActionMode::Residual).unwrap();
    for threads in [1, 2] {
        for n in [16usize, 256, 4096] {
            let mut b = Batch::new(p, n, 0, Autoreset::NextStep, threads, &never).unwrap();
            let d = b.obs_dim();
            let act = vec![0.0f32; n * 3];
            let mut obs = vec![0.0f32; n * d];
            let mut fo = vec![0.0f32; n * d];
            let mut out = vec![EnvOut::default(); n];
            let steps = (200_000 / n).max(5);
            let t0 = Instant::now();
            for _ in 0..steps {
                b.step(&act, &mut obs, &mut fo, &mut out, &never).unwrap();
            }
            let el = t0.elapsed().as_secs_f64();
            println!(
                "threads {threads} N {n:5}: {:9.0} env steps/s",
                (steps * n) as f64 / el
            );
        }
    }
}
