//! The piecewise-constant part of the randomised episodes' disturbance (SPEC Section 9):
//! a first-order Gauss-Markov process, discretised exactly over the control period, and
//! Poisson-timed random steps per channel, whose sum is the bias the closed loop holds.

use crate::math::kernels;

/// Piecewise-constant disturbance processes of the randomised episodes (a first-order
/// Gauss-Markov process and random steps per channel), updated once per control period;
/// their sum is the `Disturbance::bias` the closed loop holds over the period.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct Process {
    /// Stationary standard deviation of the Gauss-Markov part per channel.
    pub gm_sigma: [f64; 4],
    /// Correlation time of the Gauss-Markov part per channel [s].
    pub gm_tau: [f64; 4],
    /// Amplitude of the random steps per channel (levels uniform in [-amp, amp]).
    pub step_amp: [f64; 4],
    /// Mean time between steps [s] (0: no steps).
    pub step_interval: f64,
    gm: [f64; 4],
    step: [f64; 4],
    gm_a: [f64; 4],
    gm_b: [f64; 4],
}

impl Process {
    /// Whether any part is on.
    pub fn active(&self) -> bool {
        self.gm_sigma.iter().any(|s| *s > 0.0) || self.step_interval > 0.0
    }

    /// Draws the initial levels.
    pub fn init(&mut self, rng: &mut rand_xoshiro::Xoshiro256PlusPlus) {
        use rand::Rng;
        for ch in 0..4 {
            let n: f64 = rng.sample(rand_distr::StandardNormal);
            self.gm[ch] = self.gm_sigma[ch] * n;
            self.step[ch] = if self.step_interval > 0.0 {
                self.step_amp[ch] * rng.random_range(-1.0..=1.0)
            } else {
                0.0
            };
        }
    }

    /// The current bias per channel (Gauss-Markov plus steps).
    pub fn bias(&self) -> [f64; 4] {
        [
            self.gm[0] + self.step[0],
            self.gm[1] + self.step[1],
            self.gm[2] + self.step[2],
            self.gm[3] + self.step[3],
        ]
    }

    /// Precomputes the exact discretisation of the Gauss-Markov part over `dt`.
    pub fn prepare(&mut self, dt: f64) {
        for ch in 0..4 {
            if self.gm_sigma[ch] > 0.0 {
                let a = kernels::exp(-dt / self.gm_tau[ch]);
                self.gm_a[ch] = a;
                self.gm_b[ch] = self.gm_sigma[ch] * (1.0 - a * a).sqrt();
            }
        }
    }

    /// Advances the processes by one control period (see [`Process::prepare`]): the
    /// Gauss-Markov part exactly, the steps as a Poisson process.
    pub fn update(&mut self, dt: f64, rng: &mut rand_xoshiro::Xoshiro256PlusPlus) {
        use rand::Rng;
        for ch in 0..4 {
            if self.gm_sigma[ch] > 0.0 {
                let n: f64 = rng.sample(rand_distr::StandardNormal);
                self.gm[ch] = self.gm_a[ch] * self.gm[ch] + self.gm_b[ch] * n;
            }
        }
        if self.step_interval > 0.0 && rng.random::<f64>() < dt / self.step_interval {
            let ch = rng.random_range(0..4);
            self.step[ch] = self.step_amp[ch] * rng.random_range(-1.0..=1.0);
        }
    }

    /// Whether every field is finite (a loaded state's invariant).
    pub fn is_finite(&self) -> bool {
        [
            self.gm_sigma,
            self.gm_tau,
            self.step_amp,
            self.gm,
            self.step,
            self.gm_a,
            self.gm_b,
        ]
        .iter()
        .flatten()
        .all(|x| x.is_finite())
            && self.step_interval.is_finite()
    }
}
