//! Bitwise regression against the release before the typed-configuration refactor
//! (issue 7): a hash of every output of the six paper runs (SPEC Section 11) and of a set
//! of randomised env episodes in all three action modes. The expected hashes in
//! `tests/data/golden.json` were written by the earlier release
//! (`UUV_GYM_BLESS=1 cargo test --test golden`); a refactor must leave them unchanged.
//! A deliberate numerical change (a new SPEC revision, new kernels) re-blesses them and
//! says so in its commit. Every dispatch level this CPU supports must give them (the
//! blessing is the scalar level's).

use std::collections::BTreeMap;

use uuv_gym::control::smc::ControllerKind;
use uuv_gym::math::lanes::{set_level, Level};
use uuv_gym::{simulate, LoopConfig, Scenario};

/// FNV-1a over 64-bit words.
#[derive(Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    fn f64s(&mut self, v: &[f64]) {
        self.word(v.len() as u64);
        for x in v {
            self.word(x.to_bits());
        }
    }
    fn f32s(&mut self, v: &[f32]) {
        self.word(v.len() as u64);
        for x in v {
            self.word(x.to_bits() as u64);
        }
    }
}

fn paper_hashes(out: &mut BTreeMap<String, String>) {
    for (sc, scn) in [
        (Scenario::PaperLine, "paper-line"),
        (Scenario::PaperCurve, "paper-curve"),
    ] {
        for c in [
            ControllerKind::Smc,
            ControllerKind::SmcDo,
            ControllerKind::OpsmcDo,
        ] {
            let tr = simulate(&LoopConfig::paper(sc, c), 3000.0, true).unwrap();
            let mut h = Fnv::new();
            for v in [
                &tr.t,
                &tr.state,
                &tr.xe,
                &tr.ye,
                &tr.ze,
                &tr.psi_d,
                &tr.u_d,
                &tr.psi_ref,
                &tr.r_ref,
                &tr.rdot_ref,
                &tr.u_ref,
                &tr.udot_ref,
                &tr.p_d,
                &tr.tau_nom,
                &tr.tau,
                &tr.f,
                &tr.fhat,
            ] {
                h.f64s(v);
            }
            h.f64s(&tr.metrics.iae);
            h.f64s(&tr.metrics.isv);
            h.word(tr.diverged as u64);
            h.word(tr.t_end.to_bits());
            h.f64s(&tr.final_state);
            out.insert(
                format!("simulate/{scn}/{}", c.name()),
                format!("{:016x}", h.0),
            );
        }
    }
}

/// A fixed pseudo-random action stream that depends on no crate.
fn lcg(state: &mut u64) -> f32 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
}

mod episodes {
    use super::*;
    use uuv_gym::config::EnvArgs;
    use uuv_gym::env::{ActionMode, Env, EnvParams};

    pub fn hashes(out: &mut BTreeMap<String, String>) {
        for (mode, name) in [
            (ActionMode::Residual, "residual"),
            (ActionMode::Gains, "gains"),
            (ActionMode::Direct, "direct"),
        ] {
            let p: EnvParams = EnvArgs::default().params(mode).unwrap();
            for seed in 0..6u64 {
                for random in [false, true] {
                    let mut env = Env::new(&p, seed).unwrap();
                    let mut obs = vec![0.0f32; mode.obs_dim()];
                    let mut a = vec![0.0f32; mode.act_dim()];
                    let mut lc = seed ^ 0x9e37_79b9_7f4a_7c15;
                    let mut h = Fnv::new();
                    for _ in 0..300 {
                        for ai in a.iter_mut() {
                            *ai = if random { lcg(&mut lc) } else { 0.0 };
                        }
                        let i = env.step(&p, &a, &mut obs);
                        h.f32s(&obs);
                        h.word(i.reward.to_bits());
                        h.f64s(&i.terms);
                        h.word(i.terminated as u64);
                        h.word(i.truncated as u64);
                        h.word(i.diverged as u64);
                        h.word(i.t.to_bits());
                        h.f64s(&i.errors);
                        h.f64s(&i.metrics.iae);
                        h.f64s(&i.metrics.isv);
                        if i.terminated || i.truncated {
                            break;
                        }
                    }
                    let kind = if random { "random" } else { "zero" };
                    out.insert(
                        format!("env/{name}/seed{seed}/{kind}"),
                        format!("{:016x}", h.0),
                    );
                }
            }
        }
    }
}

fn current() -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    paper_hashes(&mut out);
    episodes::hashes(&mut out);
    out
}

fn read_golden(text: &str) -> BTreeMap<String, String> {
    // The file is a flat JSON object of strings, one pair per line.
    text.lines()
        .filter_map(|l| {
            let l = l.trim().trim_end_matches(',');
            let (k, v) = l.split_once(": ")?;
            Some((
                k.trim_matches('"').to_string(),
                v.trim_matches('"').to_string(),
            ))
        })
        .collect()
}

/// The hashes at every dispatch level this CPU supports ([`Level::available`]): the
/// paper runs and the single env run one-vehicle code, compiled for AVX2 at the avx2 and
/// avx512 levels and portably at the scalar level, with the same bits.
fn current_at_every_level() -> Vec<(Level, BTreeMap<String, String>)> {
    let out = Level::available()
        .into_iter()
        .map(|level| {
            set_level(level).unwrap();
            (level, current())
        })
        .collect();
    set_level(Level::detected()).unwrap();
    out
}

#[test]
fn outputs_are_bitwise_those_of_the_blessed_release() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/golden.json");
    let all = current_at_every_level();
    let (_, got) = &all[0];
    assert_eq!(all[0].0, Level::Scalar);
    if std::env::var_os("UUV_GYM_BLESS").is_some() {
        let body: Vec<String> = got
            .iter()
            .map(|(k, v)| format!("  \"{k}\": \"{v}\""))
            .collect();
        std::fs::write(path, format!("{{\n{}\n}}\n", body.join(",\n"))).unwrap();
    }
    let want = read_golden(&std::fs::read_to_string(path).unwrap());
    for (level, got) in &all {
        assert_eq!(want.len(), got.len(), "number of hashed runs");
        let diff: Vec<&String> = want
            .keys()
            .filter(|k| want.get(*k) != got.get(*k))
            .collect();
        assert!(
            diff.is_empty(),
            "runs whose outputs changed at level {}: {diff:?}",
            level.name()
        );
    }
}
