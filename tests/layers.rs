//! The layers import one way: assets → physics → env → learn → mpc (knows neither env nor
//! learn) → safe → sweep → CLI, with viz (drawing) after learn and validate beside env. A
//! `crate::<layer>` path in a source line (comments and doc links aside) outside what its layer
//! may use fails this test, naming the file and the line.

use std::collections::BTreeSet;
use std::path::Path;

/// What every layer may name: the crate's error type (`crate::error`, re-exported as
/// `crate::Error` and `crate::Result`) and the build's revision (`crate::REVISION`, a fact of
/// the build that records carry, not a layer).
const SHARED: &[&str] = &["error", "Error", "Result", "REVISION"];

/// What each layer may name besides itself and [`SHARED`].
const ALLOWED: &[(&str, &[&str])] = &[
    ("physics", &["error"]),
    ("env", &["error", "physics"]),
    ("learn", &["error", "physics", "env"]),
    ("mpc", &[]),
    ("viz", &["error", "physics", "env", "learn"]),
    ("validate", &["error", "physics", "env"]),
    ("safe", &["error", "physics", "env", "learn", "mpc", "viz"]),
    (
        "sweep",
        &[
            "error", "physics", "env", "learn", "mpc", "viz", "safe", "stats",
        ],
    ),
];

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The layers a line names through `crate::<name>`, outside comments.
fn named_layers(line: &str) -> BTreeSet<String> {
    let code = line.split("//").next().unwrap_or("");
    let mut found = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        let after = &rest[i + "crate::".len()..];
        let name: String = after
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if !name.is_empty() {
            found.insert(name);
        }
        rest = after;
    }
    found
}

#[test]
fn each_layer_imports_only_the_layers_before_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut violations = Vec::new();
    for (layer, allowed) in ALLOWED {
        let mut files = Vec::new();
        rust_files(&src.join(layer), &mut files);
        assert!(!files.is_empty(), "src/{layer} has no sources");
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap();
            for (n, line) in text.lines().enumerate() {
                for name in named_layers(line) {
                    let ok = name == *layer
                        || allowed.contains(&name.as_str())
                        || SHARED.contains(&name.as_str());
                    if !ok {
                        violations.push(format!(
                            "{}:{}: {layer} names crate::{name}: {}",
                            f.strip_prefix(&src).unwrap().display(),
                            n + 1,
                            line.trim()
                        ));
                    }
                }
            }
        }
    }
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

#[test]
fn the_checker_sees_a_violation() {
    assert!(named_layers("use crate::env::TaskId; // crate::learn").contains("env"));
    assert!(!named_layers("use crate::env::TaskId; // crate::learn").contains("learn"));
    assert!(named_layers("//! see [`crate::safe`]").is_empty());
}
