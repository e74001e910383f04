//! Reward, in the spirit of the paper's Eq. (28) IAE and ISV: per decision, the mean over
//! its control samples of the weighted path errors (tracking) and of the squared scaled
//! input (effort), the mean squared action (action; not in direct mode) and the
//! termination penalty. Every term is reported separately (`reward_*` infos).
//!
//! **Termination penalty.** A decision that ends the episode by divergence (the closed
//! loop's validity envelope, SPEC Section 2, or a value that would be non-finite) or by
//! the error bounds (`max_cross_track`, `max_depth_error`) adds `-w_termination`. A term
//! that would be non-finite (unreachable inside the validated ranges) is reported as 0 and
//! ends the episode as diverged, so the reward is always finite.

use super::args::{ActionMode, RewardWeights};
use crate::control::guidance::GuidanceOutput;

/// Scale of the effort term and of the tau entries of the observation [N, N m, N].
pub const TAU_SCALE: [f64; 3] = [5e3, 5e3, 5e3];

/// Per-sample sums of one decision.
#[derive(Debug, Clone, Copy, Default)]
pub struct Accum {
    track: f64,
    effort: f64,
    n: u32,
}

impl Accum {
    /// Adds one control sample's errors and applied input.
    #[inline]
    pub fn add(&mut self, w: &RewardWeights, g: &GuidanceOutput, tau: &[f64; 3]) {
        self.track += w.xe * g.xe.abs() + w.ye * g.ye.abs() + w.ze * g.ze.abs();
        self.effort += (0..3).map(|i| (tau[i] / TAU_SCALE[i]).powi(2)).sum::<f64>();
        self.n += 1;
    }

    /// The terms (tracking, effort, action, termination) of a decision with clipped
    /// action `a`, and whether they were all finite (if not, the non-finite ones are 0
    /// and the caller ends the episode as diverged, with the penalty).
    pub fn terms(
        &self,
        w: &RewardWeights,
        mode: ActionMode,
        a: &[f64; 9],
        terminated: bool,
    ) -> ([f64; 4], bool) {
        let nf = self.n.max(1) as f64;
        let action = match mode {
            ActionMode::Direct => 0.0,
            m => {
                let k = m.act_dim();
                -w.action * a[..k].iter().map(|x| x * x).sum::<f64>() / k as f64
            }
        };
        let mut t = [-self.track / nf, -w.effort * self.effort / nf, action, 0.0];
        let finite = t.iter().all(|x| x.is_finite());
        if !finite {
            t.iter_mut()
                .filter(|x| !x.is_finite())
                .for_each(|x| *x = 0.0);
        }
        if terminated || !finite {
            t[3] = -w.termination;
        }
        (t, finite)
    }
}
