//! Shared helpers for the integration tests: an independent transcription of the SPEC's
//! constants, coefficients and hydrodynamic terms (SPEC Sections 1-2), written out from
//! the text rather than through `uuv_gym::physics::model`, plus small comparison and
//! configuration helpers.
#![allow(dead_code)]

use uuv_gym::control::smc::ControllerKind;
use uuv_gym::physics::disturbance::Disturbance;
use uuv_gym::{LoopConfig, Scenario};

/// SPEC Section 1 constants.
pub const RHO: f64 = 1025.0;
pub const L: f64 = 5.3;
pub const G: f64 = 9.81;
pub const W: f64 = 53400.0;
pub const I_Z: f64 = 13587.0;

/// The nondimensional hydrodynamic derivatives of SPEC Section 1, by name.
#[derive(Debug, Clone, Copy)]
pub struct SpecCoeffs {
    pub x_udot: f64,
    pub x_rr: f64,
    pub x_vr: f64,
    pub x_vv: f64,
    pub x_ww: f64,
    pub c_d0: f64,
    pub y_vdot: f64,
    pub y_r: f64,
    pub y_wr: f64,
    pub y_v: f64,
    pub y_vw: f64,
    pub z_wdot: f64,
    pub z_rr: f64,
    pub z_vr: f64,
    pub z_w: f64,
    pub z_vv: f64,
    pub z_wn: f64,
    pub n_rdot: f64,
    pub n_r: f64,
    pub n_wr: f64,
    pub n_v: f64,
    pub n_vw: f64,
    pub n_prop: f64,
    pub w: f64,
    pub i_z: f64,
}

impl SpecCoeffs {
    /// The table of SPEC Section 1.
    pub fn nominal() -> Self {
        SpecCoeffs {
            x_udot: -7.6e-3,
            x_rr: 4.0e-3,
            x_vr: 2.0e-2,
            x_vv: 5.3e-2,
            x_ww: 1.7e-1,
            c_d0: 3.85e-3,
            y_vdot: -5.5e-2,
            y_r: 3.0e-2,
            y_wr: -1.9e-2,
            y_v: -1.0e-1,
            y_vw: 6.8e-2,
            z_wdot: -2.4e-1,
            z_rr: -7.4e-3,
            z_vr: 4.5e-2,
            z_w: -3.0e-1,
            z_vv: -6.8e-2,
            z_wn: -5.1e-3,
            n_rdot: -3.4e-3,
            n_r: -1.6e-2,
            n_wr: 7.4e-3,
            n_v: -7.4e-3,
            n_vw: -2.7e-2,
            n_prop: 0.0,
            w: W,
            i_z: I_Z,
        }
    }

    /// A copy with the coefficient `name` (SPEC spelling) multiplied by `factor`.
    pub fn scaled(&self, name: &str, factor: f64) -> Self {
        let mut c = *self;
        let field = match name {
            "X_udot" => &mut c.x_udot,
            "X_rr" => &mut c.x_rr,
            "X_vr" => &mut c.x_vr,
            "X_vv" => &mut c.x_vv,
            "X_ww" => &mut c.x_ww,
            "C_d0" => &mut c.c_d0,
            "Y_vdot" => &mut c.y_vdot,
            "Y_r" => &mut c.y_r,
            "Y_wr" => &mut c.y_wr,
            "Y_v" => &mut c.y_v,
            "Y_vw" => &mut c.y_vw,
            "Z_wdot" => &mut c.z_wdot,
            "Z_rr" => &mut c.z_rr,
            "Z_vr" => &mut c.z_vr,
            "Z_w" => &mut c.z_w,
            "Z_vv" => &mut c.z_vv,
            "Z_wn" => &mut c.z_wn,
            "N_rdot" => &mut c.n_rdot,
            "N_r" => &mut c.n_r,
            "N_wr" => &mut c.n_wr,
            "N_v" => &mut c.n_v,
            "N_vw" => &mut c.n_vw,
            "N_prop" => &mut c.n_prop,
            "W" => &mut c.w,
            "I_z" => &mut c.i_z,
            _ => panic!("unknown coefficient {name}"),
        };
        *field *= factor;
        c
    }

    /// Scale factor rho/2 L^n.
    pub fn r(n: i32) -> f64 {
        RHO / 2.0 * L.powi(n)
    }

    pub fn m(&self) -> f64 {
        self.w / G
    }
    pub fn m11(&self) -> f64 {
        self.m() - Self::r(3) * self.x_udot
    }
    pub fn m22(&self) -> f64 {
        self.m() - Self::r(3) * self.y_vdot
    }
    pub fn m33(&self) -> f64 {
        self.m() - Self::r(3) * self.z_wdot
    }
    pub fn i11(&self) -> f64 {
        self.i_z - Self::r(5) * self.n_rdot
    }

    /// The individual terms of F_u (SPEC Section 2), for sums and magnitude scales.
    pub fn f_u_terms(&self, u: f64, v: f64, w: f64, r: f64) -> [f64; 6] {
        let (r2, r3, r4) = (Self::r(2), Self::r(3), Self::r(4));
        [
            self.m() * v * r,
            r4 * self.x_rr * r * r,
            r3 * self.x_vr * v * r,
            r2 * self.x_vv * v * v,
            r2 * self.x_ww * w * w,
            -r2 * self.c_d0 * u * u.abs(),
        ]
    }
    pub fn f_v_terms(&self, u: f64, v: f64, w: f64, r: f64) -> [f64; 5] {
        let (r2, r3) = (Self::r(2), Self::r(3));
        [
            r3 * self.y_r * u * r,
            r3 * self.y_wr * w * r,
            -self.m() * u * r,
            r2 * self.y_v * u * v,
            r2 * self.y_vw * v * w,
        ]
    }
    pub fn f_w_terms(&self, u: f64, v: f64, w: f64, r: f64) -> [f64; 5] {
        let (r2, r3, r4) = (Self::r(2), Self::r(3), Self::r(4));
        [
            r4 * self.z_rr * r * r,
            r3 * self.z_vr * v * r,
            r2 * self.z_w * u * w,
            r2 * self.z_vv * v * v,
            r2 * self.z_wn * u * w,
        ]
    }
    pub fn f_r_terms(&self, u: f64, v: f64, w: f64, r: f64) -> [f64; 5] {
        let (r3, r4) = (Self::r(3), Self::r(4));
        [
            r4 * self.n_r * u * r,
            r4 * self.n_wr * w * r,
            r3 * self.n_v * u * v,
            r3 * self.n_vw * v * w,
            r3 * self.n_prop * u * u,
        ]
    }

    pub fn f_u(&self, u: f64, v: f64, w: f64, r: f64) -> f64 {
        self.f_u_terms(u, v, w, r).iter().sum()
    }
    pub fn f_v(&self, u: f64, v: f64, w: f64, r: f64) -> f64 {
        self.f_v_terms(u, v, w, r).iter().sum()
    }
    pub fn f_w(&self, u: f64, v: f64, w: f64, r: f64) -> f64 {
        self.f_w_terms(u, v, w, r).iter().sum()
    }
    pub fn f_r(&self, u: f64, v: f64, w: f64, r: f64) -> f64 {
        self.f_r_terms(u, v, w, r).iter().sum()
    }

    /// Time derivative of F_u, F_v, F_w, F_r along nu' = `dnu` at nu = `nu` (chain rule with
    /// central differences; relative accuracy ~1e-9, ample for tolerance terms).
    pub fn f_dot(&self, nu: [f64; 4], dnu: [f64; 4]) -> [f64; 4] {
        let eval = |n: [f64; 4]| {
            [
                self.f_u(n[0], n[1], n[2], n[3]),
                self.f_v(n[0], n[1], n[2], n[3]),
                self.f_w(n[0], n[1], n[2], n[3]),
                self.f_r(n[0], n[1], n[2], n[3]),
            ]
        };
        let mut out = [0.0; 4];
        for j in 0..4 {
            let h = 1e-6 * (1.0 + nu[j].abs());
            let mut a = nu;
            let mut b = nu;
            a[j] += h;
            b[j] -= h;
            let (fa, fb) = (eval(a), eval(b));
            for i in 0..4 {
                out[i] += (fa[i] - fb[i]) / (2.0 * h) * dnu[j];
            }
        }
        out
    }

    /// Plant derivative of SPEC Section 2, written out independently.
    pub fn derivative(&self, s: &[f64; 8], tau: &[f64; 3], f: &[f64; 4]) -> [f64; 8] {
        let (psi, u, v, w, r) = (s[3], s[4], s[5], s[6], s[7]);
        [
            u * psi.cos() - v * psi.sin(),
            u * psi.sin() + v * psi.cos(),
            w,
            r,
            (self.f_u(u, v, w, r) + tau[0] + f[0]) / self.m11(),
            (self.f_v(u, v, w, r) + f[1]) / self.m22(),
            (self.f_w(u, v, w, r) + tau[2] + f[2]) / self.m33(),
            (self.f_r(u, v, w, r) + tau[1] + f[3]) / self.i11(),
        ]
    }
}

/// Relative difference |a - b| / max(|b|, floor).
pub fn rel(a: f64, b: f64, floor: f64) -> f64 {
    (a - b).abs() / b.abs().max(floor)
}

/// Asserts |a - b| <= tol * max(|b|, floor), with a message naming `what`.
#[track_caller]
pub fn assert_rel(a: f64, b: f64, tol: f64, floor: f64, what: &str) {
    let r = rel(a, b, floor);
    assert!(
        r <= tol,
        "{what}: got {a:e}, expected {b:e} (relative difference {r:e} > {tol:e})"
    );
}

/// The paper configuration of a scenario with a controller and no disturbance.
pub fn quiet(scenario: Scenario, controller: ControllerKind) -> LoopConfig {
    LoopConfig {
        disturbance: Disturbance::none(),
        ..LoopConfig::paper(scenario, controller)
    }
}

/// All three controllers.
pub const CONTROLLERS: [ControllerKind; 3] = [
    ControllerKind::Smc,
    ControllerKind::SmcDo,
    ControllerKind::OpsmcDo,
];
