//! [`Track`]: a [`Path`] as a closed loop holds it (SPEC Section 3), with a polyline's
//! segments on the heap, only as many as used: the same formulas of [`super::families`],
//! so the same bits, its angles handed out so that a pack takes their sines and cosines
//! side by side, and the invariants a loaded state is checked against.

use crate::math::kernels;

use super::families::{
    helix, helix_angles, paper_curve, paper_curve_angles, paper_line, polyline, sinusoid,
    sinusoid_angles,
};
use super::path::Path;
use super::{RefPoint, MAX_SEGMENTS, PATH_ANGLES};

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
