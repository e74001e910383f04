//! The controller's evaluation at a control sample for one loop or a pack of L loops in
//! SIMD lanes (SPEC Sections 4-7): PPG guidance (Eqs. 3-7), the reference derivatives
//! (SPEC Section 5), the SMC laws (Eqs. 10-20) with the observer estimate (Eq. 25), the
//! input optimisation (Eq. 23) and the optional saturation, with the same operations in
//! every lane.

use crate::control::filter::{filter_accel, DerivativeMode, DifferenceState, References};
use crate::control::guidance::{ppg_lanes, AngleCache, GuidanceOutput};
use crate::control::smc::{smc_lanes, ControllerKind, SmcOutput};
use crate::math::kernels;
use crate::math::lanes::{finite_probe, Mask, Real};
use crate::mission::reference::{RefPoint, PATH_ANGLES};
use crate::physics::model::{ssa, Tau, Vehicle, NOMINAL};
use crate::physics::params::Gains;

use super::loop_config::{FIL, OBS};
use super::vehicle::{ClosedLoop, Evaluation, PendingSample};

/// Everything the controller computes at the current samples of the loops of `loops`
/// (the `Some` entries, 1 to `L`, first), side by side in the `L = R::LANES` lanes of
/// `R`: the reference (per loop, the sines and cosines of the paths' angles side by side,
/// see [`Track::angles`]), guidance (Eqs. 3-7), references (SPEC Section 5), SMC
/// (Eqs. 10-20) with the observer estimate, OPSMC (Eq. 23) and saturation; writes loop
/// i's [`Evaluation`] into `out[i]` (when `Some`; with `only_finite`, only when it is
/// finite). Returns per loop whether its evaluation is finite: the guidance errors
/// (x_e, y_e, z_e), `tau_base`, `tau_opt` and the observer estimate `fhat` (false past the
/// last loop). The loops must share the guidance law, derivative mode, controller and dt
/// (a batch's do). [`ClosedLoop::evaluate`] is this with `R = f64`.
#[inline(always)]
pub fn evaluate_pack<R: Real, const L: usize>(
    loops: &[Option<&ClosedLoop>; L],
    out: &mut [Option<&mut Evaluation>; L],
    only_finite: bool,
    angles: &mut AngleCache<R>,
) -> [bool; L] {
    let n = loops.iter().take_while(|c| c.is_some()).count();
    debug_assert!(R::LANES == L && n >= 1);
    if n == 0 {
        return [false; L];
    }
    // Each lane's loop, looked up once (lanes past the loops present repeat loop 0).
    let lanes: [&ClosedLoop; L] = std::array::from_fn(|i| match loops[if i < n { i } else { 0 }] {
        Some(c) => c,
        None => unreachable!("lanes map to the loops present"),
    });
    let c0 = lanes[0];
    let (law, derivative, controller, dt) = (c0.guidance, c0.derivative, c0.controller, c0.dt);
    let ts: [f64; L] = std::array::from_fn(|i| lanes[i].t());
    // The paths' angles, their sines and cosines side by side over the lanes (the kernel
    // of Track::eval, so the same bits), then each lane's path (a loop, not `from_fn`:
    // the paths' evaluations are then compiled into this function for its vector unit,
    // not into a closure of portable code).
    let mut angles_at = [[0.0; L]; PATH_ANGLES];
    let mut used = 0;
    for (i, &t) in ts.iter().enumerate() {
        let (a, u) = lanes[i].path.angles(t);
        for (col, x) in angles_at.iter_mut().zip(a) {
            col[i] = x;
        }
        used = used.max(u);
    }
    // Written out, not a loop over the angles: each sin_cos is then compiled for the
    // vector unit (a loop of them is split into lanes).
    let mut sc = [(R::splat(0.0), R::splat(1.0)); PATH_ANGLES];
    if used > 0 {
        sc[0] = kernels::sin_cos(R::from_fn(|i| angles_at[0][i]));
    }
    if used > 1 {
        sc[1] = kernels::sin_cos(R::from_fn(|i| angles_at[1][i]));
    }
    if used > 2 {
        sc[2] = kernels::sin_cos(R::from_fn(|i| angles_at[2][i]));
    }
    let mut path_sc = [[(0.0, 1.0); PATH_ANGLES]; L];
    for (j, &(sn, cs)) in sc.iter().enumerate().take(used) {
        for (i, p) in path_sc.iter_mut().enumerate() {
            p[j] = (sn.lane(i), cs.lane(i));
        }
    }
    let mut rps = [RefPoint::default(); L];
    for (i, r) in rps.iter_mut().enumerate() {
        *r = lanes[i].path.eval_sc(ts[i], &path_sc[i]);
    }
    // A loop for the reason of OPSMC's below (at 8 lanes, `from_fn` over a closure is
    // left out of line).
    let (mut p, mut dp, mut ddp) = ([R::splat(0.0); 3], [R::splat(0.0); 3], [R::splat(0.0); 3]);
    for c in 0..3 {
        p[c] = R::from_fn(|i| rps[i].p[c]);
        dp[c] = R::from_fn(|i| rps[i].dp[c]);
        ddp[c] = R::from_fn(|i| rps[i].ddp[c]);
    }
    let xs = |j: usize| R::from_fn(|i| lanes[i].x[j]);
    let s: [R; 8] = std::array::from_fn(xs);
    let gg = |f: &dyn Fn(&Gains) -> f64| R::from_fn(|i| f(&lanes[i].gains));
    let kg = [
        gg(&|g| g.guidance.k_x1),
        gg(&|g| g.guidance.k_x2),
        gg(&|g| g.guidance.k_y1),
        gg(&|g| g.guidance.k_y2),
    ];
    let [xe, ye, ze, theta, theta_dot, psi_d, u_d] =
        ppg_lanes(law, kg, &s, (&p, &dp, &ddp), angles);
    let mut diff_next: [DifferenceState; L] = std::array::from_fn(|i| lanes[i].diff);
    let (refs, psi_cmd): ([R; 5], R) = match derivative {
        DerivativeMode::Filter => {
            // The filters start at the first sample's raw guidance, with zero rates.
            let first = R::mask_from_fn(|i| lanes[i].k == 0);
            let zero = R::splat(0.0);
            let psi_f = R::select(first, psi_d, xs(FIL));
            let psi_f_dot = R::select(first, zero, xs(FIL + 1));
            let u_f = R::select(first, u_d, xs(FIL + 2));
            let u_f_dot = R::select(first, zero, xs(FIL + 3));
            let psi_cmd = psi_f + ssa(psi_d - psi_f);
            let r_dot = filter_accel(psi_f, psi_f_dot, psi_cmd);
            ([psi_f, psi_f_dot, r_dot, u_f, u_f_dot], psi_cmd)
        }
        DerivativeMode::Difference => {
            let mut refs = [[0.0; 5]; L];
            for (i, (r, d)) in refs.iter_mut().zip(diff_next.iter_mut()).enumerate() {
                let (rf, next) = lanes[i].diff.next(psi_d.lane(i), u_d.lane(i), dt);
                *r = [rf.psi, rf.r, rf.r_dot, rf.u, rf.u_dot];
                *d = next;
            }
            (
                std::array::from_fn(|c| R::from_fn(|i| refs[i][c])),
                R::splat(0.0),
            )
        }
    };
    let fhat: [R; 4] = std::array::from_fn(|c| xs(OBS + 4 + c));
    let used = if controller.uses_observer() {
        fhat
    } else {
        [R::splat(0.0); 4]
    };
    let kc = [
        gg(&|g| g.controller.k_u),
        gg(&|g| g.controller.k_psi),
        gg(&|g| g.controller.k_s1),
        gg(&|g| g.controller.k_z),
        gg(&|g| g.controller.k_s2),
    ];
    let nominal = Vehicle::<R>::splat(&NOMINAL);
    let (tau_nom, [u_e, psi_e, s_psi, s_z]) =
        smc_lanes(&nominal, kc, &s, &refs, (&p, &dp, &ddp), &used);
    let tau_opt = match controller {
        ControllerKind::OpsmcDo => {
            // OPSMC (Eq. 23): the previous output is tau_nom itself at the first sample.
            let parts: [(f64, f64, f64, Option<Tau>); L] =
                std::array::from_fn(|i| lanes[i].opsmc.parts());
            let w1 = R::from_fn(|i| parts[i].0);
            let w2 = R::from_fn(|i| parts[i].1);
            let sum = R::from_fn(|i| parts[i].2);
            let has = R::mask_from_fn(|i| parts[i].3.is_some());
            // A loop, not `from_fn(|c| ..)`: the compiler leaves that closure out of line,
            // compiled for the portable level rather than this function's vector unit.
            let mut opt = [R::splat(0.0); 3];
            for (c, o) in opt.iter_mut().enumerate() {
                let prev = R::from_fn(|i| parts[i].3.map_or(0.0, |t| t.to_array()[c]));
                let prev = R::select(has, prev, tau_nom[c]);
                *o = (w1 * tau_nom[c] + w2 * prev) / sum;
            }
            opt
        }
        _ => tau_nom,
    };
    let tau_base: [R; 3] = match c0.limits {
        None => tau_opt,
        Some(_) => {
            let has = R::mask_from_fn(|i| lanes[i].limits.is_some());
            // A loop for the reason of OPSMC's above.
            let mut base = tau_opt;
            for (c, b) in base.iter_mut().enumerate() {
                let l = R::from_fn(|i| lanes[i].limits.map_or(0.0, |t| t.to_array()[c]));
                *b = R::select(has, tau_opt[c].clamp_(-l, l), tau_opt[c]);
            }
            base
        }
    };
    // Finite in every lane exactly when the sum is 0 (see `finite_probe`).
    let d = finite_probe::<R>;
    let acc = d(xe) + d(ye) + d(ze);
    let acc = acc + d(tau_base[0]) + d(tau_base[1]) + d(tau_base[2]);
    let acc = acc + d(tau_opt[0]) + d(tau_opt[1]) + d(tau_opt[2]);
    let acc = acc + d(fhat[0]) + d(fhat[1]) + d(fhat[2]) + d(fhat[3]);
    let finite = acc.eq(R::splat(0.0));
    let finite: [bool; L] = std::array::from_fn(|i| i < n && finite.lane(i));
    // Each output's lanes stored once, then read per loop (a lane index that varies at
    // run time would otherwise re-store the whole vector for every loop).
    let col = |v: R| -> [f64; L] { std::array::from_fn(|i| v.lane(i)) };
    let cols = |v: &[R]| -> [[f64; L]; 8] {
        std::array::from_fn(|c| v.get(c).map_or([0.0; L], |&x| col(x)))
    };
    let g = cols(&[xe, ye, ze, theta, theta_dot, psi_d, u_d]);
    let rf = cols(&refs);
    let sm = cols(&[u_e, psi_e, s_psi, s_z, psi_cmd]);
    let (tau_nom, tau_base, tau_opt) = (cols(&tau_nom), cols(&tau_base), cols(&tau_opt));
    let tau3 = |v: &[[f64; L]; 8], i: usize| Tau::new(v[0][i], v[1][i], v[2][i]);
    for (i, slot) in out.iter_mut().enumerate().take(n) {
        let Some(ev) = slot else {
            continue;
        };
        if only_finite && !finite[i] {
            continue;
        }
        // Field by field into the env's evaluation (a whole `Evaluation` value built on
        // the stack and then copied takes twice the stores). The pattern names every field
        // (no `..`): a field added to either struct fails to compile here until it is
        // assigned too.
        let Evaluation {
            sample:
                PendingSample {
                    t,
                    state,
                    guidance,
                    reference,
                    refs,
                    smc,
                    tau_base: base,
                    fhat: fh,
                },
            tau_opt: opt,
            psi_cmd: cmd,
            diff_next: next,
        } = &mut **ev;
        *t = ts[i];
        // The plant state and the observer's estimate are the loop's own entries (as
        // gathered into `s` and `fhat` above): copied from there as blocks.
        let x = lanes[i].x.as_slice();
        state.copy_from_slice(&x[..8]);
        fh.copy_from_slice(&x[OBS + 4..FIL]);
        *guidance = GuidanceOutput {
            xe: g[0][i],
            ye: g[1][i],
            ze: g[2][i],
            theta: g[3][i],
            theta_dot: g[4][i],
            psi_d: g[5][i],
            u_d: g[6][i],
        };
        *reference = rps[i];
        *refs = References {
            psi: rf[0][i],
            r: rf[1][i],
            r_dot: rf[2][i],
            u: rf[3][i],
            u_dot: rf[4][i],
        };
        *smc = SmcOutput {
            tau: tau3(&tau_nom, i),
            u_e: sm[0][i],
            psi_e: sm[1][i],
            s_psi: sm[2][i],
            s_z: sm[3][i],
        };
        *base = tau3(&tau_base, i);
        *opt = tau3(&tau_opt, i);
        *cmd = sm[4][i];
        *next = diff_next[i];
    }
    finite
}
