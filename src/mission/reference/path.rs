//! [`Path`]: a reference trajectory as the configuration holds it (SPEC Section 3), a
//! `Copy` value of fixed size, evaluated with the formulas of [`super::families`].

use crate::math::kernels;

use super::families::{
    helix, helix_angles, paper_curve, paper_curve_angles, paper_line, polyline, sinusoid,
    sinusoid_angles,
};
use super::track::{Segment, Track};
use super::{RefPoint, MAX_SEGMENTS};

/// A reference path.
#[allow(clippy::large_enum_variant)] // Copy values of fixed size by design
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub enum Path {
    /// Case 1 of the paper: three straight segments, z_d stepping from 20 m to 30 m at
    /// t = 1000 s (SPEC Section 3).
    PaperLine,
    /// Case 2 of the paper: x_d = 4.5 t, y_d = 250 sin(0.0025 t), z_d = 0.1 t.
    PaperCurve,
    /// Constant-velocity segments: segment i holds for t in [t0[i], t0[i+1]) and gives
    /// p = p0[i] + vel[i] (t - t0[i]). Segment 0 also covers t < t0[0]; the last covers
    /// every later t.
    Polyline {
        /// Number of segments in use (1..=MAX_SEGMENTS).
        n: usize,
        /// Segment start times [s], increasing.
        t0: [f64; MAX_SEGMENTS],
        /// Segment start points [m].
        p0: [[f64; 3]; MAX_SEGMENTS],
        /// Segment velocities [m/s].
        vel: [[f64; 3]; MAX_SEGMENTS],
    },
    /// A sinusoid about a straight line of heading `chi` [rad] and speed `speed` [m/s]:
    /// p = p0 + speed t e_chi + amp sin(omega t + phase) n_chi, and
    /// z = p0_z + amp_z sin(omega_z t).
    Sinusoid {
        /// Start point [m].
        p0: [f64; 3],
        /// Mean course [rad].
        chi: f64,
        /// Mean speed [m/s].
        speed: f64,
        /// Lateral amplitude [m].
        amp: f64,
        /// Lateral angular frequency [rad/s].
        omega: f64,
        /// Lateral phase [rad].
        phase: f64,
        /// Depth amplitude [m].
        amp_z: f64,
        /// Depth angular frequency [rad/s].
        omega_z: f64,
    },
    /// A helix: x = cx + radius cos(phase + omega t), y = cy + radius sin(phase + omega t),
    /// z = z0 + climb t (climb > 0 dives).
    Helix {
        /// Centre north [m].
        cx: f64,
        /// Centre east [m].
        cy: f64,
        /// Radius [m].
        radius: f64,
        /// Angular rate [rad/s], signed.
        omega: f64,
        /// Initial phase [rad].
        phase: f64,
        /// Initial depth [m].
        z0: f64,
        /// Depth rate [m/s].
        climb: f64,
    },
}

impl Path {
    /// Evaluates the path and its derivatives at time `t` [s].
    #[inline]
    pub fn eval(&self, t: f64) -> RefPoint {
        match *self {
            Path::PaperLine => paper_line(t),
            Path::PaperCurve => paper_curve(t, sc_of(paper_curve_angles(t))[0]),
            Path::Polyline { n, t0, p0, vel } => polyline(t, n, |i| (t0[i], p0[i], vel[i])),
            Path::Sinusoid {
                p0,
                chi,
                speed,
                amp,
                omega,
                phase,
                amp_z,
                omega_z,
            } => sinusoid(
                t,
                p0,
                speed,
                amp,
                omega,
                amp_z,
                omega_z,
                sc_of(sinusoid_angles(t, chi, omega, phase, omega_z)),
            ),
            Path::Helix {
                cx,
                cy,
                radius,
                omega,
                phase,
                z0,
                climb,
            } => helix(
                t,
                cx,
                cy,
                radius,
                omega,
                z0,
                climb,
                sc_of(helix_angles(t, omega, phase))[0],
            ),
        }
    }

    /// The compact form a closed loop holds.
    pub fn track(&self) -> Track {
        match *self {
            Path::PaperLine => Track::PaperLine,
            Path::PaperCurve => Track::PaperCurve,
            Path::Polyline { n, t0, p0, vel } => Track::Polyline(
                (0..n.min(MAX_SEGMENTS))
                    .map(|i| Segment {
                        t0: t0[i],
                        p0: p0[i],
                        vel: vel[i],
                    })
                    .collect(),
            ),
            Path::Sinusoid {
                p0,
                chi,
                speed,
                amp,
                omega,
                phase,
                amp_z,
                omega_z,
            } => Track::Sinusoid {
                p0,
                chi,
                speed,
                amp,
                omega,
                phase,
                amp_z,
                omega_z,
            },
            Path::Helix {
                cx,
                cy,
                radius,
                omega,
                phase,
                z0,
                climb,
            } => Track::Helix {
                cx,
                cy,
                radius,
                omega,
                phase,
                z0,
                climb,
            },
        }
    }

    /// Builds a polyline through `waypoints` (at most MAX_SEGMENTS + 1 points) travelled
    /// at the given per-segment speeds [m/s], starting at t = 0.
    pub fn polyline_through(waypoints: &[[f64; 3]], speeds: &[f64]) -> Option<Path> {
        let n = waypoints.len().checked_sub(1)?;
        if n == 0 || n > MAX_SEGMENTS || speeds.len() < n {
            return None;
        }
        let mut t0 = [0.0; MAX_SEGMENTS];
        let mut p0 = [[0.0; 3]; MAX_SEGMENTS];
        let mut vel = [[0.0; 3]; MAX_SEGMENTS];
        let mut t = 0.0;
        for i in 0..n {
            let a = waypoints[i];
            let b = waypoints[i + 1];
            let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let speed = speeds[i];
            if !(len > 0.0 && speed > 0.0) {
                return None;
            }
            let dur = len / speed;
            t0[i] = t;
            p0[i] = a;
            vel[i] = [d[0] / dur, d[1] / dur, d[2] / dur];
            t += dur;
        }
        Some(Path::Polyline { n, t0, p0, vel })
    }
}

/// `(sin, cos)` of each angle of `a` (a path's [`PATH_ANGLES`] angles, the used ones
/// first), for one path: only the first `N` used.
#[inline(always)]
fn sc_of<const N: usize>(a: [f64; N]) -> [(f64, f64); N] {
    a.map(kernels::sin_cos)
}
