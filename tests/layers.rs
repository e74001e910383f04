//! The crate's layers as a test: every module under `src/` names only its own layer or
//! the layers before it in [`LAYERS`] (and `error`, which all share), and only the
//! binding names pyo3, numpy or pythonize. The table is the one in `src/lib.rs`'s docs.
//! Doc comments and comments may link anywhere; code may not. A file's unit tests (its
//! `#[cfg(test)]` module, last in the file by the crate's convention) may build their
//! inputs with any layer, as the integration tests do.

use std::fs;
use std::path::{Path, PathBuf};

/// The layers in dependency order: a module may use its own and earlier ones.
const LAYERS: [&str; 9] = [
    "math",
    "physics",
    "mission",
    "control",
    "closed_loop",
    "env",
    "batch",
    "config",
    "python",
];

/// Modules every layer may use.
const SHARED: [&str; 3] = ["error", "CoreError", "Result"];

/// Crates that only the binding may name.
const BINDING_CRATES: [&str; 3] = ["pyo3", "numpy", "pythonize"];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).expect("src/ is readable") {
        let p = entry.expect("a directory entry").path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The layer index of a file (by its first folder under `src/`), None for `lib.rs` and
/// the shared modules.
fn layer_of(src: &Path, file: &Path) -> Option<usize> {
    let rel = file.strip_prefix(src).expect("a file under src/");
    let first = rel.components().next()?.as_os_str().to_str()?;
    let name = first.strip_suffix(".rs").unwrap_or(first);
    if rel.components().count() == 1 && (name == "lib" || SHARED.contains(&name)) {
        return None;
    }
    Some(
        LAYERS
            .iter()
            .position(|l| *l == name)
            .unwrap_or_else(|| panic!("{} is in no layer of tests/layers.rs", rel.display())),
    )
}

/// The code of a line: what precedes a `//` comment (string literals holding `//` are
/// not a concern in this crate's `use` and path lines).
fn code(line: &str) -> &str {
    match line.find("//") {
        Some(i) => &line[..i],
        None => line,
    }
}

/// Every `crate::<module>` a piece of code names, including grouped imports
/// (`use crate::{a, b::c}`).
fn crate_modules(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let before = rest[..i].chars().next_back();
        rest = &rest[i + "crate::".len()..];
        if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            let end = group.find('}').unwrap_or(group.len());
            for item in group[..end].split(',') {
                let m: String = item
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                out.push(m);
            }
        } else {
            out.push(
                rest.chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect(),
            );
        }
    }
    out
}

fn violations() -> Vec<String> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    assert!(
        files.len() > 20,
        "found only {} files under src/",
        files.len()
    );
    let mut bad = Vec::new();
    for f in &files {
        let layer = layer_of(&src, f);
        let text = fs::read_to_string(f).expect("a readable source file");
        let rel = f.strip_prefix(&src).unwrap().display().to_string();
        for (n, line) in text.lines().enumerate() {
            if line.starts_with("#[cfg(test)]") {
                break;
            }
            let c = code(line);
            if let Some(own) = layer {
                for m in crate_modules(c) {
                    if SHARED.contains(&m.as_str()) || m.is_empty() {
                        continue;
                    }
                    match LAYERS.iter().position(|l| *l == m) {
                        Some(used) if used > own => bad.push(format!(
                            "src/{rel}:{}: layer {} uses the later layer {m}",
                            n + 1,
                            LAYERS[own]
                        )),
                        Some(_) => {}
                        None => bad.push(format!("src/{rel}:{}: crate::{m} is in no layer", n + 1)),
                    }
                }
            }
            if layer != Some(LAYERS.len() - 1) && !rel.starts_with("lib.rs") {
                for k in BINDING_CRATES {
                    let named = c
                        .split(|ch: char| !(ch.is_alphanumeric() || ch == '_' || ch == ':'))
                        .any(|w| w == k || w.starts_with(&format!("{k}::")));
                    if named {
                        bad.push(format!(
                            "src/{rel}:{}: names {k} outside the binding",
                            n + 1
                        ));
                    }
                }
            }
        }
    }
    bad
}

#[test]
fn modules_use_only_earlier_layers() {
    let bad = violations();
    assert!(bad.is_empty(), "layer violations:\n{}", bad.join("\n"));
}

#[test]
fn the_scanner_sees_upward_uses() {
    assert_eq!(
        crate_modules("use crate::{math::lanes, config::EnvArgs};"),
        ["math", "config"]
    );
    assert_eq!(
        crate_modules("x = crate::batch::limits::MAX_ENVS;"),
        ["batch"]
    );
    assert!(crate_modules("my_crate::config").is_empty());
    assert_eq!(code("let a = 1; // crate::config"), "let a = 1; ");
}
