//! A disturbance as configured and as a closed loop holds it (SPEC Section 9): the
//! paper's Eq. (27), "none" and the sums of sinusoids of the randomised scenarios as the
//! fixed-size [`Disturbance`], and its compact [`PreparedDisturbance`] (the frequencies
//! in use with their half-step rotations, the nonzero terms, and the sin/cos a loop
//! carries from one control period to the next), which evaluates to the same bits.

use crate::error::{CoreError, Result};
use crate::math::kernels;

use super::tables::{DistTables, LaneCursor};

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
            let (sp, cp) = (kernels::sin(ps), kernels::cos(ps));
            d.add_term(ch, ws, amp * scale * cp, amp * scale * sp);
            // amp cos(w t + p) = -amp sin p sin(w t) + amp cos p cos(w t)
            let (sp, cp) = (kernels::sin(pc), kernels::cos(pc));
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

    /// f(t), evaluated directly.
    pub fn eval(&self, t: f64) -> [f64; 4] {
        let mut f = self.bias;
        for j in 0..self.n {
            let (s, c) = kernels::sin_cos(self.omega[j] * t);
            for (ch, fc) in f.iter_mut().enumerate() {
                *fc += self.a[j][ch] * s + self.b[j][ch] * c;
            }
        }
        f
    }

    /// The compact form a closed loop holds, for RK4 steps of size `h`: the frequencies
    /// in use with their half-step rotations and every (frequency, channel) entry whose
    /// coefficients are not both +0.0, grouped by channel in frequency order.
    pub fn prepared(&self, h: f64) -> PreparedDisturbance {
        let freqs = self.omega[..self.n]
            .iter()
            .map(|&omega| {
                let (s, c) = kernels::sin_cos(0.5 * h * omega);
                Freq {
                    omega,
                    rot: [c, s],
                    sc: [0.0, 1.0],
                }
            })
            .collect();
        let mut terms = Vec::new();
        for ch in 0..4 {
            for j in 0..self.n {
                let (a, b) = (self.a[j][ch], self.b[j][ch]);
                if a.to_bits() != 0 || b.to_bits() != 0 {
                    terms.push(Term {
                        a,
                        b,
                        j: j as u8,
                        ch: ch as u8,
                    });
                }
            }
        }
        PreparedDisturbance {
            freqs,
            terms: terms.into_boxed_slice(),
            bias: self.bias,
            carried_at: NOT_CARRIED,
        }
    }
}

/// One frequency of a [`PreparedDisturbance`].
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Freq {
    /// omega_j [rad/s].
    pub(super) omega: f64,
    /// Rotation (cos, sin) of omega_j h/2.
    pub(super) rot: [f64; 2],
    /// (sin, cos) of omega_j t at the sample [`PreparedDisturbance::carried_at`]: the
    /// last RK stage of the period before it, carried on (see [`ANCHOR_PERIODS`]).
    pub(super) sc: [f64; 2],
}

/// One term a sin(omega_j t) + b cos(omega_j t) of channel `ch`.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Term {
    pub(super) a: f64,
    pub(super) b: f64,
    /// Index of omega_j in the frequencies.
    pub(super) j: u8,
    /// Channel 0..4 (u, v, w, r).
    pub(super) ch: u8,
}

/// A [`Disturbance`] as a closed loop holds it ([`Disturbance::prepared`]): the
/// frequencies in use and the terms whose coefficients are not both +0.0, so that its
/// size follows what is in use (no heap at all for "none").
///
/// Its values are those of the [`Disturbance`] bit for bit: per channel the terms are
/// summed onto the bias in frequency order as there, and a dropped (+0, +0) entry adds
/// +0 * s + +0 * c = +-0, which leaves every sum unchanged but a -0.0 one; so a channel
/// whose bias is -0.0 (rare: a zero-amplitude process) is summed with the dropped entries
/// put back ([`LaneCursor::value`]).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct PreparedDisturbance {
    #[serde(deserialize_with = "crate::math::bounded::boxed_slice::<_, _, MAX_FREQS>")]
    pub(super) freqs: Box<[Freq]>,
    /// Sorted by (channel, frequency index), at most one per pair.
    #[serde(deserialize_with = "crate::math::bounded::boxed_slice::<_, _, MAX_TERMS>")]
    pub(super) terms: Box<[Term]>,
    /// Piecewise-constant part [N, N, N, N m].
    pub bias: [f64; 4],
    /// The sample index k at which each frequency's carried `sc` is sin/cos of omega_j
    /// t_k ([`NOT_CARRIED`]: none yet).
    carried_at: u64,
}

/// [`PreparedDisturbance::carried_at`] of a value that carries no sin/cos.
const NOT_CARRIED: u64 = u64::MAX;

impl Default for PreparedDisturbance {
    /// No disturbance ("none"), carrying nothing.
    fn default() -> Self {
        PreparedDisturbance {
            freqs: Box::default(),
            terms: Box::default(),
            bias: [0.0; 4],
            carried_at: NOT_CARRIED,
        }
    }
}

/// sin/cos of each frequency at a control sample t_k is evaluated exactly
/// ([`kernels::sin_cos`]) when k is a multiple of this, or when the loop carries no value
/// for k (its first period, or a new disturbance); at every other sample it is the value
/// the previous period's last RK stage rotated to (t_{k-1} + n_sub h = t_k), carried in
/// the loop's [`PreparedDisturbance`]. Between two exact evaluations at most
/// `2 n_sub ANCHOR_PERIODS` rotations accumulate their rounding (bounded by the test
/// `carried_sinusoids_stay_within_their_bound`).
pub const ANCHOR_PERIODS: u64 = 100;

/// Most terms of a [`PreparedDisturbance`] (every channel of every frequency).
pub const MAX_TERMS: usize = 4 * MAX_FREQS;

impl PreparedDisturbance {
    /// Number of distinct frequencies in use.
    pub fn n_freqs(&self) -> usize {
        self.freqs.len()
    }

    /// Number of stored terms.
    pub fn n_terms(&self) -> usize {
        self.terms.len()
    }

    /// Heap bytes this value holds: its allocations (none for an empty part) with
    /// [`crate::math::bounded::ALLOC_OVERHEAD`] each.
    pub fn heap_bytes(&self) -> usize {
        crate::math::bounded::heap_bytes(&self.freqs)
            + crate::math::bounded::heap_bytes(&self.terms)
    }

    /// The most [`PreparedDisturbance::heap_bytes`] can be: [`MAX_FREQS`] frequencies
    /// and [`MAX_TERMS`] terms.
    pub const MAX_HEAP_BYTES: usize = MAX_FREQS * std::mem::size_of::<Freq>()
        + MAX_TERMS * std::mem::size_of::<Term>()
        + 2 * crate::math::bounded::ALLOC_OVERHEAD;

    /// f(t), evaluated directly (the same bits as [`Disturbance::eval`]).
    pub fn eval(&self, t: f64) -> [f64; 4] {
        let mut tables = DistTables::<f64>::default();
        tables.load(|_| self);
        LaneCursor::new(&mut tables, self.bias, |_| t).value()
    }

    /// The invariants of a loaded value: at most [`MAX_FREQS`] frequencies, terms of
    /// existing frequencies and channels, strictly sorted by (channel, frequency), no
    /// (+0, +0) term, everything finite.
    pub fn is_valid(&self) -> bool {
        let n = self.freqs.len();
        let finite = |x: f64| x.is_finite();
        n <= MAX_FREQS
            && self
                .freqs
                .iter()
                .all(|f| finite(f.omega) && f.rot.iter().all(|x| finite(*x)))
            && self.terms.iter().all(|t| {
                (t.j as usize) < n
                    && t.ch < 4
                    && finite(t.a)
                    && finite(t.b)
                    && (t.a.to_bits() != 0 || t.b.to_bits() != 0)
            })
            && self
                .terms
                .windows(2)
                .all(|w| (w[0].ch, w[0].j) < (w[1].ch, w[1].j))
            && self.bias.iter().all(|x| finite(*x))
            && self
                .freqs
                .iter()
                .all(|f| f.sc.iter().all(|x| x.abs() <= 1.0 + 1e-6))
    }

    /// The carried sin/cos per frequency when they are those of sample `k` and `k` is not
    /// an anchor ([`ANCHOR_PERIODS`]); else `None` (evaluate exactly).
    #[inline(always)]
    pub fn carried(&self, k: u64) -> Option<&[Freq]> {
        (self.carried_at == k && k % ANCHOR_PERIODS != 0).then_some(&*self.freqs)
    }

    /// Stores the sin/cos `sc(j)` of each frequency j as those of sample `k`.
    #[inline(always)]
    pub fn carry(&mut self, k: u64, sc: impl Fn(usize) -> [f64; 2]) {
        for (j, f) in self.freqs.iter_mut().enumerate() {
            f.sc = sc(j);
        }
        self.carried_at = k;
    }
}
