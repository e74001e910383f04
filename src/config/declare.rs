//! One declaration per argument field (no paper equation): [`declare_args!`] turns a
//! table of fields, each with its type, default, front-end type name, one-line doc and,
//! for bounded numbers, its range and unit, into the struct (serde's `default` and
//! `deny_unknown_fields`), its `Default`, its argument docs ([`ArgDoc`], exported to
//! the front ends) and its rows of the range table ([`super::ranges()`]), so that a new
//! bounded field is one line plus its use.

use serde::Serialize;

/// The documentation of one argument, as the front ends show it.
#[derive(Serialize, Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArgDoc {
    /// The argument's name.
    pub name: &'static str,
    /// Its type as a Python user writes it ("float", "3 floats", "str or None").
    pub kind: &'static str,
    /// What it does, with its unit.
    pub doc: &'static str,
}

/// Declares an argument struct field by field:
///
/// ```text
/// declare_args! {
///     /// Struct docs.
///     pub struct Args {
///         name: Type = default; "front-end type", "one-line doc";
///         bounded: f64 = 1.0; "float", "doc", range(min, max, "unit", "note");
///     }
/// }
/// ```
///
/// The struct gets `Serialize`, `Deserialize` (`default`, `deny_unknown_fields`), `Debug`,
/// `Clone` and `PartialEq`; `Args::DOCS` lists every field's [`ArgDoc`] and
/// `Args::RANGES` the range rows of the bounded ones, in declaration order.
macro_rules! declare_args {
    (
        $(#[$sm:meta])*
        pub struct $name:ident {
            $(
                $field:ident : $ty:ty = $default:expr ; $kind:literal , $doc:literal
                $( , range($min:expr, $max:expr, $unit:literal, $note:literal) )?
            );* $(;)?
        }
    ) => {
        $(#[$sm])*
        #[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
        #[serde(default, deny_unknown_fields)]
        pub struct $name {
            $(
                #[doc = $doc]
                pub $field: $ty,
            )*
        }

        impl Default for $name {
            fn default() -> Self {
                $name {
                    $( $field: $default, )*
                }
            }
        }

        impl $name {
            /// Every field's documentation, in declaration order.
            pub const DOCS: &'static [$crate::config::declare::ArgDoc] = &[
                $( $crate::config::declare::ArgDoc {
                    name: stringify!($field),
                    kind: $kind,
                    doc: $doc,
                }, )*
            ];

            /// The range rows of the bounded fields, in declaration order.
            pub const RANGES: &'static [$crate::config::ranges::Range] = &[
                $( $( $crate::config::ranges::Range {
                    field: stringify!($field),
                    min: $min,
                    max: $max,
                    unit: $unit,
                    note: $note,
                }, )? )*
            ];
        }
    };
}

/// [`declare_args!`] with the closed loop's options, which `simulate` and the envs share,
/// declared once between two groups of the struct's own fields:
/// `with_loop_options! { pub struct Args { [fields before;] [fields after;] } }`. The
/// loop options are the control period, the RK4 steps, the guidance law, the reference
/// derivatives, the observer gain scaling, the gains, the OPSMC weights and the
/// actuator limits (SPEC Sections 4-8 defaults).
macro_rules! with_loop_options {
    (
        $(#[$sm:meta])*
        pub struct $name:ident { [$($pre:tt)*] [$($post:tt)*] }
    ) => {
        $crate::config::declare::declare_args! {
            $(#[$sm])*
            pub struct $name {
                $($pre)*
                dt: f64 = 0.1;
                    "float", "control period [s]";
                n_sub: u32 = 2;
                    "int", "RK4 steps per control period";
                guidance: GuidanceLaw = GuidanceLaw::Ppg;
                    "str", "\"ppg\" or \"ppg-atan2\"";
                derivative: DerivativeMode = DerivativeMode::Filter;
                    "str", "\"filter\" or \"difference\"";
                observer_gains: ObserverGainMode = ObserverGainMode::Default;
                    "str", "\"default\" or \"literal-gains\"";
                gains: Option<BTreeMap<String, f64>> = None;
                    "dict or None", "gain overrides by name (None: the paper's)";
                opsmc_weights: Vec<f64> = DEFAULT_OPSMC_WEIGHTS.to_vec();
                    "3 floats", "OPSMC weights (w1, w2, w3)";
                tau_limits: Option<Vec<f64>> = None;
                    "3 floats or None", "actuator limits [N, N m, N] (None: unlimited)";
                $($post)*
            }
        }
    };
}

pub(crate) use declare_args;
pub(crate) use with_loop_options;
