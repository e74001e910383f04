//! Reference trajectories p_d(t) = (x_d, y_d, z_d) with analytic first and second time
//! derivatives (SPEC Section 3; the paper's Section 5, Cases 1 and 2), plus the project's
//! own families for randomised scenarios (polylines, sinusoids, helices).
//!
//! All paths are `Copy` values with fixed-size storage so that a closed loop holding one
//! never allocates.

/// Maximum number of segments of a [`Path::Polyline`].
pub const MAX_SEGMENTS: usize = 8;

/// A reference sample: position, velocity and acceleration of the desired point.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
pub struct RefPoint {
    /// p_d = (x_d, y_d, z_d) [m].
    pub p: [f64; 3],
    /// p_d' [m/s].
    pub dp: [f64; 3],
    /// p_d'' [m/s^2].
    pub ddp: [f64; 3],
}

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
            Path::PaperLine => {
                if t < 1000.0 {
                    RefPoint {
                        p: [5.0 * t, 0.0, 20.0],
                        dp: [5.0, 0.0, 0.0],
                        ddp: [0.0; 3],
                    }
                } else if t < 2000.0 {
                    RefPoint {
                        p: [4.0 * t + 1000.0, t - 1000.0, 30.0],
                        dp: [4.0, 1.0, 0.0],
                        ddp: [0.0; 3],
                    }
                } else {
                    RefPoint {
                        p: [3.0 * t + 3000.0, 2.0 * t - 3000.0, 30.0],
                        dp: [3.0, 2.0, 0.0],
                        ddp: [0.0; 3],
                    }
                }
            }
            Path::PaperCurve => {
                let (s, c) = (0.0025 * t).sin_cos();
                RefPoint {
                    p: [4.5 * t, 250.0 * s, 0.1 * t],
                    dp: [4.5, 250.0 * 0.0025 * c, 0.1],
                    ddp: [0.0, -250.0 * 0.0025 * 0.0025 * s, 0.0],
                }
            }
            Path::Polyline { n, t0, p0, vel } => {
                let mut i = 0;
                while i + 1 < n && t >= t0[i + 1] {
                    i += 1;
                }
                let dt = t - t0[i];
                RefPoint {
                    p: [
                        p0[i][0] + vel[i][0] * dt,
                        p0[i][1] + vel[i][1] * dt,
                        p0[i][2] + vel[i][2] * dt,
                    ],
                    dp: vel[i],
                    ddp: [0.0; 3],
                }
            }
            Path::Sinusoid {
                p0,
                chi,
                speed,
                amp,
                omega,
                phase,
                amp_z,
                omega_z,
            } => {
                let (sc, cc) = chi.sin_cos();
                let (s, c) = (omega * t + phase).sin_cos();
                let (sz, cz) = (omega_z * t).sin_cos();
                let lat = amp * s;
                let dlat = amp * omega * c;
                let ddlat = -amp * omega * omega * s;
                RefPoint {
                    p: [
                        p0[0] + speed * t * cc - lat * sc,
                        p0[1] + speed * t * sc + lat * cc,
                        p0[2] + amp_z * sz,
                    ],
                    dp: [
                        speed * cc - dlat * sc,
                        speed * sc + dlat * cc,
                        amp_z * omega_z * cz,
                    ],
                    ddp: [-ddlat * sc, ddlat * cc, -amp_z * omega_z * omega_z * sz],
                }
            }
            Path::Helix {
                cx,
                cy,
                radius,
                omega,
                phase,
                z0,
                climb,
            } => {
                let (s, c) = (phase + omega * t).sin_cos();
                RefPoint {
                    p: [cx + radius * c, cy + radius * s, z0 + climb * t],
                    dp: [-radius * omega * s, radius * omega * c, climb],
                    ddp: [
                        -radius * omega * omega * c,
                        -radius * omega * omega * s,
                        0.0,
                    ],
                }
            }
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

/// The paper's initial plant state for both cases (SPEC Section 3), in the order
/// x, y, z, psi, u, v, w, r.
pub const PAPER_INITIAL_STATE: [f64; 8] = [50.0, 200.0, 0.0, 0.0, 7.0, 0.0, 0.0, 0.0];
