//! Reference trajectories p_d(t) = (x_d, y_d, z_d) with analytic first and second time
//! derivatives (SPEC Section 3; the paper's Section 5, Cases 1 and 2), plus the project's
//! own families for randomised scenarios (polylines, sinusoids, helices).
//!
//! [`Path`] is the configuration's `Copy` value with fixed-size storage; a closed loop
//! holds its compact [`Track`] (a polyline's segments on the heap, only as many as used),
//! which evaluates with the same operations, so to the same bits.

use crate::math::kernels;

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

/// Case 1 of the paper at `t`.
#[inline(always)]
fn paper_line(t: f64) -> RefPoint {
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

/// The number of angles whose sine and cosine a path's evaluation takes (the most of any
/// variant: a sinusoid's three); see [`Track::angles`].
pub const PATH_ANGLES: usize = 3;

/// `(sin, cos)` of each angle of `a` (a path's [`PATH_ANGLES`] angles, the used ones
/// first), for one path: only the first `N` used.
#[inline(always)]
fn sc_of<const N: usize>(a: [f64; N]) -> [(f64, f64); N] {
    a.map(kernels::sin_cos)
}

/// The angle of Case 2 ([`paper_curve`]) at `t`.
#[inline(always)]
fn paper_curve_angles(t: f64) -> [f64; 1] {
    [0.0025 * t]
}

/// Case 2 of the paper at `t`, with `(s, c)` the sine and cosine of its angle
/// ([`paper_curve_angles`]).
#[inline(always)]
fn paper_curve(t: f64, (s, c): (f64, f64)) -> RefPoint {
    RefPoint {
        p: [4.5 * t, 250.0 * s, 0.1 * t],
        dp: [4.5, 250.0 * 0.0025 * c, 0.1],
        ddp: [0.0, -250.0 * 0.0025 * 0.0025 * s, 0.0],
    }
}

/// A polyline of `n` segments at `t`; `seg(i)` is segment i's (t0, p0, vel).
#[inline(always)]
fn polyline(t: f64, n: usize, seg: impl Fn(usize) -> (f64, [f64; 3], [f64; 3])) -> RefPoint {
    let mut i = 0;
    while i + 1 < n && t >= seg(i + 1).0 {
        i += 1;
    }
    let (t0, p0, vel) = seg(i);
    let dt = t - t0;
    RefPoint {
        p: [
            p0[0] + vel[0] * dt,
            p0[1] + vel[1] * dt,
            p0[2] + vel[2] * dt,
        ],
        dp: vel,
        ddp: [0.0; 3],
    }
}

/// The angles of a sinusoid path ([`sinusoid`]) at `t`: the lateral phase, the depth
/// phase and the heading chi.
#[inline(always)]
fn sinusoid_angles(t: f64, chi: f64, omega: f64, phase: f64, omega_z: f64) -> [f64; 3] {
    [omega * t + phase, omega_z * t, chi]
}

/// A sinusoid path ([`Path::Sinusoid`]) at `t`, with the sines and cosines of its angles
/// ([`sinusoid_angles`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn sinusoid(
    t: f64,
    p0: [f64; 3],
    speed: f64,
    amp: f64,
    omega: f64,
    amp_z: f64,
    omega_z: f64,
    [(s, c), (sz, cz), (sc, cc)]: [(f64, f64); 3],
) -> RefPoint {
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

/// The angle of a helix ([`helix`]) at `t`.
#[inline(always)]
fn helix_angles(t: f64, omega: f64, phase: f64) -> [f64; 1] {
    [phase + omega * t]
}

/// A helix ([`Path::Helix`]) at `t`, with `(s, c)` the sine and cosine of its angle
/// ([`helix_angles`]).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn helix(
    t: f64,
    cx: f64,
    cy: f64,
    radius: f64,
    omega: f64,
    z0: f64,
    climb: f64,
    (s, c): (f64, f64),
) -> RefPoint {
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

/// One constant-velocity segment of a [`Track::Polyline`].
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start time [s].
    pub t0: f64,
    /// Start point [m].
    pub p0: [f64; 3],
    /// Velocity [m/s].
    pub vel: [f64; 3],
}

/// A [`Path`] as a closed loop holds it ([`Path::track`]): the same variants and
/// evaluation, with a polyline's segments on the heap, only as many as used (at least
/// one, at most [`MAX_SEGMENTS`]).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub enum Track {
    /// [`Path::PaperLine`].
    PaperLine,
    /// [`Path::PaperCurve`].
    PaperCurve,
    /// [`Path::Polyline`]'s segments in use.
    Polyline(
        #[serde(deserialize_with = "crate::math::bounded::boxed_slice::<_, _, MAX_SEGMENTS>")]
        Box<[Segment]>,
    ),
    /// [`Path::Sinusoid`] (the same fields).
    Sinusoid {
        p0: [f64; 3],
        chi: f64,
        speed: f64,
        amp: f64,
        omega: f64,
        phase: f64,
        amp_z: f64,
        omega_z: f64,
    },
    /// [`Path::Helix`] (the same fields).
    Helix {
        cx: f64,
        cy: f64,
        radius: f64,
        omega: f64,
        phase: f64,
        z0: f64,
        climb: f64,
    },
}

impl Track {
    /// Evaluates the path and its derivatives at time `t` [s] (the bits of
    /// [`Path::eval`]): [`Track::eval_sc`] with the sines and cosines of
    /// [`Track::angles`].
    #[inline(always)]
    pub fn eval(&self, t: f64) -> RefPoint {
        let (a, used) = self.angles(t);
        let mut sc = [(0.0, 1.0); PATH_ANGLES];
        for j in 0..used {
            sc[j] = kernels::sin_cos(a[j]);
        }
        self.eval_sc(t, &sc)
    }

    /// The angles whose sines and cosines the evaluation at `t` takes, and how many of
    /// them (the first `used`; the others are 0): none for lines and polylines, one for
    /// the paper's curve and a helix, three for a sinusoid. A pack of loops takes the
    /// sines and cosines of its lanes' angles side by side (the same kernel, so the same
    /// bits) and hands each lane's to [`Track::eval_sc`].
    #[inline(always)]
    pub fn angles(&self, t: f64) -> ([f64; PATH_ANGLES], usize) {
        fn pad<const N: usize>(a: [f64; N]) -> ([f64; PATH_ANGLES], usize) {
            let mut out = [0.0; PATH_ANGLES];
            out[..N].copy_from_slice(&a);
            (out, N)
        }
        match *self {
            Track::PaperLine | Track::Polyline(_) => pad([]),
            Track::PaperCurve => pad(paper_curve_angles(t)),
            Track::Sinusoid {
                chi,
                omega,
                phase,
                omega_z,
                ..
            } => pad(sinusoid_angles(t, chi, omega, phase, omega_z)),
            Track::Helix { omega, phase, .. } => pad(helix_angles(t, omega, phase)),
        }
    }

    /// [`Track::eval`] at `t` with `sc[j]` the (sine, cosine) of angle j of
    /// [`Track::angles`] at `t` (the unused entries are ignored).
    #[inline(always)]
    pub fn eval_sc(&self, t: f64, sc: &[(f64, f64); PATH_ANGLES]) -> RefPoint {
        match *self {
            Track::PaperLine => paper_line(t),
            Track::PaperCurve => paper_curve(t, sc[0]),
            Track::Polyline(ref segs) => polyline(t, segs.len(), |i| {
                let s = &segs[i];
                (s.t0, s.p0, s.vel)
            }),
            Track::Sinusoid {
                p0,
                speed,
                amp,
                omega,
                amp_z,
                omega_z,
                ..
            } => sinusoid(t, p0, speed, amp, omega, amp_z, omega_z, *sc),
            Track::Helix {
                cx,
                cy,
                radius,
                omega,
                z0,
                climb,
                ..
            } => helix(t, cx, cy, radius, omega, z0, climb, sc[0]),
        }
    }

    /// The [`Path`] this was built from (a polyline's unused segments zero).
    pub fn to_path(&self) -> Path {
        match *self {
            Track::PaperLine => Path::PaperLine,
            Track::PaperCurve => Path::PaperCurve,
            Track::Polyline(ref segs) => {
                let mut t0 = [0.0; MAX_SEGMENTS];
                let mut p0 = [[0.0; 3]; MAX_SEGMENTS];
                let mut vel = [[0.0; 3]; MAX_SEGMENTS];
                for (i, s) in segs.iter().take(MAX_SEGMENTS).enumerate() {
                    (t0[i], p0[i], vel[i]) = (s.t0, s.p0, s.vel);
                }
                Path::Polyline {
                    n: segs.len().min(MAX_SEGMENTS),
                    t0,
                    p0,
                    vel,
                }
            }
            Track::Sinusoid {
                p0,
                chi,
                speed,
                amp,
                omega,
                phase,
                amp_z,
                omega_z,
            } => Path::Sinusoid {
                p0,
                chi,
                speed,
                amp,
                omega,
                phase,
                amp_z,
                omega_z,
            },
            Track::Helix {
                cx,
                cy,
                radius,
                omega,
                phase,
                z0,
                climb,
            } => Path::Helix {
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

    /// Heap bytes this value holds: a polyline's segments with
    /// [`crate::math::bounded::ALLOC_OVERHEAD`].
    pub fn heap_bytes(&self) -> usize {
        match self {
            Track::Polyline(segs) => crate::math::bounded::heap_bytes(segs),
            _ => 0,
        }
    }

    /// The most [`Track::heap_bytes`] can be: [`MAX_SEGMENTS`] segments.
    pub const MAX_HEAP_BYTES: usize =
        MAX_SEGMENTS * std::mem::size_of::<Segment>() + crate::math::bounded::ALLOC_OVERHEAD;

    /// The invariants of a loaded value: 1 to [`MAX_SEGMENTS`] polyline segments and
    /// every number finite.
    pub fn is_valid(&self) -> bool {
        let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            Track::PaperLine | Track::PaperCurve => true,
            Track::Polyline(segs) => {
                (1..=MAX_SEGMENTS).contains(&segs.len())
                    && segs
                        .iter()
                        .all(|s| s.t0.is_finite() && fin(&s.p0) && fin(&s.vel))
            }
            Track::Sinusoid {
                p0,
                chi,
                speed,
                amp,
                omega,
                phase,
                amp_z,
                omega_z,
            } => fin(p0) && fin(&[*chi, *speed, *amp, *omega, *phase, *amp_z, *omega_z]),
            Track::Helix {
                cx,
                cy,
                radius,
                omega,
                phase,
                z0,
                climb,
            } => fin(&[*cx, *cy, *radius, *omega, *phase, *z0, *climb]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One path of each variant (the polyline with two segments), with the number of
    /// angles its evaluation takes the sin/cos of.
    fn paths() -> [(Path, usize); 5] {
        let poly = Path::polyline_through(
            &[[0.0, 0.0, 20.0], [900.0, 100.0, 25.0], [900.0, 800.0, 10.0]],
            &[4.0, 5.0],
        )
        .unwrap();
        let sin = Path::Sinusoid {
            p0: [1.0, 2.0, 3.0],
            chi: 0.5,
            speed: 4.0,
            amp: 100.0,
            omega: 0.01,
            phase: 0.2,
            amp_z: 5.0,
            omega_z: 0.005,
        };
        let helix = Path::Helix {
            cx: 1.0,
            cy: -2.0,
            radius: 500.0,
            omega: -0.01,
            phase: 0.3,
            z0: 25.0,
            climb: 0.02,
        };
        [
            (Path::PaperLine, 0),
            (Path::PaperCurve, 1),
            (poly, 0),
            (sin, 3),
            (helix, 1),
        ]
    }

    #[test]
    fn track_evaluates_as_its_path_and_rebuilds_it() {
        for (p, _) in paths() {
            let tr = p.track();
            assert!(tr.is_valid());
            assert_eq!(tr.to_path(), p);
            for t in [-5.0, 0.0, 0.1, 226.0, 999.9, 1000.0, 2500.0, 1e4] {
                assert_eq!(tr.eval(t), p.eval(t), "{p:?} at {t}");
            }
        }
        let (poly, _) = paths()[2];
        assert_eq!(
            poly.track().heap_bytes(),
            2 * std::mem::size_of::<Segment>() + crate::math::bounded::ALLOC_OVERHEAD
        );
        assert!(!Track::Polyline(Box::new([])).is_valid());
    }

    #[test]
    fn a_track_takes_the_sin_cos_of_its_used_angles_only() {
        for (p, n) in paths() {
            let tr = p.track();
            for t in [0.0, 0.1, 1500.0, 1e4] {
                let (a, used) = tr.angles(t);
                assert_eq!(used, n, "{p:?}");
                assert!(a[used..].iter().all(|x| *x == 0.0));
                // Unused entries are ignored: garbage there leaves the bits of eval.
                let mut sc = [(f64::NAN, f64::NAN); PATH_ANGLES];
                for j in 0..used {
                    sc[j] = kernels::sin_cos(a[j]);
                }
                assert_eq!(tr.eval_sc(t, &sc), tr.eval(t), "{p:?} at {t}");
            }
        }
    }
}
