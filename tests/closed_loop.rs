//! Closed-loop error dynamics of SPEC Section 6 on the nominal plant.
//!
//! In continuous time the laws give u_e' = -k_u u_e, s_psi' = -k_s1 s_psi and
//! s_z' = -k_s2 s_z. Under zero-order hold (SPEC Section 8) tau is held over [t_k, t_k+dt]
//! while the plant's own F_*, the true disturbance and the references keep moving, so one
//! period gives, for sigma = k_p (y - y_d) + (y' - y_d') (heading: y = psi, k_p = k_psi;
//! depth: y = z, k_p = k_z) and sigma = u - u_d (surge: k_p = 0, y' = u):
//!
//!   sigma(k+1) = e^{-lambda dt} sigma(k) + dt e_k - R_k + D_k,
//!   D_k = dt^2/2 ( k_p y''_k + (F_dot_k + f_dot_k)/m - lambda^2 sigma(k) ) + O(dt^3),
//!
//! with
//! * e_k = (tau_k - tau_nom,k + f_k - fhat_k)/m the known acceleration mismatch at the
//!   sample (zero for "smc" and "smc_do" without disturbance; f/m for "smc" with one;
//!   the observer's residual for "smc_do" with one; plus the input optimisation's change
//!   of tau for "opsmc_do");
//! * R_k = k_p [y_d(k+1) - y_d(k) - dt y_d'(k)] + [y_d'(k+1) - y_d'(k) - dt y_d''(k)] the
//!   reference's own departure from its Taylor line over the period (zero for the
//!   analytic linear z_d; read from the recorded filter states for heading and speed);
//! * y''_k the plant acceleration at the sample, F_dot the rate of the nominal F_* along
//!   the motion, f_dot the rate of the true disturbance.
//!
//! The tests check |D_k| against the absolute value of its leading term, with a 25%
//! margin for the O(dt^3) remainder, at every sample; that the signed leading term
//! explains D_k to within a quarter of that size (after the start-up sample, where the
//! heading loop starts from rest and the cross-coupled O(dt^3) terms are largest); that a
//! rate 15% off would be rejected; and that "opsmc_do" does not obey the plain SMC
//! dynamics without its e_k term (Eq. 23 changes the applied tau), nor "smc_do" under the
//! paper disturbance without the observer's residual.

mod common;

use common::{SpecCoeffs, CONTROLLERS};
use uuv_gym::control::smc::ControllerKind;
use uuv_gym::physics::disturbance::Disturbance;
use uuv_gym::Tau;
use uuv_gym::{ClosedLoop, Input, LoopConfig, Sample, Scenario};

const SURGE: usize = 0;
const HEADING: usize = 1;
const DEPTH: usize = 2;

fn samples(cfg: &LoopConfig, n: usize) -> Vec<Sample> {
    let mut cl = ClosedLoop::new(cfg).unwrap();
    (0..n)
        .map(|_| cl.step(Input::Residual(Tau::ZERO)).expect("valid"))
        .collect()
}

/// One period of one channel: the observed sigma(k+1), the prediction terms and the ZOH
/// tolerance.
struct Period {
    sigma0: f64,
    sigma1: f64,
    /// dt e_k.
    forcing: f64,
    /// R_k.
    remainder: f64,
    /// The signed leading term of D_k.
    lead: f64,
    /// The leading term of |D_k|: dt^2/2 (k_p |y''| + |F_dot + f_dot|/m + lambda^2 |sigma|).
    zoh: f64,
}

/// Builds the period from samples `a` (t_k) and `b` (t_{k+1}) of a run of `cfg` for
/// `channel` with rate `lambda`; `dist` is the run's true disturbance.
fn period(
    cfg: &LoopConfig,
    a: &Sample,
    b: &Sample,
    channel: usize,
    lambda: f64,
    dist: &Disturbance,
) -> Period {
    let c = SpecCoeffs::nominal();
    let g = &cfg.gains;
    let dt = cfg.dt;
    let ds = c.derivative(&a.state, &a.tau.to_array(), &a.f);
    let nu = [a.state[4], a.state[5], a.state[6], a.state[7]];
    let fdot_model = c.f_dot(nu, [ds[4], ds[5], ds[6], ds[7]]);
    let h = 1e-3;
    let (fp, fm) = (dist.eval(a.t + h), dist.eval(a.t - h));
    let fdot: Vec<f64> = (0..4).map(|i| (fp[i] - fm[i]) / (2.0 * h)).collect();
    let fhat_used = if cfg.controller == ControllerKind::Smc {
        [0.0; 4]
    } else {
        a.fhat
    };
    // (sigma, applied - nominal input of the channel, f index, inertia, k_p, y'',
    // reference remainder)
    let (s0, s1, dtau, fi, m, kp, ydd, rem) = match channel {
        SURGE => (
            a.smc.u_e,
            b.smc.u_e,
            a.tau.u - a.smc.tau.u,
            0,
            c.m11(),
            0.0,
            0.0,
            b.refs.u - a.refs.u - dt * a.refs.u_dot,
        ),
        HEADING => (
            a.smc.s_psi,
            b.smc.s_psi,
            a.tau.r - a.smc.tau.r,
            3,
            c.i11(),
            g.controller.k_psi,
            ds[7],
            g.controller.k_psi * (b.refs.psi - a.refs.psi - dt * a.refs.r)
                + (b.refs.r - a.refs.r - dt * a.refs.r_dot),
        ),
        _ => (
            a.smc.s_z,
            b.smc.s_z,
            a.tau.w - a.smc.tau.w,
            2,
            c.m33(),
            g.controller.k_z,
            ds[6],
            g.controller.k_z * (b.reference.p[2] - a.reference.p[2] - dt * a.reference.dp[2])
                + (b.reference.dp[2] - a.reference.dp[2] - dt * a.reference.ddp[2]),
        ),
    };
    let e = (dtau + a.f[fi] - fhat_used[fi]) / m;
    Period {
        sigma0: s0,
        sigma1: s1,
        forcing: dt * e,
        remainder: rem,
        lead: 0.5 * dt * dt * (kp * ydd + (fdot_model[fi] + fdot[fi]) / m - lambda * lambda * s0),
        zoh: 0.5
            * dt
            * dt
            * (kp * ydd.abs() + (fdot_model[fi] + fdot[fi]).abs() / m + lambda * lambda * s0.abs()),
    }
}

/// Margin of the unsigned check for the O(dt^3) remainder.
const MARGIN: f64 = 1.25;
/// Bound of the signed check: |D_k - lead_k| <= SIGNED * zoh_k.
const SIGNED: f64 = 0.25;

#[derive(Clone, Copy)]
struct Check {
    /// Rate used in the prediction (the gain, or a wrong one).
    lambda_pred: f64,
    /// Whether the known mismatch dt e_k is part of the prediction.
    with_forcing: bool,
    /// Whether the signed leading term is subtracted.
    signed: bool,
    /// First period checked.
    first: usize,
}

/// Largest |D_k| / (MARGIN zoh_k) (unsigned) or |D_k - lead_k| / (SIGNED zoh_k) over the
/// periods: at most 1 when the check passes.
fn worst(cfg: &LoopConfig, ss: &[Sample], channel: usize, chk: Check) -> f64 {
    let dt = cfg.dt;
    let lambda = rate(cfg, channel);
    let mut w: f64 = 0.0;
    for k in chk.first..ss.len() - 1 {
        let p = period(cfg, &ss[k], &ss[k + 1], channel, lambda, &cfg.disturbance);
        let forcing = if chk.with_forcing { p.forcing } else { 0.0 };
        let d = p.sigma1 - (-chk.lambda_pred * dt).exp() * p.sigma0 - forcing + p.remainder;
        // The 1e-15 floor only guards exact zeros: every tolerance here is far larger.
        let r = if chk.signed {
            (d - p.lead).abs() / (SIGNED * p.zoh + 1e-15)
        } else {
            d.abs() / (MARGIN * p.zoh + 1e-15)
        };
        w = w.max(r);
    }
    w
}

fn rate(cfg: &LoopConfig, channel: usize) -> f64 {
    match channel {
        SURGE => cfg.gains.controller.k_u,
        HEADING => cfg.gains.controller.k_s1,
        _ => cfg.gains.controller.k_s2,
    }
}

const NAMES: [&str; 3] = ["u_e", "s_psi", "s_z"];
const CHANNELS: [usize; 3] = [SURGE, HEADING, DEPTH];

/// 120 s of each case: through the initial transient and well inside the first segment
/// of the paper line (no corner, no depth step).
const N: usize = 1200;

fn cases() -> Vec<(String, LoopConfig)> {
    let mut out = vec![];
    for sc in [Scenario::PaperLine, Scenario::PaperCurve] {
        for (dist, dname) in [
            (Disturbance::none(), "none"),
            (Disturbance::paper(1.0), "paper"),
        ] {
            for c in CONTROLLERS {
                let cfg = LoopConfig {
                    disturbance: dist,
                    ..LoopConfig::paper(sc, c)
                };
                out.push((format!("{sc:?} {dname} {}", c.name()), cfg));
            }
        }
    }
    out
}

fn exact(cfg: &LoopConfig, channel: usize) -> Check {
    Check {
        lambda_pred: rate(cfg, channel),
        with_forcing: true,
        signed: false,
        first: 0,
    }
}

#[test]
fn error_dynamics_are_exponential_up_to_zoh() {
    for (name, cfg) in cases() {
        let ss = samples(&cfg, N);
        for ch in CHANNELS {
            let w = worst(&cfg, &ss, ch, exact(&cfg, ch));
            assert!(
                w <= 1.0,
                "{name}: {} departs from exp(-lambda dt) by {w} x the ZOH tolerance",
                NAMES[ch]
            );
        }
    }
}

#[test]
fn zoh_deviation_is_the_predicted_second_order_term() {
    for (name, cfg) in cases() {
        let ss = samples(&cfg, N);
        for ch in CHANNELS {
            let chk = Check {
                signed: true,
                first: 1,
                ..exact(&cfg, ch)
            };
            let w = worst(&cfg, &ss, ch, chk);
            assert!(
                w <= 1.0,
                "{name}: {}: the O(dt^2) ZOH term leaves {w} x {SIGNED} of its size",
                NAMES[ch]
            );
        }
    }
}

#[test]
fn a_wrong_rate_is_rejected() {
    // The unsigned check above is sharp enough to see a rate 15% off in every channel.
    for sc in [Scenario::PaperLine, Scenario::PaperCurve] {
        let cfg = common::quiet(sc, ControllerKind::SmcDo);
        let ss = samples(&cfg, N);
        for ch in CHANNELS {
            for f in [0.85, 1.15] {
                let chk = Check {
                    lambda_pred: f * rate(&cfg, ch),
                    ..exact(&cfg, ch)
                };
                let w = worst(&cfg, &ss, ch, chk);
                assert!(
                    w > 1.0,
                    "{sc:?}: {} with rate x {f} still passes ({w})",
                    NAMES[ch]
                );
            }
        }
    }
}

#[test]
fn without_mismatch_smc_applies_tau_nom_and_fhat_stays_zero() {
    // On the nominal plant without disturbance the observer sees no mismatch, so e_k = 0
    // for smc and smc_do: the plain exponential law is what is being checked there.
    for sc in [Scenario::PaperLine, Scenario::PaperCurve] {
        for c in [ControllerKind::Smc, ControllerKind::SmcDo] {
            let ss = samples(&common::quiet(sc, c), N);
            for s in &ss {
                assert_eq!(s.tau, s.smc.tau, "{sc:?} {}: tau != tau_nom", c.name());
                for (i, fh) in s.fhat.iter().enumerate() {
                    assert!(fh.abs() < 1e-6, "{sc:?} {}: fhat[{i}] = {fh}", c.name());
                }
            }
        }
    }
}

#[test]
fn opsmc_changes_the_error_dynamics() {
    // Eq. (23) applies tau = 0.832 tau_nom + 0.166 tau(k-1), not tau_nom: the plain SMC
    // law (forcing term dropped) is violated by far in surge, the channel whose tau_nom
    // moves most relative to its tolerance.
    for sc in [Scenario::PaperLine, Scenario::PaperCurve] {
        let cfg = common::quiet(sc, ControllerKind::OpsmcDo);
        let ss = samples(&cfg, N);
        assert!(ss.iter().any(|s| s.tau != s.smc.tau));
        let chk = Check {
            with_forcing: false,
            ..exact(&cfg, SURGE)
        };
        let w = worst(&cfg, &ss, SURGE, chk);
        assert!(w > 10.0, "{sc:?}: opsmc_do surge obeys plain SMC ({w})");
        // ...while with its tau - tau_nom term it passes (as in the first test).
        assert!(worst(&cfg, &ss, SURGE, exact(&cfg, SURGE)) <= 1.0);
    }
}

#[test]
fn with_disturbance_the_observer_residual_drives_the_error() {
    // smc_do under the paper disturbance: the estimate lags f (observer bandwidth ~1.3
    // rad/s against f's 0.01-0.05 rad/s), and that residual (f - fhat)/m, not ZOH, is what
    // separates the errors from the pure exponential.
    for sc in [Scenario::PaperLine, Scenario::PaperCurve] {
        let cfg = LoopConfig::paper(sc, ControllerKind::SmcDo);
        let ss = samples(&cfg, N);
        for ch in CHANNELS {
            let chk = Check {
                with_forcing: false,
                ..exact(&cfg, ch)
            };
            let w = worst(&cfg, &ss, ch, chk);
            assert!(
                w > 10.0,
                "{sc:?}: {} unaffected by f - fhat ({w})",
                NAMES[ch]
            );
        }
        // The residual is small against f itself once the observer has converged.
        for s in ss.iter().filter(|s| s.t >= 30.0) {
            let rel = (s.f[0] - s.fhat[0]).abs() / 8e3;
            assert!(rel < 0.05, "surge estimate off by {rel} of the amplitude");
        }
    }
}
