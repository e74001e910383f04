//! True environmental disturbances f(t) = (f_u, f_v, f_w, f_r) acting on the plant: the
//! paper's Eq. (27) (SPEC Section 9, "paper"), "none", and the sums of sinusoids plus a
//! piecewise-constant part that the randomised scenarios use.
//!
//! A disturbance is a sum over frequencies omega_j of a_j sin(omega_j t) + b_j cos(omega_j
//! t) per channel, plus a `bias` held constant over each control period (set between
//! periods, for steps and Gauss-Markov processes). Within a control period the sinusoids
//! are needed at the 2 n_sub + 1 distinct RK stage times t_k + m h/2; [`StageCursor`]
//! evaluates sin/cos once at t_k and rotates by the precomputed half-step angle, so one
//! period costs one sin/cos pair per frequency instead of one per stage and component.

use crate::error::{CoreError, Result};

/// Maximum number of distinct frequencies.
pub const MAX_FREQS: usize = 12;

/// A disturbance: sinusoids plus a held bias.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Disturbance {
    n: usize,
    omega: [f64; MAX_FREQS],
    /// sin coefficients per frequency and channel (u, v, w, r).
    a: [[f64; 4]; MAX_FREQS],
    /// cos coefficients per frequency and channel.
    b: [[f64; 4]; MAX_FREQS],
    /// Rotation (cos, sin) of omega_j h/2, set by [`Disturbance::prepare`].
    rot: [[f64; 2]; MAX_FREQS],
    /// Piecewise-constant part [N, N, N, N m].
    pub bias: [f64; 4],
}

impl Default for Disturbance {
    fn default() -> Self {
        Disturbance::none()
    }
}

impl Disturbance {
    /// No disturbance.
    pub const fn none() -> Self {
        Disturbance {
            n: 0,
            omega: [0.0; MAX_FREQS],
            a: [[0.0; 4]; MAX_FREQS],
            b: [[0.0; 4]; MAX_FREQS],
            rot: [[1.0, 0.0]; MAX_FREQS],
            bias: [0.0; 4],
        }
    }

    /// The paper's Eq. (27), scaled by `scale` (1 for the paper).
    pub fn paper(scale: f64) -> Self {
        Self::paper_with_phases(scale, [[0.0; 2]; 4])
    }

    /// Eq. (27) with amplitude `scale` and a phase added to each of its two terms per
    /// channel: f_u = 4e3 s (sin(0.02 t + p_u0) + cos(0.05 t + p_u1)) and so on.
    pub fn paper_with_phases(scale: f64, phases: [[f64; 2]; 4]) -> Self {
        let mut d = Disturbance::none();
        // (channel, amplitude, omega of the sine term, omega of the cosine term)
        let terms = [
            (0, 4e3, 0.02, 0.05),
            (1, 1e3, 0.01, 0.04),
            (2, 2e3, 0.01, 0.04),
            (3, 3e3, 0.05, 0.03),
        ];
        for (ch, amp, ws, wc) in terms {
            let [ps, pc] = phases[ch];
            // amp sin(w t + p) = amp cos p sin(w t) + amp sin p cos(w t)
            let (sp, cp) = (ps.sin(), ps.cos());
            d.add_term(ch, ws, amp * scale * cp, amp * scale * sp);
            // amp cos(w t + p) = -amp sin p sin(w t) + amp cos p cos(w t)
            let (sp, cp) = (pc.sin(), pc.cos());
            d.add_term(ch, wc, -amp * scale * sp, amp * scale * cp);
        }
        d
    }

    /// Parses the `disturbance` argument of `simulate`: "paper" | "none".
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "paper" => Ok(Disturbance::paper(1.0)),
            "none" => Ok(Disturbance::none()),
            _ => Err(CoreError::invalid(
                "disturbance",
                format!("{name:?}"),
                "\"paper\", \"none\"",
            )),
        }
    }

    /// Adds `a sin(omega t) + b cos(omega t)` to channel `ch` (0..4 = u, v, w, r). Terms of
    /// equal frequency share one entry. Returns false when the frequency table is full.
    pub fn add_term(&mut self, ch: usize, omega: f64, a: f64, b: f64) -> bool {
        let j = match self.omega[..self.n].iter().position(|w| *w == omega) {
            Some(j) => j,
            None => {
                if self.n == MAX_FREQS {
                    return false;
                }
                self.n += 1;
                self.omega[self.n - 1] = omega;
                self.n - 1
            }
        };
        self.a[j][ch] += a;
        self.b[j][ch] += b;
        true
    }

    /// Number of distinct frequencies in use.
    pub fn n_freqs(&self) -> usize {
        self.n
    }

    /// Precomputes the half-step rotations for RK4 steps of size `h`.
    pub fn prepare(&mut self, h: f64) {
        for j in 0..self.n {
            let (s, c) = (0.5 * h * self.omega[j]).sin_cos();
            self.rot[j] = [c, s];
        }
    }

    /// f(t), evaluated directly.
    pub fn eval(&self, t: f64) -> [f64; 4] {
        let mut f = self.bias;
        for j in 0..self.n {
            let (s, c) = (self.omega[j] * t).sin_cos();
            for (ch, fc) in f.iter_mut().enumerate() {
                *fc += self.a[j][ch] * s + self.b[j][ch] * c;
            }
        }
        f
    }

    /// A cursor at t_k that yields f at t_k, t_k + h/2, t_k + h, ... (call
    /// [`Disturbance::prepare`] with the same h first).
    #[inline]
    pub fn cursor(&self, t_k: f64) -> StageCursor {
        let mut sc = [[0.0; 2]; MAX_FREQS];
        for (j, v) in sc.iter_mut().enumerate().take(self.n) {
            let (s, c) = (self.omega[j] * t_k).sin_cos();
            *v = [s, c];
        }
        StageCursor { sc }
    }
}

/// Sin/cos of every frequency at the current stage time (see [`Disturbance::cursor`]).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy)]
pub struct StageCursor {
    sc: [[f64; 2]; MAX_FREQS],
}

impl StageCursor {
    /// f at the current stage time.
    #[inline(always)]
    pub fn value(&self, d: &Disturbance) -> [f64; 4] {
        let mut f = d.bias;
        for j in 0..d.n {
            let [s, c] = self.sc[j];
            let (a, b) = (&d.a[j], &d.b[j]);
            f[0] += a[0] * s + b[0] * c;
            f[1] += a[1] * s + b[1] * c;
            f[2] += a[2] * s + b[2] * c;
            f[3] += a[3] * s + b[3] * c;
        }
        f
    }

    /// Moves the cursor on by h/2.
    #[inline(always)]
    pub fn advance(&mut self, d: &Disturbance) {
        for j in 0..d.n {
            let [s, c] = self.sc[j];
            let [cr, sr] = d.rot[j];
            self.sc[j] = [s * cr + c * sr, c * cr - s * sr];
        }
    }
}

/// Piecewise-constant disturbance processes of the randomised episodes (a first-order
/// Gauss-Markov process and random steps per channel), updated once per control period;
/// their sum is the [`Disturbance::bias`] the closed loop holds over the period.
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
                let a = (-dt / self.gm_tau[ch]).exp();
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
