//! One step of a thread's rows (no paper equation): envs due for an autoreset are reset,
//! the others are grouped by disturbance kind into packs of the dispatch level's lane
//! count and stepped together through the closed loop (SPEC Section 8), each with the
//! bits it would get alone.

use crate::closed_loop::{Cancel, Pack, PackFixed};
use crate::env::episode::step_pack;
use crate::env::{Env, EnvParams, ResetPlan, StepInfo};
use crate::error::Result;
use crate::math::lanes::{compiled_for, Lanes, Level};

use super::claims::ClaimedRow;
use super::{Autoreset, EnvOut};

/// Steps the envs whose rows `rows` yields at dispatch level `level`: resets those due
/// for a next-step autoreset, steps the others in packs of the level's lane count
/// ([`step_pack`]) and resets, in same-step mode, those whose episode ended. At avx2 and
/// avx512 the whole loop is compiled for the level's feature, the per-env bookkeeping
/// around the packs included ([`compiled_for`]; the same bits). `cancel` is polled at
/// every control period ([`step_pack`]).
pub(super) fn step_rows<'r>(
    level: Level,
    params: &EnvParams,
    autoreset: Autoreset,
    rows: impl Iterator<Item = ClaimedRow<'r>>,
    cancel: &Cancel,
) -> Result<()> {
    match level {
        Level::Scalar => step_lanes::<f64, 1>(params, autoreset, rows, cancel),
        Level::Avx2 => compiled_for(
            level,
            #[inline(always)]
            || step_lanes::<Lanes<4>, 4>(params, autoreset, rows, cancel),
        ),
        Level::Avx512 => compiled_for(
            level,
            #[inline(always)]
            || step_lanes::<Lanes<8>, 8>(params, autoreset, rows, cancel),
        ),
    }
}

/// Pack groups of a step ([`pack_group`]).
const PACK_GROUPS: usize = 4;

/// The pack group of an env: its disturbance's number of sinusoid frequencies, in four
/// bands (none; up to 5, the paper's; 6-8; 9-12). [`step_lanes`] fills each pack with
/// envs of one group where it can, since a pack pays for the most frequencies and the
/// union of the terms of its lanes: an env without sinusoids next to one with twelve
/// costs as much as that one. An env's results do not depend on its pack (every lane
/// runs the scalar operations), so grouping changes speed only.
#[inline]
fn pack_group(env: &Env) -> usize {
    match env.closed_loop().disturbance().n_freqs() {
        0 => 0,
        1..=5 => 1,
        6..=8 => 2,
        _ => 3,
    }
}

/// A pack being filled: up to `L` envs with their actions and rows.
struct Pending<'r, const L: usize> {
    envs: [Option<&'r mut Env>; L],
    acts: [&'r [f32]; L],
    rows: [Option<Row<'r>>; L],
    m: usize,
}

impl<'r, const L: usize> Pending<'r, L> {
    fn new() -> Self {
        Pending {
            envs: std::array::from_fn(|_| None),
            acts: [&[]; L],
            rows: std::array::from_fn(|_| None),
            m: 0,
        }
    }

    /// Adds an env; whether the pack is now full.
    #[inline(always)]
    fn push(&mut self, env: &'r mut Env, act: &'r [f32], row: Row<'r>) -> bool {
        let m = self.m;
        self.envs[m] = Some(env);
        self.acts[m] = act;
        self.rows[m] = Some(row);
        self.m += 1;
        self.m == L
    }

    /// Steps the pack ([`flush`], with the step's `fixed` buffer) and empties it.
    #[inline(always)]
    fn flush<R: Pack<L>>(
        &mut self,
        params: &EnvParams,
        autoreset: Autoreset,
        fixed: &mut PackFixed<R>,
        cancel: &Cancel,
    ) -> Result<()> {
        let m = std::mem::take(&mut self.m);
        if m == 0 {
            return Ok(());
        }
        flush::<R, L>(
            params,
            autoreset,
            &mut self.envs,
            &self.acts,
            &mut self.rows,
            m,
            fixed,
            cancel,
        )
    }
}

/// The body of [`step_rows`] for lanes `R` of width `L`: envs go into packs of their
/// [`pack_group`]; a group's last, partial pack is merged with the other groups' into
/// as few packs as they fill.
#[inline(always)]
fn step_lanes<'r, R: Pack<L>, const L: usize>(
    params: &EnvParams,
    autoreset: Autoreset,
    rows: impl Iterator<Item = ClaimedRow<'r>>,
    cancel: &Cancel,
) -> Result<()> {
    let defaults = ResetPlan::default();
    let mut pending: [Pending<'r, L>; PACK_GROUPS] = std::array::from_fn(|_| Pending::new());
    // The packs' fixed coefficients, one buffer for the whole step (built once, not per
    // pack: it is kilobytes large).
    let mut fixed = PackFixed::<R>::default();
    for (env, nr, act, ob, fo, res) in rows {
        if autoreset == Autoreset::NextStep && *nr {
            env.reset(params, None, &defaults, Some(ob))?;
            *nr = false;
            // The row of a reset holds the reset info (t, errors, envelope flag) and
            // zero reward terms, as Gymnasium's next-step autoreset reports it.
            let (t, errors, diverged) = env.first_sample();
            *res = EnvOut {
                info: StepInfo {
                    t,
                    errors,
                    diverged,
                    ..StepInfo::default()
                },
                was_reset: true,
                ended: false,
                reset_info: (t, errors, diverged),
                parked: false,
            };
            continue;
        }
        if autoreset == Autoreset::Park && *nr {
            // Parked: the ended episode's last sample again, nothing stepped.
            env.observe(params, ob);
            let (t, errors, diverged) = env.first_sample();
            *res = EnvOut {
                info: StepInfo {
                    t,
                    errors,
                    diverged,
                    metrics: env.closed_loop().metrics(),
                    saturated: env.saturated(),
                    ..StepInfo::default()
                },
                parked: true,
                ..EnvOut::default()
            };
            continue;
        }
        let g = if L > 1 { pack_group(env) } else { 0 };
        let p = &mut pending[g % PACK_GROUPS];
        if p.push(env, act, (nr, ob, fo, res)) {
            p.flush::<R>(params, autoreset, &mut fixed, cancel)?;
        }
    }
    let mut merged = Pending::<'r, L>::new();
    for p in pending.iter_mut() {
        for k in 0..std::mem::take(&mut p.m) {
            let (Some(env), Some(row)) = (p.envs[k].take(), p.rows[k].take()) else {
                continue;
            };
            if merged.push(env, p.acts[k], row) {
                merged.flush::<R>(params, autoreset, &mut fixed, cancel)?;
            }
        }
    }
    merged.flush::<R>(params, autoreset, &mut fixed, cancel)
}

/// One env's rows in a step: its reset flag, observation, final observation, outcome.
type Row<'r> = (&'r mut bool, &'r mut [f32], &'r mut [f32], &'r mut EnvOut);

/// Steps a pack of `m` envs ([`step_pack`]) and hands each env's outcome on (same-step
/// autoreset included); empties the pack.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn flush<R: Pack<L>, const L: usize>(
    params: &EnvParams,
    autoreset: Autoreset,
    pack: &mut [Option<&mut Env>; L],
    acts: &[&[f32]; L],
    rows: &mut [Option<Row<'_>>; L],
    m: usize,
    fixed: &mut PackFixed<R>,
    cancel: &Cancel,
) -> Result<()> {
    let defaults = ResetPlan::default();
    let mut infos = [StepInfo::default(); L];
    {
        let mut o: [&mut [f32]; L] = std::array::from_fn(|_| &mut [][..]);
        for (slot, row) in o.iter_mut().zip(rows.iter_mut()).take(m) {
            if let Some((_, ob, _, _)) = row {
                *slot = &mut ob[..];
            }
        }
        if L > 1 && m <= L / 4 {
            // A pack this sparse (the tail of a batch, N = 1) steps faster one env at a
            // time, with the same bits (every lane runs the scalar operations).
            let one_fixed = &mut PackFixed::default();
            for k in 0..m {
                let mut one = [pack[k].as_deref_mut()];
                let (ok, ik) = (&mut o[k..=k], &mut infos[k..=k]);
                step_pack::<f64, 1>(&mut one, params, &acts[k..=k], ok, ik, one_fixed, cancel);
            }
        } else {
            step_pack::<R, L>(
                pack,
                params,
                &acts[..m],
                &mut o[..m],
                &mut infos[..m],
                fixed,
                cancel,
            );
        }
    }
    for ((env, row), info) in pack.iter_mut().zip(rows.iter_mut()).zip(infos).take(m) {
        let (Some(env), Some((needs, ob, fo, res))) = (env.take(), row.take()) else {
            continue;
        };
        let ended = info.terminated || info.truncated;
        let mut reset_info = Default::default();
        match autoreset {
            Autoreset::NextStep | Autoreset::Park => *needs = ended,
            Autoreset::SameStep => {
                if ended {
                    fo.copy_from_slice(ob);
                    env.reset(params, None, &defaults, Some(ob))?;
                    reset_info = env.first_sample();
                }
            }
        }
        *res = EnvOut {
            info,
            was_reset: false,
            ended,
            reset_info,
            parked: false,
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::claims::{rows, Claims, CLAIM};
    use super::super::Batch;
    use super::*;

    /// Packs grouped by disturbance ([`pack_group`], at every level wider than scalar)
    /// give every env the bits it gets at the scalar level (no packs, no groups), with
    /// every disturbance family mixed in one batch, in all three autoreset modes, while
    /// episodes end (truncated after 7 decisions, or terminated) and restart.
    #[test]
    fn grouped_packs_step_envs_as_the_scalar_level_does() {
        use crate::config::EnvArgs;
        use crate::env::ActionMode;
        let args = EnvArgs {
            max_episode_steps: 7,
            ..EnvArgs::default()
        };
        let params = args.params(ActionMode::Residual).unwrap();
        let n = 37;
        for autoreset in [Autoreset::NextStep, Autoreset::SameStep, Autoreset::Park] {
            let mut runs = Vec::new();
            for level in Level::available() {
                let mut b = Batch::new(params, n, 11, autoreset, 1, &Cancel::never()).unwrap();
                let groups: std::collections::BTreeSet<usize> =
                    b.envs.iter().map(pack_group).collect();
                assert!(groups.len() >= 3, "groups {groups:?}");
                let d = b.obs_dim();
                let mut trace = Vec::new();
                for k in 0..12 {
                    let act: Vec<f32> = (0..n * 3)
                        .map(|j| ((j * 7 + k * 3) % 11) as f32 / 10.0 - 0.5)
                        .collect();
                    let (mut obs, mut fo) = (vec![0.0f32; n * d], vec![0.0f32; n * d]);
                    let mut out = vec![EnvOut::default(); n];
                    let Batch {
                        envs, needs_reset, ..
                    } = &mut b;
                    let dims = (params.mode.act_dim(), d);
                    let rows = rows(
                        (envs, needs_reset),
                        &act,
                        (&mut obs, &mut fo),
                        &mut out,
                        dims,
                    );
                    step_rows(level, &params, autoreset, rows, &Cancel::never()).unwrap();
                    trace.push(format!(
                        "{:?} {:?} {:?}",
                        obs.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                        fo.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                        out
                    ));
                }
                runs.push((level, trace));
            }
            let (_, first) = &runs[0];
            for (level, trace) in &runs[1..] {
                assert!(
                    trace == first,
                    "{level:?} differs from scalar ({autoreset:?})"
                );
            }
        }
    }

    /// Threads claiming concurrently get every env's rows once, each row with its own
    /// env's slices of actions and observations, whatever the batch size (blocks of
    /// [`CLAIM`] and a shorter last one).
    #[test]
    fn claims_hand_out_every_row_once() {
        use crate::config::EnvArgs;
        use crate::env::ActionMode;
        let params = EnvArgs::default().params(ActionMode::Residual).unwrap();
        let (a, d) = (params.mode.act_dim(), params.mode.obs_dim());
        for n in [1, CLAIM - 1, CLAIM, 3 * CLAIM + 5] {
            let never = Cancel::never();
            let mut b = Batch::new(params, n, 0, Autoreset::NextStep, 1, &never).unwrap();
            let act: Vec<f32> = (0..n * a).map(|j| (j / a) as f32).collect();
            let (mut obs, mut fo) = (vec![0.0f32; n * d], vec![0.0f32; n * d]);
            let mut out = vec![EnvOut::default(); n];
            let Batch {
                envs, needs_reset, ..
            } = &mut b;
            needs_reset.fill(false);
            let claims = Claims::new(
                (envs, needs_reset),
                &act,
                (&mut obs, &mut fo),
                &mut out,
                (a, d),
            );
            let blocks = std::sync::atomic::AtomicUsize::new(0);
            std::thread::scope(|s| {
                for _ in 0..3 {
                    s.spawn(|| {
                        while let Some(block) = claims.claim() {
                            blocks.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            for (_, nr, act, ob, fo, res) in block {
                                assert!(!*nr, "a row handed out twice");
                                *nr = true;
                                let i = act[0];
                                assert!(act.iter().all(|&x| x == i));
                                ob.fill(i);
                                fo.fill(-i);
                                res.info.t = f64::from(i);
                            }
                        }
                        assert!(claims.claim().is_none());
                    });
                }
            });
            assert_eq!(blocks.into_inner(), n.div_ceil(CLAIM));
            assert!(b.needs_reset.iter().all(|&r| r), "every row handed out");
            for i in 0..n {
                assert!(obs[i * d..(i + 1) * d].iter().all(|&x| x == i as f32));
                assert!(fo[i * d..(i + 1) * d].iter().all(|&x| x == -(i as f32)));
                assert_eq!(out[i].info.t, i as f64);
            }
        }
    }
}
