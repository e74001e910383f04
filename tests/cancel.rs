//! Cancellation tokens ([`Cancel`]): cancelling one stops the calls holding it, at their
//! next polling point, and no other call. The Python binding gives every long call its
//! own token, so Ctrl-C in one thread leaves another thread's calls running.

use std::sync::mpsc;

use uuv_gym::batch::{Autoreset, Batch, EnvOut};
use uuv_gym::config::EnvArgs;
use uuv_gym::env::{ActionMode, ResetPlan};
use uuv_gym::{simulate, simulate_into, Cancel, LoopConfig};

#[test]
fn tokens_share_one_flag_and_never_is_never_cancelled() {
    let a = Cancel::new();
    let b = a.clone();
    let other = Cancel::default();
    assert!(!a.is_cancelled() && !b.is_cancelled());
    b.cancel();
    assert!(a.is_cancelled() && b.is_cancelled());
    assert!(!other.is_cancelled());
    let never = Cancel::never();
    never.cancel();
    assert!(!never.is_cancelled() && !never.clone().is_cancelled());
}

/// Two runs at once, each with its own token: cancelling the first (a run of a billion
/// samples, which only a cancellation ends) stops it within a few samples, and the
/// second, running meanwhile, completes with the bits of an uncancelled run.
#[test]
fn cancelling_one_run_leaves_a_concurrent_run_to_complete() {
    let cfg = LoopConfig::default();
    let t_long = 1e8;
    let t_other = 3000.0;
    let want = simulate(&cfg, t_other, true).unwrap();
    let (long, other) = (Cancel::new(), Cancel::new());
    let (started, ready) = mpsc::channel();
    let (cut, done) = std::thread::scope(|s| {
        let (cfg, started_a, started_b) = (&cfg, started.clone(), started);
        let (long_token, other_token) = (&long, &other);
        let a = s.spawn(move || {
            let alloc = |n| {
                let _ = started_a.send(());
                Vec::with_capacity(n)
            };
            simulate_into(cfg, t_long, false, alloc, long_token)
        });
        let b = s.spawn(move || {
            let alloc = |n| {
                let _ = started_b.send(());
                Vec::with_capacity(n)
            };
            simulate_into(cfg, t_other, true, alloc, other_token)
        });
        // Both runs have begun (each takes its buffers first); then cancel the long one.
        ready.recv().unwrap();
        ready.recv().unwrap();
        long.cancel();
        (a.join().unwrap().unwrap(), b.join().unwrap().unwrap())
    });
    assert!(long.is_cancelled() && !other.is_cancelled());
    assert!(cut.t_end < t_long && !cut.diverged, "t_end {}", cut.t_end);
    assert_eq!(done.t_end, want.t_end);
    assert_eq!(done.len(), want.len());
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&done.state), bits(&want.state));
    assert_eq!(bits(&done.tau), bits(&want.tau));
    assert_eq!(done.metrics, want.metrics);
    assert_eq!(
        done.final_state.map(f64::to_bits),
        want.final_state.map(f64::to_bits)
    );
}

/// A run handed a cancelled token stops at its first sample.
#[test]
fn a_cancelled_run_stops_at_its_first_sample() {
    let cancel = Cancel::new();
    cancel.cancel();
    let tr = simulate_into(
        &LoopConfig::default(),
        3000.0,
        true,
        Vec::with_capacity,
        &cancel,
    );
    let tr = tr.unwrap();
    assert!(tr.is_empty() && tr.t_end == 0.0 && !tr.diverged);
}

/// The batch's calls stop at their polling points with a cancelled token: building,
/// resetting and loading end with an error, saving too, and a step takes no control
/// period (the envs' time stays); a batch stepped at the same time with another token
/// advances as usual.
#[test]
fn a_cancelled_token_stops_the_batch_calls_holding_it() {
    let p = EnvArgs::default().params(ActionMode::Residual).unwrap();
    let never = Cancel::never();
    let stopped = Cancel::new();
    stopped.cancel();
    let n = 5;
    assert!(Batch::new(p, n, 0, Autoreset::NextStep, 1, &stopped).is_err());
    let mut b = Batch::new(p, n, 0, Autoreset::NextStep, 1, &never).unwrap();
    let mut other = b.clone();
    let d = b.obs_dim();
    let mut obs = vec![0.0f32; n * d];
    assert!(b
        .reset(None, None, &ResetPlan::default(), &mut obs, &stopped)
        .is_err());
    let saved = b.to_bytes();
    assert!(b.to_bytes_interruptible(&stopped).is_err());
    assert!(Batch::from_bytes(&saved, &stopped).is_err());
    assert_eq!(b.to_bytes(), saved, "the failed calls changed nothing");
    let t0: Vec<f64> = (0..n).map(|i| b.env(i).closed_loop().t()).collect();
    let act = vec![0.0f32; n * b.act_dim()];
    let step = |b: &mut Batch, cancel: &Cancel| {
        let (mut obs, mut fo) = (vec![0.0f32; n * d], vec![0.0f32; n * d]);
        let mut out = vec![EnvOut::default(); n];
        b.step(&act, &mut obs, &mut fo, &mut out, cancel).unwrap();
    };
    std::thread::scope(|s| {
        s.spawn(|| step(&mut b, &stopped));
        s.spawn(|| step(&mut other, &Cancel::new()));
    });
    for (i, &t) in t0.iter().enumerate() {
        assert_eq!(b.env(i).closed_loop().t(), t, "env {i} was stepped");
        let moved = other.env(i).closed_loop().t();
        assert!(moved > t, "env {i} of the other batch was not stepped");
    }
}
