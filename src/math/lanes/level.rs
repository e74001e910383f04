//! The dispatch level (no paper equation): which lane width the batch steps with and
//! which instruction set the code is compiled for ([`Level`], [`compiled_for`]), chosen
//! from the CPU, the `UUV_GYM_SIMD` variable or [`set_level`]. Every level gives the same
//! bits (the rules of [`crate::math::lanes`]).

/// A dispatch level of the batch's lane kernels (and of how the one-vehicle code is
/// compiled, [`Level::one_vehicle`]).
#[derive(
    serde::Serialize, serde::Deserialize, Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord,
)]
pub enum Level {
    /// One vehicle at a time, portable code (every architecture).
    Scalar,
    /// Packs of 4 vehicles in 256-bit AVX2 registers (x86-64).
    Avx2,
    /// Packs of 8 vehicles in 512-bit AVX-512F registers (x86-64).
    Avx512,
}

/// The environment variable that forces a level: `scalar`, `avx2` or `avx512`.
pub const SIMD_ENV_VAR: &str = "UUV_GYM_SIMD";

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 3] = [Level::Scalar, Level::Avx2, Level::Avx512];

    /// The level's name as `UUV_GYM_SIMD` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// Vehicles stepped together at this level.
    pub fn lanes(self) -> usize {
        match self {
            Level::Scalar => 1,
            Level::Avx2 => 4,
            Level::Avx512 => 8,
        }
    }

    /// Parses a level name.
    pub fn parse(name: &str) -> crate::Result<Level> {
        Level::ALL
            .into_iter()
            .find(|l| l.name() == name)
            .ok_or_else(|| {
                crate::CoreError::invalid(
                    SIMD_ENV_VAR,
                    format!("{name:?}"),
                    "\"scalar\", \"avx2\", \"avx512\"",
                )
            })
    }

    /// Whether this CPU can run the level.
    pub fn supported(self) -> bool {
        match self {
            Level::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Level::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Level::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The level one-vehicle code ([`crate::simulate`], the single env) is compiled for
    /// at this level, by [`compiled_for`]: avx2 at avx2 and avx512 (the code tested on
    /// AVX2 machines), scalar at scalar. The same bits either way.
    #[inline]
    pub fn one_vehicle(self) -> Level {
        match self {
            Level::Scalar => Level::Scalar,
            Level::Avx2 | Level::Avx512 => Level::Avx2,
        }
    }

    /// The highest level this CPU supports.
    pub fn detected() -> Level {
        Level::ALL
            .into_iter()
            .rev()
            .find(|l| l.supported())
            .unwrap_or(Level::Scalar)
    }

    /// The levels this CPU supports, lowest first.
    pub fn available() -> Vec<Level> {
        Level::ALL.into_iter().filter(|l| l.supported()).collect()
    }
}

/// `f()`, compiled for `level`'s vector unit: AVX2 at avx2, AVX-512F at avx512 (each when
/// the CPU has it, checked here), portable code otherwise. `f` should be an
/// `#[inline(always)]` closure: it and everything it inlines are then compiled into a
/// function with the level's `#[target_feature]`. The same bits at every level (the
/// module documentation says why).
#[inline(always)]
pub fn compiled_for<T>(level: Level, f: impl FnOnce() -> T) -> T {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        unsafe fn avx2<T>(f: impl FnOnce() -> T) -> T {
            f()
        }
        #[target_feature(enable = "avx512f")]
        unsafe fn avx512<T>(f: impl FnOnce() -> T) -> T {
            f()
        }
        if level.supported() {
            match level {
                // SAFETY (both): the CPU has the level's feature (`supported` checks).
                Level::Avx2 => return unsafe { avx2(f) },
                Level::Avx512 => return unsafe { avx512(f) },
                Level::Scalar => {}
            }
        }
    }
    f()
}

/// The error for `name` = `value`, a level this CPU lacks.
fn unsupported(name: &str, value: &str) -> crate::CoreError {
    let have: Vec<String> = Level::available()
        .iter()
        .map(|l| format!("{:?}", l.name()))
        .collect();
    crate::CoreError::invalid(
        name,
        value,
        format!("a level this CPU supports: {}", have.join(", ")),
    )
}

/// The level in use: 0 = not yet chosen, else 1 + the index in [`Level::ALL`].
static ACTIVE: std::sync::atomic::AtomicU8 = std::sync::atomic::AtomicU8::new(0);

/// The level from `UUV_GYM_SIMD` when set (an error when it names no level or one this
/// CPU lacks), else the detected one.
pub fn level_from_env() -> crate::Result<Level> {
    match std::env::var(SIMD_ENV_VAR) {
        Ok(v) if !v.is_empty() => {
            let l = Level::parse(&v)?;
            if !l.supported() {
                return Err(unsupported(SIMD_ENV_VAR, &format!("{v:?}")));
            }
            Ok(l)
        }
        _ => Ok(Level::detected()),
    }
}

/// The level the batch steps with (and [`crate::simulate`] and the single env run at,
/// [`Level::one_vehicle`]): the one set by [`set_level`], else the one of
/// [`level_from_env`] (the detected level when the variable is invalid; the Python
/// module refuses to import with an invalid one).
pub fn level() -> Level {
    match ACTIVE.load(std::sync::atomic::Ordering::Relaxed) {
        0 => {
            let l = level_from_env().unwrap_or_else(|_| Level::detected());
            ACTIVE.store(1 + l as u8, std::sync::atomic::Ordering::Relaxed);
            l
        }
        i => Level::ALL[(i - 1) as usize],
    }
}

/// Forces the level of every later batch step (an error, changing nothing, when this CPU
/// lacks it).
pub fn set_level(l: Level) -> crate::Result<()> {
    if !l.supported() {
        return Err(unsupported("level", &format!("{:?}", l.name())));
    }
    ACTIVE.store(1 + l as u8, std::sync::atomic::Ordering::Relaxed);
    Ok(())
}
