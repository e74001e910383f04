//! Reference trajectories p_d(t) = (x_d, y_d, z_d) with analytic first and second time
//! derivatives (SPEC Section 3; the paper's Section 5, Cases 1 and 2), plus the project's
//! own families for randomised scenarios (polylines, sinusoids, helices).
//!
//! [`Path`] is the configuration's `Copy` value with fixed-size storage; a closed loop
//! holds its compact [`Track`] (a polyline's segments on the heap, only as many as used),
//! which evaluates with the same operations, so to the same bits.
//!
//! | file | job |
//! |---|---|
//! | `families.rs` | each family's p_d(t), p_d'(t), p_d''(t), from its angles' sines and cosines |
//! | `path.rs` | [`Path`], the configuration's value, and polylines through waypoints |
//! | `track.rs` | [`Track`], the compact form a closed loop holds, and its saved-state checks |

mod families;
mod path;
mod track;

pub use path::Path;
pub use track::{Segment, Track};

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

/// The number of angles whose sine and cosine a path's evaluation takes (the most of any
/// variant: a sinusoid's three); see [`Track::angles`].
pub const PATH_ANGLES: usize = 3;
