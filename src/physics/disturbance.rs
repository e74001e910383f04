//! True environmental disturbances f(t) = (f_u, f_v, f_w, f_r) acting on the plant: the
//! paper's Eq. (27) (SPEC Section 9, "paper"), "none", and the sums of sinusoids plus a
//! piecewise-constant part that the randomised scenarios use.
//!
//! A disturbance is a sum over frequencies omega_j of a_j sin(omega_j t) + b_j cos(omega_j
//! t) per channel, plus a `bias` held constant over each control period (set between
//! periods, for steps and Gauss-Markov processes). Within a control period the sinusoids
//! are needed at the 2 n_sub + 1 distinct RK stage times t_k + m h/2; [`LaneCursor`]
//! rotates sin/cos by the precomputed half-step angle from one stage to the next (over the
//! lanes of a SIMD pack). At t_k it takes what the loop carried on from the previous
//! period's last stage (t_{k-1} + n_sub h = t_k), and evaluates sin/cos exactly only at
//! every [`ANCHOR_PERIODS`]-th sample or when nothing is carried, so most periods cost no
//! sin/cos at all. [`DistTables`] lays the lanes' frequencies and terms out once, for as
//! many periods as they stay the same.
//!
//! [`Disturbance`] is the configuration's fixed-size value (all channels of up to
//! [`MAX_FREQS`] frequencies); a closed loop holds its compact [`PreparedDisturbance`]
//! (only the frequencies in use and the nonzero terms, on the heap), which gives the same
//! values bit for bit.

use crate::error::{CoreError, Result};
use crate::math::kernels;
use crate::math::lanes::{pack_loop_fence, Mask, Real};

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
    omega: f64,
    /// Rotation (cos, sin) of omega_j h/2.
    rot: [f64; 2],
    /// (sin, cos) of omega_j t at the sample [`PreparedDisturbance::carried_at`]: the
    /// last RK stage of the period before it, carried on (see [`ANCHOR_PERIODS`]).
    sc: [f64; 2],
}

/// One term a sin(omega_j t) + b cos(omega_j t) of channel `ch`.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Term {
    a: f64,
    b: f64,
    /// Index of omega_j in the frequencies.
    j: u8,
    /// Channel 0..4 (u, v, w, r).
    ch: u8,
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
    freqs: Box<[Freq]>,
    /// Sorted by (channel, frequency index), at most one per pair.
    #[serde(deserialize_with = "crate::math::bounded::boxed_slice::<_, _, MAX_TERMS>")]
    terms: Box<[Term]>,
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
/// `2 n_sub ANCHOR_PERIODS` rotations accumulate their rounding (measured: see
/// `carried_sinusoids_stay_within_their_bound` in this module's tests).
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

/// Bits of -0.0.
const NEG_ZERO: u64 = 1 << 63;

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

/// Most lanes of a [`DistTables`] (AVX-512's 8).
pub const MAX_LANES: usize = 8;

/// [`MAX_FREQS`] rounded up to a power of two.
const MAX_COLS: usize = MAX_FREQS.next_power_of_two();

/// The fixed part of L prepared disturbances (one per lane) laid out over the lanes of
/// `R` (the SIMD batch; `R = f64` for one loop), and the sinusoids of the current control
/// period ([`LaneCursor`]).
///
/// Every lane sums exactly its own terms, channel by channel in frequency order, as the
/// dense sum of [`Disturbance::eval`] does, skipping only the exact no-op (+0, +0) terms
/// (all of them kept from a -0.0 bias): the same bits. The sum runs over slots, each a
/// term per lane (a lane without one is masked out with [`Real::select`]); a slot reads
/// the sine and cosine of its column: column j is each lane's j-th frequency, and a slot
/// is a (channel, frequency) pair that some lane sums.
///
/// One lane (`R = f64`: [`crate::simulate`], the single env) sums a dense table instead,
/// every (frequency, channel) entry with +0 where it has no term, frequency by frequency
/// with the four channels side by side: the operations of [`Disturbance::eval`] itself,
/// the same bits, in a form the compiler vectorises over the channels.
///
/// Built once and reused while the lanes' disturbances keep their terms and the -0.0
/// pattern of their biases ([`DistTables::matches`]).
pub struct DistTables<R: Real> {
    /// Columns in use.
    nc: usize,
    omega: [R; MAX_FREQS],
    /// Rotation (cos, sin) of omega h/2 per column.
    rot: [[R; 2]; MAX_FREQS],
    /// sin, cos per column at the cursor's stage time; padded to a power of two so that
    /// a slot's index needs no bounds check.
    sc: [[R; 2]; MAX_COLS],
    /// Channel ch owns slots `ch_end[ch - 1] .. ch_end[ch]`.
    ch_end: [u8; 4],
    /// Column of each slot.
    col: [u8; MAX_TERMS],
    /// Coefficients of each slot per lane (+0 where a lane has no term there). One lane
    /// (`R::SCALAR`) holds its dense table here instead: every (frequency j, channel ch)
    /// coefficient at 4 j + ch, +0 where it has no term, as [`Disturbance::eval`] sums
    /// them (no slots).
    a: [R; MAX_TERMS],
    b: [R; MAX_TERMS],
    /// The lanes that sum each slot.
    has: [R::M; MAX_TERMS],
    /// The lanes and channels whose bias was -0.0 when the tables were built (bit
    /// 4 i + ch).
    neg_zero: u32,
}

impl<R: Real> Default for DistTables<R> {
    /// Empty tables (no column, no slot).
    #[inline(always)]
    fn default() -> Self {
        let zero = R::splat(0.0);
        let off = R::mask_from_fn(|_| false);
        DistTables {
            nc: 0,
            omega: std::array::from_fn(|_| zero),
            rot: std::array::from_fn(|_| [zero; 2]),
            sc: std::array::from_fn(|_| [zero; 2]),
            ch_end: [0; 4],
            col: [0; MAX_TERMS],
            a: std::array::from_fn(|_| zero),
            b: std::array::from_fn(|_| zero),
            has: std::array::from_fn(|_| off),
            neg_zero: 0,
        }
    }
}

impl<R: Real> DistTables<R> {
    /// The lanes and channels of `d` whose bias is -0.0 (bit 4 i + ch).
    #[inline(always)]
    pub fn neg_zero_of<'a>(d: impl Fn(usize) -> &'a PreparedDisturbance) -> u32 {
        let mut bits = 0;
        for i in 0..R::LANES.min(MAX_LANES) {
            for (ch, b) in d(i).bias.iter().enumerate() {
                bits |= ((b.to_bits() == NEG_ZERO) as u32) << (4 * i + ch);
            }
        }
        bits
    }

    /// Whether tables built from disturbances with the same terms fit biases with this
    /// -0.0 pattern ([`DistTables::neg_zero_of`]).
    #[inline(always)]
    pub fn matches(&self, neg_zero: u32) -> bool {
        self.neg_zero == neg_zero
    }

    /// Lays out lane i's disturbance `d(i)` (i < `R::LANES`), overwriting the tables.
    #[inline(always)]
    pub fn load<'a>(&mut self, d: impl Fn(usize) -> &'a PreparedDisturbance) {
        let lanes = R::LANES.min(MAX_LANES);
        let zero = R::splat(0.0);
        self.neg_zero = Self::neg_zero_of(&d);
        if R::SCALAR {
            // The dense table of the one lane in `a`, `b` (no slots).
            let d0 = d(0);
            let nf = d0.freqs.len().min(MAX_FREQS);
            for (j, f) in d0.freqs.iter().take(nf).enumerate() {
                self.omega[j] = R::splat(f.omega);
                self.rot[j] = [R::splat(f.rot[0]), R::splat(f.rot[1])];
            }
            self.a[..4 * nf].fill(zero);
            self.b[..4 * nf].fill(zero);
            for t in d0.terms.iter() {
                let e = 4 * (t.j as usize % MAX_FREQS) + (t.ch as usize & 3);
                self.a[e] = R::splat(t.a);
                self.b[e] = R::splat(t.b);
            }
            self.nc = nf;
            return;
        }
        // What each lane sums per channel, in order: its terms, and from a -0.0 bias
        // every frequency of the lane, zeros included (as the dense per-frequency sum of
        // [`Disturbance::eval`] does). Bit i of `bits[ch][j]`: lane i sums (ch, j).
        let mut bits = [[0u8; MAX_FREQS]; 4];
        let mut nf = 0;
        for i in 0..lanes {
            let di = d(i);
            nf = nf.max(di.freqs.len().min(MAX_FREQS));
            for t in di.terms.iter() {
                bits[t.ch as usize & 3][t.j as usize % MAX_FREQS] |= 1 << i;
            }
            for (ch, row) in bits.iter_mut().enumerate() {
                if di.bias[ch].to_bits() == NEG_ZERO {
                    for b in row.iter_mut().take(di.freqs.len()) {
                        *b |= 1 << i;
                    }
                }
            }
        }
        // The slots in use, in the order of the sum; a slot no lane sums is an exact
        // no-op of every lane's sum and is left out.
        for j in 0..nf {
            self.omega[j] = R::from_fn(|i| d(i).freqs.get(j).map_or(0.0, |f| f.omega));
            let rc = R::from_fn(|i| d(i).freqs.get(j).map_or(1.0, |f| f.rot[0]));
            let rs = R::from_fn(|i| d(i).freqs.get(j).map_or(0.0, |f| f.rot[1]));
            self.rot[j] = [rc, rs];
        }
        let mut slot_of = [[0u8; MAX_FREQS]; 4];
        let mut ns = 0;
        for (ch, row) in bits.iter().enumerate() {
            for (j, &lane_bits) in row.iter().enumerate().take(nf) {
                if lane_bits != 0 {
                    slot_of[ch][j] = ns as u8;
                    self.col[ns] = j as u8;
                    self.has[ns] = R::mask_from_fn(|i| lane_bits >> i & 1 == 1);
                    self.a[ns] = zero;
                    self.b[ns] = zero;
                    ns += 1;
                }
            }
            self.ch_end[ch] = ns as u8;
        }
        for i in 0..lanes {
            for t in d(i).terms.iter() {
                let s = slot_of[t.ch as usize & 3][t.j as usize % MAX_FREQS] as usize;
                self.a[s].set_lane(i, t.a);
                self.b[s].set_lane(i, t.b);
            }
        }
        self.nc = nf;
    }
}

/// The sinusoids of a [`DistTables`]' lanes at the RK stage times of one control period,
/// from t_k on, with each lane's bias.
pub struct LaneCursor<'t, R: Real> {
    tables: &'t mut DistTables<R>,
    bias: [R; 4],
}

impl<'t, R: Real> LaneCursor<'t, R> {
    /// The cursor at t_k = `t(i)` in lane i, with bias `bias[ch]`; the tables must be
    /// those of the lanes' disturbances (with their -0.0 bias pattern).
    #[inline(always)]
    pub fn new(tables: &'t mut DistTables<R>, bias: [R; 4], t: impl Fn(usize) -> f64) -> Self {
        Self::resume(tables, bias, t, |_| None, false)
    }

    /// [`LaneCursor::new`], where lane i takes the sin/cos its loop carries
    /// (`carried(i)`, [`PreparedDisturbance::carried`]) instead of evaluating them; a
    /// frequency past a lane's own (a column its terms do not use) takes (0, 1).
    ///
    /// `held` says that the tables' sines and cosines are already what every lane's loop
    /// carries: the same loops, in the same lanes, ended their last period in these
    /// tables and carried them on from there (the cursor's rotation leaves a column past
    /// a lane's own at exactly (0, 1)). When every lane carries its values, they are then
    /// not gathered again; the bits are the same.
    #[inline(always)]
    pub fn resume<'c>(
        tables: &'t mut DistTables<R>,
        bias: [R; 4],
        t: impl Fn(usize) -> f64,
        carried: impl Fn(usize) -> Option<&'c [Freq]>,
        held: bool,
    ) -> Self {
        let tk = R::from_fn(&t);
        let nc = tables.nc.min(MAX_FREQS);
        let mut car: [Option<&[Freq]>; MAX_LANES] = [None; MAX_LANES];
        for (i, c) in car.iter_mut().enumerate().take(R::LANES) {
            *c = carried(i);
        }
        let has = R::mask_from_fn(|i| car[i].is_some());
        if held && has.all() {
            return LaneCursor { tables, bias };
        }
        // Column j's carried (sin, cos) per lane; (0, 1) where a lane has none there.
        let carried_sc = |j: usize| -> [R; 2] {
            let sc: [[f64; 2]; MAX_LANES] =
                std::array::from_fn(|i| car[i].and_then(|f| f.get(j)).map_or([0.0, 1.0], |f| f.sc));
            [R::from_fn(|i| sc[i][0]), R::from_fn(|i| sc[i][1])]
        };
        for (j, (scj, &omega)) in tables.sc.iter_mut().zip(&tables.omega).take(nc).enumerate() {
            *scj = if has.all() {
                carried_sc(j)
            } else {
                let (s, c) = kernels::sin_cos(omega * tk);
                if has.any() {
                    let [cs, cc] = carried_sc(j);
                    [R::select(has, cs, s), R::select(has, cc, c)]
                } else {
                    [s, c]
                }
            };
        }
        LaneCursor { tables, bias }
    }

    /// (sin, cos) of frequency `j` (< the tables' columns) at the current stage time.
    #[inline(always)]
    pub fn stage_sc(&self, j: usize) -> [R; 2] {
        self.tables.sc[j & (MAX_COLS - 1)]
    }

    /// f at the current stage time, lane by lane.
    #[inline(always)]
    pub fn value(&self) -> [R; 4] {
        let tb = &*self.tables;
        let f = self.bias;
        if R::SCALAR {
            // Disturbance::eval's dense sum, the channels side by side.
            let mut g = [f[0].lane(0), f[1].lane(0), f[2].lane(0), f[3].lane(0)];
            let nc = tb.nc.min(MAX_FREQS);
            let (a, b) = (tb.a.chunks_exact(4), tb.b.chunks_exact(4));
            for ((sc, a), b) in tb.sc.iter().zip(a).zip(b).take(nc) {
                let (sn, c) = (sc[0].lane(0), sc[1].lane(0));
                for ch in 0..4 {
                    g[ch] += a[ch].lane(0) * sn + b[ch].lane(0) * c;
                }
            }
            return g.map(R::splat);
        }
        // Channel ch's slots, from `s` on, added to `fc` (`s` moves past them): slot s
        // adds its term in the lanes that have it (no slot is kept that no lane sums); the
        // channels' slots follow each other, channel 0's first. A macro, not a closure:
        // the compiler left the closure out of line, compiled for the portable level
        // rather than the caller's vector unit (12 % of the avx512 batch's time); a
        // method ran the same instructions at avx2 and measured 6 % slower at avx512
        // (baselines/results/perf-issue9/avx512-2026-12-24.txt, section 10).
        macro_rules! channel_sum {
            ($s:ident, $ch:expr, $fc:expr) => {{
                let mut fc = $fc;
                let end = (tb.ch_end[$ch] as usize).min(MAX_TERMS);
                while $s < end {
                    let [sn, c] = tb.sc[tb.col[$s] as usize & (MAX_COLS - 1)];
                    fc = R::select(tb.has[$s], fc + (tb.a[$s] * sn + tb.b[$s] * c), fc);
                    $s += 1;
                }
                fc
            }};
        }
        // Four accumulators, not an array indexed in a loop: they stay in registers (the
        // array was copied to the stack lane by lane at every call).
        let mut s = 0;
        let f0 = channel_sum!(s, 0, f[0]);
        let f1 = channel_sum!(s, 1, f[1]);
        let f2 = channel_sum!(s, 2, f[2]);
        let f3 = channel_sum!(s, 3, f[3]);
        [f0, f1, f2, f3]
    }

    /// Moves the cursor on by h/2.
    #[inline(always)]
    pub fn advance(&mut self) {
        let tb = &mut *self.tables;
        let nc = tb.nc.min(MAX_FREQS);
        for (scj, rot) in tb.sc.iter_mut().zip(&tb.rot).take(nc) {
            pack_loop_fence::<R>();
            let [s, c] = *scj;
            let [cr, sr] = *rot;
            *scj = [s * cr + c * sr, c * cr - s * sr];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The compact form gives the dense sums bit for bit, also from a -0.0 bias (where a
    /// dropped (+0, +0) entry turns -0.0 into +0.0) and for stage values.
    #[test]
    fn prepared_values_are_the_dense_ones_bitwise() {
        let mut d =
            Disturbance::paper_with_phases(0.7, [[0.3, 1.1], [2.0, 0.0], [4.0, 5.0], [6.0, 0.1]]);
        assert!(d.add_term(1, 0.1, -3.0, 0.0) && d.add_term(0, 0.1, 0.0, 0.0));
        let mut sparse = Disturbance::none();
        assert!(sparse.add_term(0, 0.1, 2.0, 1.0) && sparse.add_term(2, 0.4, 0.0, -1.0));
        let h = 0.05;
        for mut d in [d, sparse, Disturbance::none()] {
            for bias in [[0.0; 4], [-0.0; 4], [1.5, -0.0, 0.0, -2.0]] {
                d.bias = bias;
                let p = d.prepared(h);
                assert!(p.is_valid() && p.n_freqs() == d.n_freqs());
                // omega t in every quadrant, t = 0 included.
                for t in [0.0, 1.0, 20.0, 40.0, 50.0, 1234.5] {
                    let (want, got) = (d.eval(t), p.eval(t));
                    assert_eq!(want.map(f64::to_bits), got.map(f64::to_bits), "t = {t}");
                    let mut tables = DistTables::<f64>::default();
                    tables.load(|_| &p);
                    let mut cur = LaneCursor::new(&mut tables, p.bias, |_| t);
                    for m in 1..=4 {
                        cur.advance();
                        let dense = d.eval(t + m as f64 * 0.5 * h);
                        let stage = cur.value();
                        for (a, b) in dense.iter().zip(stage) {
                            assert!((a - b).abs() <= 1e-9 * (1.0 + a.abs()));
                        }
                    }
                }
            }
        }
    }

    /// Carried sin/cos: a fresh value carries nothing; a carried one is taken for its own
    /// sample only and never at an anchor; a new value from `prepared` carries nothing.
    #[test]
    fn carried_sinusoids_are_taken_for_their_own_sample_only() {
        let mut p = Disturbance::paper(1.0).prepared(0.05);
        assert!(p.carried(0).is_none() && p.carried(1).is_none());
        let none = PreparedDisturbance::default();
        assert!(none.is_valid() && none.carried(0).is_none() && none.carried(1).is_none());
        p.carry(7, |j| [0.25 * j as f64, 0.5]);
        assert!(p.carried(6).is_none() && p.carried(8).is_none());
        let f = p.carried(7).expect("carried at 7");
        assert_eq!(f.len(), p.n_freqs());
        assert!(f
            .iter()
            .enumerate()
            .all(|(j, f)| f.sc == [0.25 * j as f64, 0.5]));
        p.carry(ANCHOR_PERIODS, |_| [0.0, 1.0]);
        assert!(p.carried(ANCHOR_PERIODS).is_none());
        p.carry(ANCHOR_PERIODS + 1, |_| [0.0, 1.0]);
        assert!(p.carried(ANCHOR_PERIODS + 1).is_some());
        let mut bad = p.clone();
        bad.carry(3, |_| [f64::NAN, 1.0]);
        assert!(p.is_valid() && !bad.is_valid());
        bad.carry(3, |_| [2.0, 0.0]);
        assert!(!bad.is_valid());
    }

    /// Over 2.5 anchor intervals of periods (dt = 0.1 s, two RK4 steps), sin/cos carried
    /// from period to period (as `integrate_pack` does) stay within 1e-13 of the exact
    /// values at every stage, relative to the largest amplitude, for the paper's
    /// frequencies and for the highest allowed (10 rad/s); at each anchor they are the
    /// exact ones again.
    #[test]
    fn carried_sinusoids_stay_within_their_bound() {
        let (dt, n_sub) = (0.1, 2u64);
        let h = dt / n_sub as f64;
        let mut fast = Disturbance::none();
        for (ch, omega) in [(0, 10.0), (1, 3.7), (2, 0.01), (3, 9.99)] {
            assert!(fast.add_term(ch, omega, 1.0, -0.5));
        }
        for (d, scale) in [(Disturbance::paper(1.0), 8e3), (fast, 1.5)] {
            let mut p = d.prepared(h);
            let mut tables = DistTables::<f64>::default();
            tables.load(|_| &p);
            let mut worst = [0.0f64; 2];
            for k in 0..(5 * ANCHOR_PERIODS / 2) {
                let tk = k as f64 * dt;
                // The stage values without carrying (exact at each t_k), for comparison.
                let mut fresh = DistTables::<f64>::default();
                fresh.load(|_| &p);
                let mut alone = LaneCursor::new(&mut fresh, p.bias, |_| tk);
                for m in 1..=2 * n_sub {
                    alone.advance();
                    let (want, got) = (d.eval(tk + m as f64 * 0.5 * h), alone.value());
                    for ch in 0..4 {
                        worst[1] = worst[1].max((want[ch] - got[ch]).abs() / scale);
                    }
                }
                let carried: Option<Vec<Freq>> = p.carried(k).map(|f| f.to_vec());
                let mut cur =
                    LaneCursor::resume(&mut tables, p.bias, |_| tk, |_| carried.as_deref(), false);
                let at = cur.value();
                if k % ANCHOR_PERIODS == 0 {
                    assert_eq!(
                        at.map(f64::to_bits),
                        d.eval(tk).map(f64::to_bits),
                        "k = {k}"
                    );
                }
                for m in 1..=2 * n_sub {
                    cur.advance();
                    let (want, got) = (d.eval(tk + m as f64 * 0.5 * h), cur.value());
                    for ch in 0..4 {
                        worst[0] = worst[0].max((want[ch] - got[ch]).abs() / scale);
                    }
                }
                let sc: Vec<[f64; 2]> = (0..p.n_freqs()).map(|j| cur.stage_sc(j)).collect();
                p.carry(k + 1, |j| sc[j]);
            }
            eprintln!(
                "worst relative deviation from exact: carried {:e}, not carried {:e}",
                worst[0], worst[1]
            );
            assert!(worst[0] <= 1e-12, "worst relative deviation {:e}", worst[0]);
        }
    }

    /// Four lanes of different disturbances sum each lane's own terms bit for bit as one
    /// lane alone does: shared frequencies (the paper's), a different frequency per term
    /// (random Fourier), -0.0 biases and an empty lane.
    #[test]
    fn lanes_sum_as_single_lanes_in_both_layouts() {
        use crate::math::lanes::Lanes;
        let h = 0.05;
        let paper = |k: f64| {
            Disturbance::paper_with_phases(k, [[0.3 * k, 1.1], [2.0, k], [4.0, 5.0], [6.0, 0.1]])
        };
        let fourier = |seed: u64| {
            let mut d = Disturbance::none();
            let mut x = seed;
            for ch in 0..4 {
                for _ in 0..(x % 3 + 1) {
                    x = x
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    let omega = 0.005 + (x >> 11) as f64 / (1u64 << 53) as f64 * 0.1;
                    assert!(d.add_term(ch, omega, 1.0 + ch as f64, -0.5 * omega));
                }
            }
            d
        };
        let mut neg = fourier(7);
        neg.bias = [0.25, -0.0, 0.0, -0.0];
        let mut neg_paper = paper(1.5);
        neg_paper.bias = [-0.0, 1.0, -0.0, 0.0];
        let mut small_neg = Disturbance::none();
        assert!(small_neg.add_term(2, 0.03, 0.5, 0.25));
        small_neg.bias = [-0.0, 0.0, 0.5, -0.0];
        let none = Disturbance::none;
        let sets: [[Disturbance; 4]; 4] = [
            [paper(1.0), paper(0.5), neg_paper, paper(0.8)],
            [fourier(1), fourier(2), fourier(3), none()],
            [fourier(4), fourier(5), fourier(6), small_neg],
            [fourier(1), neg, fourier(2), none()],
        ];
        for ds in sets {
            let ps: Vec<PreparedDisturbance> = ds.iter().map(|d| d.prepared(h)).collect();
            let mut wide = DistTables::<Lanes<4>>::default();
            wide.load(|i| &ps[i]);
            let ts = [0.0, 17.3, 1234.5, 2999.9];
            let bias = std::array::from_fn(|ch| Lanes(std::array::from_fn(|i| ps[i].bias[ch])));
            let mut cur = LaneCursor::new(&mut wide, bias, |i| ts[i]);
            let mut one: Vec<DistTables<f64>> = ps
                .iter()
                .map(|p| {
                    let mut t = DistTables::<f64>::default();
                    t.load(|_| p);
                    t
                })
                .collect();
            let mut single: Vec<LaneCursor<f64>> = one
                .iter_mut()
                .zip(&ps)
                .zip(ts)
                .map(|((t, p), tk)| LaneCursor::new(t, p.bias, move |_| tk))
                .collect();
            for stage in 0..5 {
                let v = cur.value();
                for (i, c) in single.iter().enumerate() {
                    let want = c.value();
                    for ch in 0..4 {
                        assert_eq!(v[ch].0[i].to_bits(), want[ch].to_bits(), "{stage} {i} {ch}");
                    }
                }
                cur.advance();
                single.iter_mut().for_each(|c| c.advance());
            }
        }
    }

    #[test]
    fn prepared_invariants_reject_corruption() {
        let p = Disturbance::paper(1.0).prepared(0.05);
        assert!(p.is_valid() && p.n_freqs() == 5 && p.n_terms() == 8);
        let mut q = p.clone();
        q.terms[0].j = 5;
        assert!(!q.is_valid());
        let mut q = p.clone();
        q.terms.swap(0, 1);
        assert!(!q.is_valid());
        let mut q = p.clone();
        q.terms[3].ch = 4;
        assert!(!q.is_valid());
        let mut q = p;
        q.bias[2] = f64::NAN;
        assert!(!q.is_valid());
    }
}
