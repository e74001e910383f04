//! A batch's saved state (no paper equation): the format's magic bytes and version,
//! the postcard payload of parameters, envs and generators, and the FNV-1a checksum that
//! loading checks, with the invariants, before anything touches the state.

use crate::closed_loop::Cancel;
use crate::env::{Env, EnvParams};
use crate::error::{CoreError, Result};

use super::{limits, Autoreset, Batch};

/// First bytes of a saved batch.
pub const STATE_MAGIC: [u8; 4] = *b"UUVG";
/// Format version of a saved batch (bumped whenever the layout changes).
pub const STATE_VERSION: u32 = 4;

/// Envs (and checksum bytes, times 4096) between two cancellation checks of the
/// saved-state code.
pub const STATE_CHUNK: usize = 1024;

/// The error of a saved-state call stopped by its cancelled token.
fn interrupted() -> CoreError {
    CoreError::invalid("state", "an interrupt (Ctrl-C)", "an uninterrupted call")
}

/// FNV-1a 64 of `bytes`; a cancelled `cancel` stops it with an error.
fn fnv1a(bytes: &[u8], cancel: &Cancel) -> Result<u64> {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for chunk in bytes.chunks(STATE_CHUNK * 4096) {
        if cancel.is_cancelled() {
            return Err(interrupted());
        }
        for b in chunk {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    Ok(h)
}

impl Batch {
    /// Serialises the whole batch (parameters, every env's state and generator):
    /// [`STATE_MAGIC`], the format version [`STATE_VERSION`] (u32, little endian), the
    /// postcard payload, and an FNV-1a 64 checksum of everything before it (u64, little
    /// endian).
    pub fn to_bytes(&self) -> Vec<u8> {
        // Never cancelled, the writer cannot fail.
        self.write_bytes(&Cancel::never()).unwrap_or_default()
    }

    /// [`Batch::to_bytes`] that stops with an error once `cancel` is cancelled, checked
    /// every [`STATE_CHUNK`] envs, so that saving a large batch can be stopped (Ctrl-C in
    /// Python).
    pub fn to_bytes_interruptible(&self, cancel: &Cancel) -> Result<Vec<u8>> {
        self.write_bytes(cancel)
    }

    /// The payload is written field by field exactly as postcard encodes the struct
    /// (fields in declaration order, a sequence as its varint length and its elements), one
    /// env at a time.
    fn write_bytes(&self, cancel: &Cancel) -> Result<Vec<u8>> {
        let enc = |e: postcard::Error| CoreError::invalid("state", e, "serialisable state");
        let mut out = STATE_MAGIC.to_vec();
        out.extend_from_slice(&STATE_VERSION.to_le_bytes());
        out.extend(postcard::to_stdvec(&self.params).map_err(enc)?);
        out.extend(postcard::to_stdvec(&self.envs.len()).map_err(enc)?);
        for (i, env) in self.envs.iter().enumerate() {
            if i % STATE_CHUNK == 0 && cancel.is_cancelled() {
                return Err(interrupted());
            }
            out.extend(postcard::to_stdvec(env).map_err(enc)?);
        }
        out.extend(postcard::to_stdvec(&self.needs_reset).map_err(enc)?);
        out.extend(postcard::to_stdvec(&self.autoreset).map_err(enc)?);
        out.extend(postcard::to_stdvec(&self.num_threads).map_err(enc)?);
        let sum = fnv1a(&out, cancel)?;
        out.extend_from_slice(&sum.to_le_bytes());
        Ok(out)
    }

    /// Restores a batch from [`Batch::to_bytes`]: checks the header, the version and the
    /// checksum, decodes, then checks the invariants (lengths, env count, finite states,
    /// parameters) before the batch can be used. Corrupted input is an error, never a
    /// panic. `cancel` is polled every [`STATE_CHUNK`] envs (and checksum chunks): once it
    /// is cancelled the call ends with an error.
    pub fn from_bytes(bytes: &[u8], cancel: &Cancel) -> Result<Self> {
        let bad = |why: &str| {
            CoreError::invalid(
                "state",
                format!("{} bytes", bytes.len()),
                format!("bytes from Batch.to_bytes of this uuv-gym version ({why})"),
            )
        };
        let head = STATE_MAGIC.len() + 4;
        if bytes.len() < head + 8 || bytes[..STATE_MAGIC.len()] != STATE_MAGIC[..] {
            return Err(bad("no uuv-gym state header"));
        }
        let mut v = [0u8; 4];
        v.copy_from_slice(&bytes[STATE_MAGIC.len()..head]);
        let version = u32::from_le_bytes(v);
        if version != STATE_VERSION {
            return Err(bad(&format!(
                "format version {version}, this build reads {STATE_VERSION}"
            )));
        }
        let (body, tail) = bytes.split_at(bytes.len() - 8);
        let mut c = [0u8; 8];
        c.copy_from_slice(tail);
        if u64::from_le_bytes(c) != fnv1a(body, cancel)? {
            return Err(bad("checksum mismatch: corrupted or truncated"));
        }
        let undecodable = |e: postcard::Error| bad(&format!("undecodable: {e}"));
        let (params, rest) =
            postcard::take_from_bytes::<EnvParams>(&body[head..]).map_err(undecodable)?;
        let (n, mut rest) = postcard::take_from_bytes::<usize>(rest).map_err(undecodable)?;
        if n == 0 || n as u64 > limits::MAX_ENVS {
            return Err(bad(&format!("{n} envs")));
        }
        // Every env takes well over 64 bytes: no allocation beyond what the input holds.
        let mut envs = Vec::with_capacity(n.min(rest.len() / 64 + 1));
        for i in 0..n {
            if i % STATE_CHUNK == 0 && cancel.is_cancelled() {
                return Err(interrupted());
            }
            let (env, r) = postcard::take_from_bytes::<Env>(rest).map_err(undecodable)?;
            envs.push(env);
            rest = r;
        }
        let (needs_reset, rest) =
            postcard::take_from_bytes::<Vec<bool>>(rest).map_err(undecodable)?;
        let (autoreset, rest) =
            postcard::take_from_bytes::<Autoreset>(rest).map_err(undecodable)?;
        let (num_threads, rest) = postcard::take_from_bytes::<usize>(rest).map_err(undecodable)?;
        if !rest.is_empty() {
            return Err(bad("trailing bytes"));
        }
        let mut b = Batch {
            params,
            envs,
            needs_reset,
            autoreset,
            num_threads,
            pool: None,
            pool_pid: 0,
        };
        b.check().map_err(|why| bad(&why))?;
        b.ensure_pool();
        Ok(b)
    }

    /// The invariants of a loaded batch.
    fn check(&self) -> std::result::Result<(), String> {
        let n = self.envs.len();
        if n == 0 || n as u64 > limits::MAX_ENVS || self.needs_reset.len() != n {
            return Err(format!(
                "{n} envs and {} reset flags",
                self.needs_reset.len()
            ));
        }
        if self.num_threads == 0 || self.num_threads as u64 > limits::MAX_THREADS {
            return Err(format!("{} threads", self.num_threads));
        }
        let p = &self.params;
        let dims_ok = p.mode.obs_dim() == crate::env::observation::obs_dim(p.mode);
        let base_ok = p.base.validate().is_ok()
            && p.hold >= 1
            && (1..=limits::MAX_EPISODE_STEPS).contains(&p.max_episode_steps)
            && (1..=limits::MAX_N_SUB).contains(&p.base.n_sub);
        if !(dims_ok && base_ok) {
            return Err("invalid parameters".into());
        }
        match self.envs.iter().position(|e| !e.check(p)) {
            Some(i) => Err(format!("env {i} fails its invariants")),
            None => Ok(()),
        }
    }
}
