//! The simplified 4-DOF NPS AUV II plant of the paper's Eq. (2) (SPEC Section 2).
//!
//! State `eta = (x, y, z, psi)` (north, east, depth positive down, heading) and
//! `nu = (u, v, w, r)` (surge, sway, heave, yaw rate); input [`Tau`] (tau_u, tau_r, tau_w,
//! by name); disturbance `f = (f_u, f_v, f_w, f_r)`. The hydrodynamic terms
//! `F_u, F_v, F_w, F_r` are shared with the controller (Eqs. 12, 16, 20) and the observer
//! (Eq. 25), which evaluate them on the nominal [`Vehicle`]. Also the validity envelope of
//! SPEC Section 2 (revision 2), [`in_envelope`].

use crate::math::lanes::{Mask, Real};
use crate::physics::params::{Coefficients, GRAVITY, LENGTH, RHO};

/// The control input tau of Eq. (2), by channel. The underactuated vehicle has no sway
/// input. Outputs that store it as three numbers (the `tau`, `tau_nom` columns, the
/// ISV metrics) use the order of [`Tau::to_array`]: tau_u, tau_r, tau_w.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct Tau {
    /// Surge force tau_u [N].
    pub u: f64,
    /// Yaw moment tau_r [N m].
    pub r: f64,
    /// Heave force tau_w [N].
    pub w: f64,
}

impl Tau {
    /// No input.
    pub const ZERO: Tau = Tau::new(0.0, 0.0, 0.0);

    /// An input from surge force `u` [N], yaw moment `r` [N m] and heave force `w` [N].
    #[inline]
    pub const fn new(u: f64, r: f64, w: f64) -> Self {
        Tau { u, r, w }
    }

    /// From `[tau_u, tau_r, tau_w]` (the output column order).
    #[inline]
    pub const fn from_array([u, r, w]: [f64; 3]) -> Self {
        Tau { u, r, w }
    }

    /// As `[tau_u, tau_r, tau_w]` (the output column order).
    #[inline]
    pub const fn to_array(self) -> [f64; 3] {
        [self.u, self.r, self.w]
    }

    /// Each channel mapped by `f`.
    #[inline]
    pub fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Tau::new(f(self.u), f(self.r), f(self.w))
    }

    /// Channel by channel `f(self, other)`.
    #[inline]
    pub fn zip_with(self, other: Tau, f: impl Fn(f64, f64) -> f64) -> Self {
        Tau::new(f(self.u, other.u), f(self.r, other.r), f(self.w, other.w))
    }
}

impl From<[f64; 3]> for Tau {
    fn from(a: [f64; 3]) -> Self {
        Tau::from_array(a)
    }
}

impl From<Tau> for [f64; 3] {
    fn from(t: Tau) -> Self {
        t.to_array()
    }
}

/// Index of x in the 8-element plant state.
pub const X: usize = 0;
/// Index of y.
pub const Y: usize = 1;
/// Index of z.
pub const Z: usize = 2;
/// Index of psi.
pub const PSI: usize = 3;
/// Index of u.
pub const U: usize = 4;
/// Index of v.
pub const V: usize = 5;
/// Index of w.
pub const W: usize = 6;
/// Index of r.
pub const R: usize = 7;

/// Calls the macro `$cb` with every field of [`Vehicle`]: the one list from which
/// [`Vehicle::splat`], [`Vehicle::gather`] and [`Vehicle::same_bits`] are written (the
/// first two build the struct, so the compiler checks that the list is complete).
macro_rules! vehicle_fields {
    ($cb:ident) => {
        $cb!(
            m, m11, m22, m33, i11, inv_m11, inv_m22, inv_m33, inv_i11, xrr, xvr, xvv, xww, cd, yr,
            ywr, yv, yvw, zrr, zvr, zw_wn, zvv, nr, nwr, nv, nvw, nprop
        )
    };
}

/// A vehicle: the coefficient set with its scale factors and effective inertias
/// precomputed (SPEC Section 1). The products `r_n * coefficient` are folded once here so
/// that each `F_*` costs a handful of multiply-adds.
///
/// `R` is `f64` for one vehicle; `Vehicle<Lanes<N>>` holds N vehicles' coefficients side
/// by side ([`Vehicle::gather`]) for the batch's SIMD packs, evaluated by the same code.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Vehicle<R = f64> {
    /// Mass m = W / g [kg].
    pub m: R,
    /// Surge inertia m11 = m - r3 X_udot [kg].
    pub m11: R,
    /// Sway inertia m22 = m - r3 Y_vdot [kg].
    pub m22: R,
    /// Heave inertia m33 = m - r3 Z_wdot [kg].
    pub m33: R,
    /// Yaw inertia I11 = I_z - r5 N_rdot [kg m^2].
    pub i11: R,
    /// 1/m11 [1/kg] (divisions folded into multiplications).
    pub inv_m11: R,
    /// 1/m22 [1/kg].
    pub inv_m22: R,
    /// 1/m33 [1/kg].
    pub inv_m33: R,
    /// 1/I11 [1/(kg m^2)].
    pub inv_i11: R,
    // Folded products (r_n * coefficient).
    xrr: R,
    xvr: R,
    xvv: R,
    xww: R,
    cd: R,
    yr: R,
    ywr: R,
    yv: R,
    yvw: R,
    zrr: R,
    zvr: R,
    zw_wn: R,
    zvv: R,
    nr: R,
    nwr: R,
    nv: R,
    nvw: R,
    nprop: R,
}

/// Scale factors r2, r3, r4, r5 = rho/2 L^n.
pub const fn scale_factors() -> [f64; 4] {
    let h = 0.5 * RHO;
    let l2 = LENGTH * LENGTH;
    [h * l2, h * l2 * LENGTH, h * l2 * l2, h * l2 * l2 * LENGTH]
}

/// The nominal NPS AUV II vehicle that guidance, controller and observer use (SPEC
/// Section 2: a perturbation is plant-only), shared by every closed loop.
pub static NOMINAL: Vehicle = Vehicle::new(&Coefficients::nps_auv_ii());

impl Default for Vehicle {
    fn default() -> Self {
        Vehicle::new(&Coefficients::nps_auv_ii())
    }
}

impl Vehicle {
    /// Builds a vehicle from a coefficient set (nominal or perturbed); `const`, so that
    /// [`NOMINAL`] is computed at compile time (IEEE operations, the same bits as at run
    /// time).
    pub const fn new(c: &Coefficients) -> Self {
        let [r2, r3, r4, r5] = scale_factors();
        let m = c.w / GRAVITY;
        let (m11, m22, m33, i11) = (
            m - r3 * c.x_udot,
            m - r3 * c.y_vdot,
            m - r3 * c.z_wdot,
            c.i_z - r5 * c.n_rdot,
        );
        Vehicle {
            m,
            m11,
            m22,
            m33,
            i11,
            inv_m11: 1.0 / m11,
            inv_m22: 1.0 / m22,
            inv_m33: 1.0 / m33,
            inv_i11: 1.0 / i11,
            xrr: r4 * c.x_rr,
            xvr: r3 * c.x_vr,
            xvv: r2 * c.x_vv,
            xww: r2 * c.x_ww,
            cd: r2 * c.c_d0,
            yr: r3 * c.y_r,
            ywr: r3 * c.y_wr,
            yv: r2 * c.y_v,
            yvw: r2 * c.y_vw,
            zrr: r4 * c.z_rr,
            zvr: r3 * c.z_vr,
            zw_wn: r2 * c.z_w + r2 * c.z_wn,
            zvv: r2 * c.z_vv,
            nr: r4 * c.n_r,
            nwr: r4 * c.n_wr,
            nv: r3 * c.n_v,
            nvw: r3 * c.n_vw,
            nprop: r3 * c.n_prop,
        }
    }

    /// Whether every coefficient has the bits of `other`'s.
    pub fn same_bits(&self, other: &Vehicle) -> bool {
        macro_rules! same {
            ($($f:ident),*) => { true $(&& self.$f.to_bits() == other.$f.to_bits())* };
        }
        vehicle_fields!(same)
    }

    /// Effective inertias (m11, m22, m33, I11) in the order u, v, w, r.
    #[inline]
    pub fn inertias(&self) -> [f64; 4] {
        [self.m11, self.m22, self.m33, self.i11]
    }

    /// Plant derivative of Eq. (2): writes `ds/dt` for state `s`, input
    /// `tau` and disturbance `f = (f_u, f_v, f_w, f_r)`.
    #[inline(always)]
    pub fn derivative(&self, s: &[f64; 8], tau: &Tau, f: &[f64; 4], ds: &mut [f64; 8]) {
        let (sp, cp) = crate::math::kernels::sin_cos(s[PSI]);
        self.derivative_sc(s, sp, cp, &tau.to_array(), f, ds);
    }
}

impl<R: Real> Vehicle<R> {
    /// Vehicles' coefficients side by side, lane i from `v(i)`.
    #[inline(always)]
    pub fn gather<'a>(v: impl Fn(usize) -> &'a Vehicle) -> Self {
        macro_rules! gather_fields {
            ($($f:ident),*) => { Vehicle { $($f: R::from_fn(|i| v(i).$f),)* } };
        }
        vehicle_fields!(gather_fields)
    }
}

impl<R: Real> Vehicle<R> {
    /// One vehicle's coefficients in every lane.
    #[inline(always)]
    pub fn splat(v: &Vehicle) -> Self {
        macro_rules! splat_fields {
            ($($f:ident),*) => { Vehicle { $($f: R::splat(v.$f),)* } };
        }
        vehicle_fields!(splat_fields)
    }

    /// Surge hydrodynamics F_u (SPEC Section 2), with hull drag -r2 C_d0 u|u|.
    ///
    /// F_u .. F_r are each a sum of coefficient × (velocity product), the product formed
    /// first: the plant's and the observer's derivatives of one RK stage then share
    /// products such as v r and r r (the compiler forms each once).
    #[inline(always)]
    pub fn f_u(&self, u: R, v: R, w: R, r: R) -> R {
        self.m * (v * r)
            + self.xrr * (r * r)
            + self.xvr * (v * r)
            + self.xvv * (v * v)
            + self.xww * (w * w)
            - self.cd * (u * u.abs())
    }

    /// Sway hydrodynamics F_v.
    #[inline(always)]
    pub fn f_v(&self, u: R, v: R, w: R, r: R) -> R {
        self.yr * (u * r) + self.ywr * (w * r) - self.m * (u * r)
            + self.yv * (u * v)
            + self.yvw * (v * w)
    }

    /// Heave hydrodynamics F_w (Z_w and Z_wn both multiply u w).
    #[inline(always)]
    pub fn f_w(&self, u: R, v: R, w: R, r: R) -> R {
        self.zrr * (r * r) + self.zvr * (v * r) + self.zw_wn * (u * w) + self.zvv * (v * v)
    }

    /// Yaw hydrodynamics F_r.
    #[inline(always)]
    pub fn f_r(&self, u: R, v: R, w: R, r: R) -> R {
        self.nr * (u * r)
            + self.nwr * (w * r)
            + self.nv * (u * v)
            + self.nvw * (v * w)
            + self.nprop * (u * u)
    }

    /// [`Vehicle::derivative`] with sin(psi), cos(psi) given.
    #[inline(always)]
    /// `tau` is (tau_u, tau_r, tau_w), the order of [`Tau::to_array`].
    pub fn derivative_sc(
        &self,
        s: &[R; 8],
        sp: R,
        cp: R,
        tau: &[R; 3],
        f: &[R; 4],
        ds: &mut [R; 8],
    ) {
        let (u, v, w, r) = (s[U], s[V], s[W], s[R]);
        let [f_u, f_v, f_w, f_r] = *f;
        let [tau_u, tau_r, tau_w] = *tau;
        ds[X] = u * cp - v * sp;
        ds[Y] = u * sp + v * cp;
        ds[Z] = w;
        ds[PSI] = r;
        ds[U] = (self.f_u(u, v, w, r) + tau_u + f_u) * self.inv_m11;
        ds[V] = (self.f_v(u, v, w, r) + f_v) * self.inv_m22;
        ds[W] = (self.f_w(u, v, w, r) + tau_w + f_w) * self.inv_m33;
        ds[R] = (self.f_r(u, v, w, r) + tau_r + f_r) * self.inv_i11;
    }
}

/// Validity envelope of Eq. (2) (SPEC Section 2, revision 2): lowest surge speed u [m/s].
/// The model is a forward-speed model (anti-damped in reverse, undamped at u = 0).
pub const ENVELOPE_U_MIN: f64 = 0.0;
/// Validity envelope: highest surge speed u [m/s].
pub const ENVELOPE_U_MAX: f64 = 25.0;
/// Validity envelope: largest |v| (sway speed) [m/s].
pub const ENVELOPE_V_MAX: f64 = 10.0;
/// Validity envelope: largest |w| (heave speed) [m/s].
pub const ENVELOPE_W_MAX: f64 = 10.0;
/// Validity envelope: largest |r| (yaw rate) [rad/s].
pub const ENVELOPE_R_MAX: f64 = 5.0;

/// Whether the plant state `s = (x, y, z, psi, u, v, w, r)` is inside the validity
/// envelope (SPEC Section 2, revision 2): every entry finite, `0 <= u <= 25`,
/// `|v| <= 10`, `|w| <= 10` [m/s] and `|r| <= 5` [rad/s].
#[inline(always)]
pub fn in_envelope(s: &[f64; 8]) -> bool {
    // `&`, not `&&`: the same answer without branches (checked every control period).
    let mut finite = true;
    for q in s {
        finite &= q.is_finite();
    }
    finite
        & (ENVELOPE_U_MIN <= s[U])
        & (s[U] <= ENVELOPE_U_MAX)
        & (s[V].abs() <= ENVELOPE_V_MAX)
        & (s[W].abs() <= ENVELOPE_W_MAX)
        & (s[R].abs() <= ENVELOPE_R_MAX)
}

/// Smallest signed angle: wraps `a` to (-pi, pi] (Fossen's `ssa`, SPEC's `wrap`).
/// Values already in range are returned unchanged, bit for bit.
#[inline(always)]
pub fn ssa<R: Real>(a: R) -> R {
    use std::f64::consts::{PI, TAU};
    let inside = a.gt(R::splat(-PI)).and(a.le(R::splat(PI)));
    if inside.all() {
        return a;
    }
    // ceil(q) = -floor(-q), exactly.
    let q = (a - R::splat(PI)) / R::splat(TAU);
    let out = a - R::splat(TAU) * -(-q).floor();
    // Guard against round-off landing exactly on -pi.
    let out = R::select(out.le(R::splat(-PI)), out + R::splat(TAU), out);
    R::select(inside, a, out)
}

/// sin and cos of `psi`, given `(s0, c0)` = sin and cos of a nearby `psi0`: for
/// |psi - psi0| < 0.02 rad by rotating with a Taylor series of the difference (truncation
/// below 1e-20, so the result is within a few ulp of `psi.sin_cos()`), else directly.
/// The series' factors 1/6, 1/20, ... are multiplications by the rounded reciprocals (no
/// division: a relative change of at most 2^-53 in each term of a series whose
/// correction terms are below 7e-5, far below an ulp of the result).
/// The RK stages of one step differ in heading by h r / 2 or h r, so three of their four
/// sin/cos evaluations reduce to a few multiply-adds.
#[inline(always)]
pub fn sin_cos_near<R: Real>(psi: R, psi0: R, s0: R, c0: R) -> (R, R) {
    let d = psi - psi0;
    let near = d.abs().lt(R::splat(0.02));
    let d2 = d * d;
    let one = R::splat(1.0);
    let sd = d
        * (one
            - d2 * R::splat(1.0 / 6.0)
                * (one - d2 * R::splat(1.0 / 20.0) * (one - d2 * R::splat(1.0 / 42.0))));
    let cd = one
        - d2 * R::splat(0.5)
            * (one
                - d2 * R::splat(1.0 / 12.0)
                    * (one - d2 * R::splat(1.0 / 30.0) * (one - d2 * R::splat(1.0 / 56.0))));
    let rotated = (s0 * cd + c0 * sd, c0 * cd - s0 * sd);
    if near.all() {
        rotated
    } else {
        let (s, c) = crate::math::kernels::sin_cos(psi);
        (R::select(near, rotated.0, s), R::select(near, rotated.1, c))
    }
}
