//! The sinusoids of Eq. (27) and of the randomised disturbances at the RK4 stage times of
//! one control period (SPEC Section 8), over the lanes of a SIMD pack: [`DistTables`]
//! lays the lanes' frequencies and terms out once, [`LaneCursor`] rotates sin/cos by the
//! half-step angle from stage to stage and sums each lane's own terms, as
//! [`Disturbance::eval`](super::Disturbance::eval) does, to the same bits.

use crate::math::kernels;
use crate::math::lanes::{pack_loop_fence, Mask, Real};

use super::spec::{Freq, PreparedDisturbance, MAX_FREQS, MAX_TERMS};

/// Bits of -0.0.
const NEG_ZERO: u64 = 1 << 63;

/// Most lanes of a [`DistTables`] (AVX-512's 8).
pub const MAX_LANES: usize = 8;

/// [`MAX_FREQS`] rounded up to a power of two.
const MAX_COLS: usize = MAX_FREQS.next_power_of_two();

/// The fixed part of L prepared disturbances (one per lane) laid out over the lanes of
/// `R` (the SIMD batch; `R = f64` for one loop), and the sinusoids of the current control
/// period ([`LaneCursor`]).
///
/// Every lane sums exactly its own terms, channel by channel in frequency order, as the
/// dense sum of `Disturbance::eval` does, skipping only the exact no-op (+0, +0) terms
/// (all of them kept from a -0.0 bias): the same bits. The sum runs over slots, each a
/// term per lane (a lane without one is masked out with [`Real::select`]); a slot reads
/// the sine and cosine of its column: column j is each lane's j-th frequency, and a slot
/// is a (channel, frequency) pair that some lane sums.
///
/// One lane (`R = f64`: [`crate::simulate`], the single env) sums a dense table instead,
/// every (frequency, channel) entry with +0 where it has no term, frequency by frequency
/// with the four channels side by side: the operations of `Disturbance::eval` itself,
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
    /// coefficient at 4 j + ch, +0 where it has no term, as `Disturbance::eval` sums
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
        // `Disturbance::eval` does). Bit i of `bits[ch][j]`: lane i sums (ch, j).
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
        // the compiler leaves such a closure out of line, compiled for the portable level
        // rather than the caller's vector unit; a method runs the same instructions at
        // avx2 but is slower at avx512.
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
        // Four accumulators, not an array indexed in a loop: they stay in registers (an
        // array is copied to the stack lane by lane at every call).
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
