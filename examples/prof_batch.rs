//! A fixed amount of batch stepping for profilers (callgrind, perf): N = 256 envs, one
//! thread, 1-s decisions, zero residual actions. `cargo run --release --example prof_batch`
use uuv_gym::batch::{Autoreset, Batch, EnvOut};
use uuv_gym::config::EnvArgs;
use uuv_gym::env::ActionMode;
use uuv_gym::Cancel;

fn main() {
    let never = Cancel::never();
    let p = EnvArgs::default().params(ActionMode::Residual).unwrap();
    let n = 256;
    let mut b = Batch::new(p, n, 0, Autoreset::NextStep, 1, &never).unwrap();
    let d = b.obs_dim();
    let act = vec![0.0f32; n * 3];
    let mut obs = vec![0.0f32; n * d];
    let mut fo = vec![0.0f32; n * d];
    let mut out = vec![EnvOut::default(); n];
    let steps: usize = std::env::var("STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    for _ in 0..steps {
        b.step(&act, &mut obs, &mut fo, &mut out, &never).unwrap();
    }
    println!("{}", out[0].info.reward);
}
