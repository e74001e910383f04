//! NPS AUV II constants and hydrodynamic derivatives of the paper's Eq. (2) (SPEC
//! Section 1) as named [`Coefficients`]; the gains of the guidance (Eq. 7), the SMC laws
//! (Eqs. 11, 15, 19) and the observer (Eq. 25) in three groups (SPEC Sections 4, 6, 7;
//! the paper's Section 5); OPSMC weights (Eq. 23, SPEC Section 6) and the plant-only
//! model perturbation (SPEC Section 2).
//!
//! Units are SI throughout: N, N m, kg, kg m^2, m, s, rad.

use crate::error::{CoreError, Result};

/// Water density rho [kg/m^3].
pub const RHO: f64 = 1025.0;
/// Vehicle length L [m].
pub const LENGTH: f64 = 5.3;
/// Gravity g [m/s^2].
pub const GRAVITY: f64 = 9.81;

/// Declares the coefficient set once: the [`Coefficients`] and [`Perturbation`] structs
/// (one named field per coefficient, serialised under its SPEC spelling), their
/// name-based access and [`COEFFICIENT_NAMES`], all in the order of SPEC Section 1.
macro_rules! coefficient_set {
    ($($field:ident $name:literal = $nominal:expr, $doc:literal;)*) => {
        /// Names of the perturbable coefficients in SPEC Section 1 spelling (the keys of
        /// a perturbation; `W` is weight = buoyancy, `I_z` the yaw inertia).
        pub const COEFFICIENT_NAMES: [&str; 25] = [$($name),*];

        /// The NPS AUV II coefficient set of SPEC Section 1: nondimensional hydrodynamic
        /// derivatives, weight W [N] and yaw inertia I_z [kg m^2]. Serialised under the
        /// SPEC spellings (`X_udot`, ..., `W`, `I_z`).
        #[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
        #[serde(deny_unknown_fields)]
        pub struct Coefficients {
            $(#[doc = $doc] #[serde(rename = $name)] pub $field: f64,)*
        }

        /// Relative deltas `delta_c` applied to the plant's coefficients only (SPEC
        /// Section 2): the plant uses `c (1 + delta_c)`; guidance, controller and observer
        /// keep the nominal values. One named field per coefficient of [`Coefficients`],
        /// serialised under the SPEC spellings; 0 (the default) leaves it nominal.
        #[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Default)]
        #[serde(deny_unknown_fields)]
        pub struct Perturbation {
            $(#[doc = concat!("Relative delta of ", $name, " (nondimensional).")]
              #[serde(rename = $name, default)] pub $field: f64,)*
        }

        impl Coefficients {
            /// The nominal NPS AUV II values (Healey and Lienard 1993).
            pub const fn nps_auv_ii() -> Self {
                Coefficients { $($field: $nominal),* }
            }

            /// A coefficient by its SPEC name.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $($name => Some(self.$field),)*
                    _ => None,
                }
            }

            /// Applies relative deltas `c (1 + delta_c)` (SPEC Section 2, model-parameter
            /// perturbation).
            pub fn perturbed(&self, p: &Perturbation) -> Self {
                Coefficients { $($field: self.$field * (1.0 + p.$field)),* }
            }
        }

        impl Perturbation {
            /// No perturbation (the default).
            pub const fn none() -> Self {
                Perturbation { $($field: 0.0),* }
            }

            /// A delta by its coefficient's SPEC name.
            pub fn get(&self, name: &str) -> Option<f64> {
                match name {
                    $($name => Some(self.$field),)*
                    _ => None,
                }
            }

            fn get_mut(&mut self, name: &str) -> Option<&mut f64> {
                match name {
                    $($name => Some(&mut self.$field),)*
                    _ => None,
                }
            }

            /// The deltas with their names, in the order of [`COEFFICIENT_NAMES`].
            pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> {
                [$(($name, self.$field)),*].into_iter()
            }

            /// The deltas, mutable, in the order of [`COEFFICIENT_NAMES`] (e.g. to draw
            /// them at random in a fixed order).
            pub fn values_mut(&mut self) -> impl Iterator<Item = &mut f64> {
                [$(&mut self.$field),*].into_iter()
            }
        }
    };
}

coefficient_set! {
    x_udot "X_udot" = -7.6e-3, "Surge added-mass derivative X_udot (SPEC -7.6e-3).";
    x_rr "X_rr" = 4.0e-3, "Surge derivative X_rr (r^2 term; SPEC 4.0e-3).";
    x_vr "X_vr" = 2.0e-2, "Surge derivative X_vr (v r term; SPEC 2.0e-2).";
    x_vv "X_vv" = 5.3e-2, "Surge derivative X_vv (v^2 term; SPEC 5.3e-2).";
    x_ww "X_ww" = 1.7e-1, "Surge derivative X_ww (w^2 term; SPEC 1.7e-1).";
    c_d0 "C_d0" = 3.85e-3, "Hull drag coefficient C_d0 (-r2 C_d0 u|u|; SPEC 3.85e-3).";
    y_vdot "Y_vdot" = -5.5e-2, "Sway added-mass derivative Y_vdot (SPEC -5.5e-2).";
    y_r "Y_r" = 3.0e-2, "Sway derivative Y_r (u r term; SPEC 3.0e-2).";
    y_wr "Y_wr" = -1.9e-2, "Sway derivative Y_wr (w r term; SPEC -1.9e-2).";
    y_v "Y_v" = -1.0e-1, "Sway derivative Y_v (u v term; SPEC -1.0e-1).";
    y_vw "Y_vw" = 6.8e-2, "Sway derivative Y_vw (v w term; SPEC 6.8e-2).";
    z_wdot "Z_wdot" = -2.4e-1, "Heave added-mass derivative Z_wdot (SPEC -2.4e-1).";
    z_rr "Z_rr" = -7.4e-3, "Heave derivative Z_rr (r^2 term; SPEC -7.4e-3).";
    z_vr "Z_vr" = 4.5e-2, "Heave derivative Z_vr (v r term; SPEC 4.5e-2).";
    z_w "Z_w" = -3.0e-1, "Heave derivative Z_w (u w term; SPEC -3.0e-1).";
    z_vv "Z_vv" = -6.8e-2, "Heave derivative Z_vv (v^2 term; SPEC -6.8e-2).";
    z_wn "Z_wn" = -5.1e-3, "Heave derivative Z_wn (u w term; SPEC -5.1e-3).";
    n_rdot "N_rdot" = -3.4e-3, "Yaw added-inertia derivative N_rdot (SPEC -3.4e-3).";
    n_r "N_r" = -1.6e-2, "Yaw derivative N_r (u r term; SPEC -1.6e-2).";
    n_wr "N_wr" = 7.4e-3, "Yaw derivative N_wr (w r term; SPEC 7.4e-3).";
    n_v "N_v" = -7.4e-3, "Yaw derivative N_v (u v term; SPEC -7.4e-3).";
    n_vw "N_vw" = -2.7e-2, "Yaw derivative N_vw (v w term; SPEC -2.7e-2).";
    n_prop "N_prop" = 0.0, "Yaw propeller derivative N_prop (u^2 term; SPEC 0).";
    w "W" = 53400.0, "Weight W = buoyancy B [N] (m = W / g; SPEC 53400).";
    i_z "I_z" = 13587.0, "Yaw moment of inertia I_z [kg m^2] (SPEC 13587).";
}

impl Default for Coefficients {
    fn default() -> Self {
        Self::nps_auv_ii()
    }
}

impl Perturbation {
    /// Sets one delta by name, validating the name and value (finite, > -1 so that no
    /// coefficient changes sign or vanishes).
    pub fn set(&mut self, name: &str, delta: f64) -> Result<()> {
        let slot = self.get_mut(name).ok_or_else(|| {
            CoreError::invalid(
                "perturbation",
                format!("{name:?}"),
                format!("coefficient names {}", COEFFICIENT_NAMES.join(", ")),
            )
        })?;
        if !(delta.is_finite() && delta > -1.0) {
            return Err(CoreError::invalid(
                format!("perturbation[{name:?}]"),
                delta,
                "a finite relative delta greater than -1",
            ));
        }
        *slot = delta;
        Ok(())
    }

    /// Whether every delta is zero.
    pub fn is_none(&self) -> bool {
        self.iter().all(|(_, d)| d == 0.0)
    }
}

/// Names of the gains: guidance, then controller, then observer (the order of
/// [`Gains::iter`] and [`Gains::as_array`]).
pub const GAIN_NAMES: [&str; 17] = [
    "k_x1", "k_x2", "k_y1", "k_y2", "k_u", "k_psi", "k_s1", "k_z", "k_s2", "l_u", "l_v", "l_w",
    "l_r", "l_fu", "l_fv", "l_fw", "l_fr",
];

/// Gains of the PPG virtual laws (Eq. 7, SPEC Section 4).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GuidanceGains {
    /// Along-track virtual law amplitude k_x1 [m/s] (paper 1.2).
    pub k_x1: f64,
    /// Along-track virtual law slope k_x2 [1/m] (paper 0.005).
    pub k_x2: f64,
    /// Cross-track virtual law amplitude k_y1 [m/s] (paper 0.62).
    pub k_y1: f64,
    /// Cross-track virtual law slope k_y2 [1/m] (paper 0.05).
    pub k_y2: f64,
}

/// Gains of the SMC speed, heading and depth laws (Eqs. 11, 15, 19; SPEC Section 6).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerGains {
    /// Surge error rate k_u [1/s] (paper 0.15).
    pub k_u: f64,
    /// Heading sliding-surface slope k_psi [1/s] (paper 0.2).
    pub k_psi: f64,
    /// Heading reaching rate k_s1 [1/s] (paper pi/4).
    pub k_s1: f64,
    /// Depth sliding-surface slope k_z [1/s] (paper 0.2).
    pub k_z: f64,
    /// Depth reaching rate k_s2 [1/s] (paper 0.3).
    pub k_s2: f64,
}

/// Gains of the disturbance observer (Eq. 25, SPEC Section 7).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObserverGains {
    /// Surge velocity-error gain l_u [1/s] (paper 1.0).
    pub l_u: f64,
    /// Sway velocity-error gain l_v [1/s] (paper 1.0).
    pub l_v: f64,
    /// Heave velocity-error gain l_w [1/s] (paper 1.0).
    pub l_w: f64,
    /// Yaw-rate error gain l_r [1/s] (paper 1.0).
    pub l_r: f64,
    /// Surge disturbance gain l_fu [1/s^2, times kappa_u] (paper 1.8).
    pub l_fu: f64,
    /// Sway disturbance gain l_fv (paper 1.8).
    pub l_fv: f64,
    /// Heave disturbance gain l_fw (paper 1.8).
    pub l_fw: f64,
    /// Yaw disturbance gain l_fr (paper 1.8).
    pub l_fr: f64,
}

/// All gains, by group: guidance (Eq. 7), controller (Eqs. 11, 15, 19) and observer
/// (Eq. 25). The RL env's gain scheduling replaces the first two groups only
/// ([`crate::ClosedLoop::set_control_gains`]).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// PPG guidance gains.
    pub guidance: GuidanceGains,
    /// SMC gains.
    pub controller: ControllerGains,
    /// Disturbance-observer gains.
    pub observer: ObserverGains,
}

impl Default for Gains {
    fn default() -> Self {
        Self::paper()
    }
}

impl Gains {
    /// The paper's gains (SPEC Sections 4, 6, 7).
    pub const fn paper() -> Self {
        Gains {
            guidance: GuidanceGains {
                k_x1: 1.2,
                k_x2: 0.005,
                k_y1: 0.62,
                k_y2: 0.05,
            },
            controller: ControllerGains {
                k_u: 0.15,
                k_psi: 0.2,
                k_s1: std::f64::consts::FRAC_PI_4,
                k_z: 0.2,
                k_s2: 0.3,
            },
            observer: ObserverGains {
                l_u: 1.0,
                l_v: 1.0,
                l_w: 1.0,
                l_r: 1.0,
                l_fu: 1.8,
                l_fv: 1.8,
                l_fw: 1.8,
                l_fr: 1.8,
            },
        }
    }

    fn slot(&mut self, name: &str) -> Option<&mut f64> {
        let (g, c, o) = (&mut self.guidance, &mut self.controller, &mut self.observer);
        Some(match name {
            "k_x1" => &mut g.k_x1,
            "k_x2" => &mut g.k_x2,
            "k_y1" => &mut g.k_y1,
            "k_y2" => &mut g.k_y2,
            "k_u" => &mut c.k_u,
            "k_psi" => &mut c.k_psi,
            "k_s1" => &mut c.k_s1,
            "k_z" => &mut c.k_z,
            "k_s2" => &mut c.k_s2,
            "l_u" => &mut o.l_u,
            "l_v" => &mut o.l_v,
            "l_w" => &mut o.l_w,
            "l_r" => &mut o.l_r,
            "l_fu" => &mut o.l_fu,
            "l_fv" => &mut o.l_fv,
            "l_fw" => &mut o.l_fw,
            "l_fr" => &mut o.l_fr,
            _ => return None,
        })
    }

    /// One gain by name (see [`GAIN_NAMES`]).
    pub fn get(&self, name: &str) -> Option<f64> {
        let mut g = *self;
        g.slot(name).map(|v| *v)
    }

    /// The gains with their names, in the order of [`GAIN_NAMES`].
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        GAIN_NAMES.into_iter().map(|n| (n, self.get(n).unwrap()))
    }

    /// Gains in the order of [`GAIN_NAMES`] (for code that scales them as a vector).
    pub fn as_array(&self) -> [f64; 17] {
        GAIN_NAMES.map(|n| self.get(n).unwrap())
    }

    /// Builds gains from values in the order of [`GAIN_NAMES`] (unchecked; see
    /// [`crate::LoopConfig::validate`]).
    pub fn from_array(a: [f64; 17]) -> Self {
        let mut g = Gains::paper();
        for (n, v) in GAIN_NAMES.into_iter().zip(a) {
            *g.slot(n).unwrap() = v;
        }
        g
    }

    /// Overrides one gain by name; gains must be finite and >= 0.
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        let slot = self.slot(name).ok_or_else(|| {
            CoreError::invalid(
                "gains",
                format!("{name:?}"),
                format!("gain names {}", GAIN_NAMES.join(", ")),
            )
        })?;
        if !(value.is_finite() && value >= 0.0) {
            return Err(CoreError::invalid(
                format!("gains[{name:?}]"),
                value,
                "a finite number >= 0",
            ));
        }
        *slot = value;
        Ok(())
    }
}

/// OPSMC weights (w1, w2, w3) of Eq. (23), the same for the three channels.
/// Default (SPEC Section 6 choice): w1 = 1.0, w2 = 0.2, w3 = 0.002.
pub const DEFAULT_OPSMC_WEIGHTS: [f64; 3] = [1.0, 0.2, 0.002];

/// Validates OPSMC weights: each finite and > 0.
pub fn check_opsmc_weights(w: [f64; 3]) -> Result<[f64; 3]> {
    let [w1, w2, w3] = w;
    for (i, wi) in w.iter().enumerate() {
        if !(wi.is_finite() && *wi > 0.0) {
            return Err(CoreError::invalid(
                "opsmc_weights",
                format!("({w1}, {w2}, {w3})"),
                format!("three finite weights > 0 (w{} = {wi} is not)", i + 1),
            ));
        }
    }
    Ok(w)
}

/// Validates actuator limits (tau_u_max [N], tau_r_max [N m], tau_w_max [N]): each finite
/// and > 0.
pub fn check_tau_limits(l: [f64; 3]) -> Result<[f64; 3]> {
    let [u_max, r_max, w_max] = l;
    for li in l.iter() {
        if !(li.is_finite() && *li > 0.0) {
            return Err(CoreError::invalid(
                "tau_limits",
                format!("({u_max}, {r_max}, {w_max})"),
                "three finite limits > 0 (tau_u_max, tau_r_max, tau_w_max)",
            ));
        }
    }
    Ok(l)
}
