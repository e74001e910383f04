//! One control period's integration for one loop or a pack of L loops in SIMD lanes (SPEC
//! Section 8): plant (Eq. 2), observer (Eq. 25) and command filters as one ODE over
//! [t_k, t_k + dt] with n_sub classical RK4 steps under zero-order hold, the disturbance
//! (Eq. 27) evaluated at each stage's own time.

use crate::control::filter::{filter_derivative, DerivativeMode};
use crate::control::guidance::AngleCache;
use crate::control::observer::observer_derivative;
use crate::math::kernels;
use crate::math::lanes::{pack_loop_fence, Mask, Real};
use crate::physics::disturbance::{DistTables, LaneCursor, MAX_LANES};
use crate::physics::model::{sin_cos_near, Vehicle, NOMINAL, PSI, U};

use super::loop_config::{FIL, N_AUG, OBS};
use super::vehicle::ClosedLoop;

/// What the integration of one control period holds constant (zero-order hold, SPEC
/// Section 8): the sample time t_k [s], the applied input (tau_u, tau_r, tau_w) and the
/// command-filter inputs psi_cmd, u_cmd. From [`ClosedLoop::commit`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Hold {
    /// t_k [s].
    pub t: f64,
    /// Applied input, in the order of [`Tau::to_array`].
    pub tau: [f64; 3],
    /// Heading command of the filter.
    pub psi_cmd: f64,
    /// Speed command of the filter.
    pub u_cmd: f64,
}

/// Integrates the loops of `loops` (the `Some` entries, 1 to `L`, first) side by side over their control
/// period [t_k, t_k + dt] under zero-order hold with `holds[i]`, with n_sub classical RK4
/// steps (SPEC Section 8), in the `L = R::LANES` lanes of `R`: plant (Eq. 2), observer
/// (Eq. 25) and command filters (SPEC Section 5) as one ODE; the disturbance (Eq. 27) at
/// each stage's own time (its sinusoids from what each loop carried, or exact at an
/// anchor, see [`crate::physics::disturbance::ANCHOR_PERIODS`]); writes f(t_k) of loop i into
/// `f0[i]`, carries each loop's sinusoids on to t_{k+1} and advances its sample index.
/// Lanes past the last loop repeat loop 0 and are discarded. The loops must
/// share dt, n_sub and the derivative mode (a batch's do).
///
/// One function serves [`simulate`], the env (`R = f64`, `L = 1`) and the batch's SIMD
/// packs: every lane runs the same IEEE operations in the same order, so the results are
/// bitwise the same at every dispatch level.
#[inline(always)]
pub fn integrate_pack<R: Real, const L: usize>(
    loops: &mut [Option<&mut ClosedLoop>; L],
    holds: &[Hold],
    f0: &mut [[f64; 4]],
    fixed: &mut PackFixed<R>,
) {
    let n = loops.iter().take_while(|c| c.is_some()).count();
    debug_assert!(R::LANES == L && n >= 1 && holds.len() >= n);
    if n == 0 {
        return;
    }
    // Lanes past the loops present repeat loop 0 (their results are dropped).
    let src = |i: usize| if i < n { i } else { 0 };
    let cl: [&ClosedLoop; L] = std::array::from_fn(|i| match &loops[src(i)] {
        Some(c) => &**c,
        None => unreachable!("lanes map to the loops present"),
    });
    let hd: [&Hold; L] = std::array::from_fn(|i| &holds[src(i)]);
    let (h, n_sub, filter) = (
        cl[0].h,
        cl[0].n_sub,
        cl[0].derivative == DerivativeMode::Filter,
    );
    let tau: [R; 3] = std::array::from_fn(|c| R::from_fn(|i| hd[i].tau[c]));
    let psi_cmd = R::from_fn(|i| hd[i].psi_cmd);
    let u_cmd = R::from_fn(|i| hd[i].u_cmd);
    let held = fixed.load(&cl);
    let bias = std::array::from_fn(|ch| R::from_fn(|i| cl[i].dist.bias[ch]));
    let mut cur = LaneCursor::resume(
        &mut fixed.dist,
        bias,
        |i| hd[i].t,
        |i| cl[i].dist.carried(cl[i].k),
        held,
    );
    let f_start = cur.value();
    let f_lanes: [[f64; L]; 4] =
        std::array::from_fn(|c| std::array::from_fn(|i| f_start[c].lane(i)));
    for (i, out) in f0.iter_mut().enumerate().take(n) {
        *out = std::array::from_fn(|c| f_lanes[c][i]);
    }
    let mut x: [R; N_AUG] = std::array::from_fn(|j| R::from_fn(|i| cl[i].x[j]));
    let psi_k = x[PSI];
    let (s_k, c_k) = kernels::sin_cos(psi_k);
    let ode = PackOde {
        plant: &fixed.plant,
        nominal: &fixed.nominal,
        l: &fixed.l,
        neg_lk: &fixed.neg_lk,
        tau,
        psi_cmd,
        u_cmd,
        filter,
    };
    let start = (psi_k, s_k, c_k);
    // `R::SCALAR` first, so that a pack compiles one path only.
    if R::SCALAR && fixed.plant_nominal {
        // The plant is the nominal vehicle, bit for bit: the observer's model is then
        // given the plant's coefficients, the same values at the same address, so that
        // the compiler forms the hydrodynamic products and the leading partial sums the
        // two derivatives share once (the same operations on the same operands: the
        // same bits).
        let ode = PackOde {
            nominal: &fixed.plant,
            ..ode
        };
        rk4_steps(&ode, &mut x, &mut cur, f_start, n_sub, h, start);
    } else {
        rk4_steps(&ode, &mut x, &mut cur, f_start, n_sub, h, start);
    }
    let x_lanes: [[f64; L]; N_AUG] = std::array::from_fn(|j| std::array::from_fn(|i| x[j].lane(i)));
    for (i, cl) in loops.iter_mut().take(n).flatten().enumerate() {
        for (j, xj) in x_lanes.iter().enumerate() {
            cl.x[j] = xj[i];
        }
        cl.k += 1;
        // Each loop carries its frequencies' sin/cos at t_k + n_sub h = t_{k+1} on.
        cl.dist.carry(cl.k, |j| {
            let [s, c] = cur.stage_sc(j);
            [s.lane(i), c.lane(i)]
        });
    }
}

/// The n_sub classical RK4 steps of [`integrate_pack`] from `x` (in place), the
/// disturbance from `cur` (at `f_start` now), with sin/cos `(s_k, c_k)` of the period's
/// first heading `psi_k`.
#[inline(always)]
pub(super) fn rk4_steps<R: Real>(
    ode: &PackOde<'_, R>,
    x: &mut [R; N_AUG],
    cur: &mut LaneCursor<'_, R>,
    mut f_start: [R; 4],
    n_sub: u32,
    h: f64,
    (psi_k, s_k, c_k): (R, R, R),
) {
    let half = R::splat(0.5 * h);
    let full = R::splat(h);
    let sixth = R::splat(h / 6.0);
    let two = R::splat(2.0);
    // The stage state x + k a, rewritten in place by each stage.
    let mut xs = *x;
    for _ in 0..n_sub {
        // The disturbance at the stage times t_j + {0, h/2, h/2, h}.
        cur.advance();
        let f_mid = cur.value();
        cur.advance();
        let f_end = cur.value();
        let psi0 = x[PSI];
        // One sin/cos per control period; the later steps rotate from it.
        let same = psi0.eq(psi_k);
        let (s0, c0) = if same.all() {
            (s_k, c_k)
        } else {
            let (s, c) = sin_cos_near(psi0, psi_k, s_k, c_k);
            (R::select(same, s_k, s), R::select(same, c_k, c))
        };
        let k1 = ode.deriv(x, (s0, c0), &f_start);
        axpy(&mut xs, x, &k1, half);
        let k2 = ode.deriv(&xs, sin_cos_near(xs[PSI], psi0, s0, c0), &f_mid);
        axpy(&mut xs, x, &k2, half);
        let k3 = ode.deriv(&xs, sin_cos_near(xs[PSI], psi0, s0, c0), &f_mid);
        axpy(&mut xs, x, &k3, full);
        let k4 = ode.deriv(&xs, sin_cos_near(xs[PSI], psi0, s0, c0), &f_end);
        for j in 0..N_AUG {
            pack_loop_fence::<R>();
            x[j] += (k1[j] + k2[j] * two + k3[j] * two + k4[j]) * sixth;
        }
        f_start = f_end;
    }
}

/// What the loops of a pack hold fixed from one control period to the next, laid out over
/// the lanes once and reused: plant coefficients, observer gains and the disturbance
/// tables. [`integrate_pack`] rebuilds it when the pack's loops are not the ones it was
/// built for, or when a bias's -0.0 pattern changed; a caller keeps one only while the
/// loops' plant, gains and disturbance terms stay as they are (over the periods of one
/// decision, or of one [`simulate`] run).
pub struct PackFixed<R: Real> {
    /// Addresses of the loops in the lanes when built (none yet: all zero).
    pub(super) key: [usize; MAX_LANES],
    pub(super) plant: Vehicle<R>,
    /// Whether the one loop's plant is [`NOMINAL`] bit for bit (always false for packs,
    /// whose RK4 steps take one path: see [`integrate_pack`]).
    pub(super) plant_nominal: bool,
    pub(super) nominal: Vehicle<R>,
    pub(super) l: [R; 4],
    /// -l_f kappa per channel (negated once here, not in every derivative: the same bits).
    pub(super) neg_lk: [R; 4],
    pub(super) dist: DistTables<R>,
    /// The path tangent's angle of the pack's last evaluation ([`AngleCache`]: keyed by
    /// its inputs, so it holds for whichever loops are in the lanes).
    pub(crate) angles: AngleCache<R>,
}

impl<R: Real> Default for PackFixed<R> {
    #[inline(always)]
    fn default() -> Self {
        let zero = R::splat(0.0);
        PackFixed {
            key: [0; MAX_LANES],
            plant: Vehicle::<R>::splat(&NOMINAL),
            plant_nominal: false,
            nominal: Vehicle::<R>::splat(&NOMINAL),
            l: [zero; 4],
            neg_lk: [zero; 4],
            dist: DistTables::default(),
            angles: AngleCache::default(),
        }
    }
}

impl<R: Real> PackFixed<R> {
    /// Forgets which loops the tables were laid out for, so that the next
    /// [`integrate_pack`] lays them out again: a caller that reuses one `PackFixed` for
    /// several packs (to build it once, not per pack) calls this before each, and then
    /// gets what a fresh one gives (every table a layout reads is written by it).
    #[inline(always)]
    pub(crate) fn forget(&mut self) {
        self.key = [0; MAX_LANES];
    }

    /// Lays out the loops `cl` (one per lane), unless it already holds them; returns
    /// whether it did hold them. It then also holds, in its disturbance tables, the
    /// sinusoids those loops carry: the last [`integrate_pack`] with this `PackFixed` was
    /// theirs (every call lays out its loops here first), it carried each loop's values
    /// on from these tables, and nothing else writes them (a `PackFixed` lives over the
    /// periods of one decision or one [`simulate`] run, see [`PackFixed::forget`]).
    #[inline(always)]
    fn load<const L: usize>(&mut self, cl: &[&ClosedLoop; L]) -> bool {
        let mut key = [0; MAX_LANES];
        for (k, c) in key.iter_mut().zip(cl) {
            *k = *c as *const ClosedLoop as usize;
        }
        let neg_zero = DistTables::<R>::neg_zero_of(|i| &cl[i].dist);
        // The first L entries only (from L on both keys are 0): the whole array, loaded
        // as vectors just after `key`'s entries are stored one by one, waits on the
        // stores, which makes this check a noticeable part of a one-loop run.
        if key[..L] == self.key[..L] && self.dist.matches(neg_zero) {
            return true;
        }
        self.key = key;
        self.plant = Vehicle::<R>::gather(|i| &cl[i].plant);
        self.plant_nominal = R::SCALAR && cl[0].plant.same_bits(&NOMINAL);
        self.l = std::array::from_fn(|c| R::from_fn(|i| cl[i].og.l[c]));
        self.neg_lk = std::array::from_fn(|c| R::from_fn(|i| -cl[i].og.lk[c]));
        self.dist.load(|i| &cl[i].dist);
        false
    }
}

/// `out = x + k a`, entry by entry.
#[inline(always)]
pub(super) fn axpy<R: Real>(out: &mut [R; N_AUG], x: &[R; N_AUG], k: &[R; N_AUG], a: R) {
    for j in 0..N_AUG {
        pack_loop_fence::<R>();
        out[j] = x[j] + k[j] * a;
    }
}

/// The augmented ODE of a pack over one control period: plant (Eq. 2) and nominal
/// (observer, Eq. 25) coefficients, observer gains, the held input and filter commands.
pub(super) struct PackOde<'f, R> {
    pub(super) plant: &'f Vehicle<R>,
    pub(super) nominal: &'f Vehicle<R>,
    pub(super) l: &'f [R; 4],
    pub(super) neg_lk: &'f [R; 4],
    pub(super) tau: [R; 3],
    pub(super) psi_cmd: R,
    pub(super) u_cmd: R,
    pub(super) filter: bool,
}

impl<R: Real> PackOde<'_, R> {
    /// Derivative of the augmented state: plant (Eq. 2), observer (Eq. 25) and command
    /// filters (SPEC Section 5), with sin/cos of the state's heading given.
    #[inline(always)]
    fn deriv(&self, x: &[R; N_AUG], (sp, cp): (R, R), f: &[R; 4]) -> [R; N_AUG] {
        // Written in place: plant, observer, filters (zero rates without filters).
        let mut dx = [R::splat(0.0); N_AUG];
        let (pl, rest) = dx.split_at_mut(OBS);
        let (obs, fil) = rest.split_at_mut(FIL - OBS);
        self.plant
            .derivative_sc(&block(x, 0), sp, cp, &self.tau, f, sub(pl));
        observer_derivative(
            self.nominal,
            (self.l, self.neg_lk),
            &block(x, OBS),
            &block(x, U),
            &self.tau,
            sub(obs),
        );
        if self.filter {
            filter_derivative(&block(x, FIL), self.psi_cmd, self.u_cmd, sub(fil));
        }
        dx
    }
}

/// A slice of exactly `N` entries as an array (the caller's split fixes the length).
#[inline(always)]
pub(super) fn sub<T, const N: usize>(x: &mut [T]) -> &mut [T; N] {
    match x.try_into() {
        Ok(a) => a,
        Err(_) => unreachable!("the split has length {N}"),
    }
}

/// `N` consecutive entries of the augmented state, from index `at`.
#[inline(always)]
pub(super) fn block<T: Copy, const N: usize>(x: &[T], at: usize) -> [T; N] {
    std::array::from_fn(|i| x[at + i])
}
