//! Python values into the typed configuration and back: a bounded walk that checks depth,
//! size and cycles before `pythonize` deserialises, field paths and the offending value
//! in error messages, and serde values into Python objects.

use pyo3::prelude::*;
use pyo3::types::{
    PyBool, PyBytes, PyDict, PyFloat, PyFrozenSet, PyInt, PyList, PySet, PyString, PyTuple,
};
use pythonize::Depythonizer;
use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::config;
use crate::error::CoreError;

use super::errors::to_pyerr;
use super::errors::InternalError;

/// A cut `repr` of a Python value for messages (never megabytes, never failing).
pub(super) fn short_repr(obj: &Bound<'_, PyAny>) -> String {
    let r = obj
        .repr()
        .map(|r| r.to_string())
        .unwrap_or_else(|_| format!("<{}>", type_name(obj)));
    cut(&r, 80)
}

pub(super) fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "object".into())
}

/// `s` cut to at most `n` characters (with "...").
pub(super) fn cut(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        let head: String = s.chars().take(n.saturating_sub(3)).collect();
        format!("{head}...")
    }
}

/// Deepest nesting of dicts and sequences an argument may have.
pub(super) const MAX_DEPTH: usize = 16;
/// Most dict entries and sequence items an argument may hold in all.
pub(super) const MAX_ITEMS: usize = 100_000;
/// Whether `obj` is a Python bool or a NumPy bool scalar.
pub(super) fn is_plain_bool(obj: &Bound<'_, PyAny>) -> PyResult<bool> {
    if obj.is_instance_of::<PyBool>() {
        return Ok(true);
    }
    if obj.hasattr("dtype")? && obj.hasattr("tolist")? {
        let ndim: usize = obj.getattr("ndim")?.extract().unwrap_or(1);
        return Ok(ndim == 0 && obj.call_method0("tolist")?.is_instance_of::<PyBool>());
    }
    Ok(false)
}

/// The pre-check of every argument before `pythonize` sees it: nesting at most
/// [`MAX_DEPTH`] levels, no self-reference, at most [`MAX_ITEMS`] entries, str keys, no
/// sets where sequences are expected and no bools where numbers are expected (pythonize
/// would read a set as a sequence and `True` as 1). NumPy arrays and scalars become
/// lists and Python scalars. Returns the value to convert (`obj` itself when nothing was
/// replaced). Errors are `ValueError`s naming the field path.
pub(super) fn normalise<'py>(obj: &Bound<'py, PyAny>, path: &str) -> PyResult<Bound<'py, PyAny>> {
    let mut w = Walk {
        stack: Vec::new(),
        items: 0,
    };
    Ok(w.value(obj, path, false)?.unwrap_or_else(|| obj.clone()))
}

pub(super) struct Walk {
    pub(super) stack: Vec<usize>,
    pub(super) items: usize,
}

impl Walk {
    fn bad(&self, obj: &Bound<'_, PyAny>, path: &str, allowed: &str) -> PyErr {
        let at = if path.is_empty() { "argument" } else { path };
        to_pyerr(CoreError::invalid(at, short_repr(obj), allowed))
    }

    fn count(&mut self, obj: &Bound<'_, PyAny>, path: &str) -> PyResult<()> {
        self.items += 1;
        if self.items > MAX_ITEMS {
            return Err(self.bad(obj, path, &format!("at most {MAX_ITEMS} entries in all")));
        }
        Ok(())
    }

    /// `Some(replacement)` when the value (or something inside) was replaced.
    fn value<'py>(
        &mut self,
        obj: &Bound<'py, PyAny>,
        path: &str,
        bools: bool,
    ) -> PyResult<Option<Bound<'py, PyAny>>> {
        if obj.is_none() {
            return Ok(None);
        }
        if obj.is_instance_of::<PyString>() {
            if bools {
                // pythonize would read "all" as the sequence of its (truthy) characters.
                return Err(self.bad(obj, path, "a bool or a list of bools"));
            }
            return Ok(None);
        }
        if obj.is_instance_of::<PyBool>() {
            if bools {
                return Ok(None);
            }
            return Err(self.bad(obj, path, "a number (a bool is not a number)"));
        }
        if obj.is_instance_of::<PyInt>() || obj.is_instance_of::<PyFloat>() {
            if bools {
                return Err(self.bad(obj, path, "a bool (True or False)"));
            }
            return Ok(None);
        }
        if obj.is_instance_of::<PySet>() || obj.is_instance_of::<PyFrozenSet>() {
            return Err(self.bad(obj, path, "a list or tuple (a set has no order)"));
        }
        // No argument is binary data: pythonize would read bytes as a sequence of ints.
        if obj.is_instance_of::<PyBytes>()
            || obj.is_instance_of::<pyo3::types::PyByteArray>()
            || obj.is_instance_of::<pyo3::types::PyMemoryView>()
        {
            return Err(self.bad(
                obj,
                path,
                "a number, a string, a list or a dict (not bytes)",
            ));
        }
        let is_dict = obj.is_instance_of::<PyDict>();
        let is_seq = obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>();
        if !is_dict && !is_seq {
            // NumPy arrays and scalars: their plain Python form, checked in turn.
            if obj.hasattr("tolist")? && obj.hasattr("dtype")? {
                let plain = obj.call_method0("tolist")?;
                return Ok(Some(self.value(&plain, path, bools)?.unwrap_or(plain)));
            }
            return Ok(None); // pythonize reports its type
        }
        let id = obj.as_ptr() as usize;
        if self.stack.contains(&id) {
            return Err(self.bad(obj, path, "a value that does not contain itself"));
        }
        if self.stack.len() >= MAX_DEPTH {
            return Err(self.bad(
                obj,
                path,
                &format!("values nested at most {MAX_DEPTH} levels deep"),
            ));
        }
        self.stack.push(id);
        let out = if let Ok(d) = obj.cast::<PyDict>() {
            let mut new: Vec<(Bound<'py, PyAny>, Bound<'py, PyAny>)> = Vec::new();
            let mut changed = false;
            for (k, v) in d.iter() {
                self.count(obj, path)?;
                let Ok(key) = k.cast::<PyString>() else {
                    let at = if path.is_empty() {
                        "argument name"
                    } else {
                        path
                    };
                    return Err(to_pyerr(CoreError::invalid(
                        cut(at, 80),
                        format!("a key {}", short_repr(&k)),
                        "str keys",
                    )));
                };
                let key_s = key.to_cow().map(|c| cut(&c, 40)).unwrap_or_default();
                let sub = if path.is_empty() {
                    key_s.clone()
                } else {
                    format!("{path}.{key_s}")
                };
                let b = bools || config::BOOL_FIELDS.contains(&key_s.as_str());
                if key_s == "record" && !is_plain_bool(&v)? {
                    // pythonize reads any object as a bool by its truthiness.
                    return Err(self.bad(&v, &sub, "a bool (True or False)"));
                }
                match self.value(&v, &sub, b)? {
                    Some(r) => {
                        changed = true;
                        new.push((k, r));
                    }
                    None => new.push((k, v)),
                }
            }
            if changed {
                let nd = PyDict::new(obj.py());
                for (k, v) in new {
                    nd.set_item(k, v)?;
                }
                Some(nd.into_any())
            } else {
                None
            }
        } else {
            let mut new: Vec<Bound<'py, PyAny>> = Vec::new();
            let mut changed = false;
            for (i, v) in obj.try_iter()?.enumerate() {
                self.count(obj, path)?;
                let v = v?;
                match self.value(&v, &format!("{path}[{i}]"), bools)? {
                    Some(r) => {
                        changed = true;
                        new.push(r);
                    }
                    None => new.push(v),
                }
            }
            if changed {
                Some(PyList::new(obj.py(), new)?.into_any())
            } else {
                None
            }
        };
        self.stack.pop();
        Ok(out)
    }
}

/// Converts a Python argument set into the core's typed configuration `T` (one of
/// [`config::SimulateArgs`], [`config::EnvArgs`], [`config::ResetOptions`],
/// [`config::SuiteSpec`]) with `pythonize`, after [`normalise`]. `what` names the whole
/// set in messages about its top level.
pub(super) fn from_py<T: DeserializeOwned>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<T> {
    let obj = normalise(obj, "")?;
    let mut de = Depythonizer::from_object(&obj);
    config::from_deserializer::<T, _>(what, &mut de).map_err(|e| to_pyerr(with_value(e, &obj)))
}

/// A shape error whose message does not show the value (e.g. pythonize's
/// "OverflowError: out of range integral type conversion attempted") gets the value at
/// its field path, cut, so that every message names the path, the value and what is
/// wrong.
pub(super) fn with_value(e: CoreError, root: &Bound<'_, PyAny>) -> CoreError {
    const OTHER: &str = "got a value of another type; ";
    let CoreError::Config { path, message } = e else {
        return e;
    };
    let rest = if let Some(r) = message.strip_prefix(OTHER) {
        r.to_string()
    } else if !message.contains("got ") {
        // serde's "..., expected X" as this crate's "...; allowed: X".
        message.replacen(", expected ", "; allowed: ", 1)
    } else {
        return CoreError::Config { path, message };
    };
    let Some(v) = lookup(root, &path) else {
        return CoreError::Config { path, message };
    };
    let rest = if rest.contains("OverflowError") {
        // pythonize's conversion error of an int out of the field's integer type.
        if v.lt(0).unwrap_or(false) {
            "allowed: a non-negative integer in the field's range".to_string()
        } else {
            "allowed: a smaller integer (the field's range)".to_string()
        }
    } else {
        rest
    };
    // Strings as the core shows them ("two"), everything else as its repr; both cut.
    let shown = match v.cast::<PyString>() {
        Ok(st) => format!("{:?}", cut(&st.to_cow().unwrap_or_default(), 78)),
        Err(_) => short_repr(&v),
    };
    CoreError::Config {
        message: format!("got {shown}; {rest}"),
        path,
    }
}

/// The value at a field path such as `path.waypoints[2]` inside `root`.
pub(super) fn lookup<'py>(root: &Bound<'py, PyAny>, path: &str) -> Option<Bound<'py, PyAny>> {
    let mut cur = root.clone();
    for part in path.split('.') {
        let (key, rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            cur = cur.cast::<PyDict>().ok()?.get_item(key).ok()??;
        }
        for idx in rest.split('[').filter(|x| !x.is_empty()) {
            let i: usize = idx.trim_end_matches(']').parse().ok()?;
            cur = cur.get_item(i).ok()?;
        }
    }
    Some(cur)
}

/// A core value as a Python object (dicts, lists, floats, str, None).
pub(super) fn to_py<'py, T: Serialize>(py: Python<'py>, v: &T) -> PyResult<Bound<'py, PyAny>> {
    pythonize::pythonize(py, v).map_err(|e| InternalError::new_err(e.to_string()))
}

/// An integer argument (a Python int or NumPy integer, not a bool) in `[lo, hi]`;
/// anything else is a `ValueError` naming `name`.
pub(super) fn int_arg(obj: &Bound<'_, PyAny>, name: &str, lo: u64, hi: u64) -> PyResult<u64> {
    let bad = || {
        to_pyerr(CoreError::invalid(
            name,
            short_repr(obj),
            format!("an integer from {lo} to {hi}"),
        ))
    };
    if obj.is_instance_of::<PyBool>() {
        return Err(bad());
    }
    match obj.extract::<u64>() {
        Ok(v) if (lo..=hi).contains(&v) => Ok(v),
        _ => Err(bad()),
    }
}
