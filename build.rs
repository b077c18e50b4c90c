//! With the `mujoco` feature: embed an rpath to the project-local MuJoCo (`make mujoco`) so the
//! binaries run without LD_LIBRARY_PATH, and fail early with a clear message when it is missing.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!(
        "cargo::rustc-env=DEEPSAFEMPC_REVISION={}",
        revision().unwrap_or_else(|| "unknown".into())
    );
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    let dir = std::env::var("MUJOCO_DYNAMIC_LINK_DIR").unwrap_or_default();
    if !std::path::Path::new(&dir).join("libmujoco.so").exists() {
        panic!(
            "MuJoCo 3.17.0 not found in '{dir}': run `make mujoco` first (it downloads the PyPI wheel mujoco==3.17.0 and unpacks libmujoco there)"
        );
    }
    println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
}

/// The git revision this crate is built from (`abc1234`, `abc1234-dirty` with uncommitted
/// changes to tracked files), when the manifest's folder is the top of a git checkout (not a
/// packaged crate inside one). The build script reruns when a commit, the index or the sources
/// change, so the recorded revision follows them.
fn revision() -> Option<String> {
    let dir = std::env::var("CARGO_MANIFEST_DIR").ok()?;
    let git = |args: &[&str]| {
        let out = std::process::Command::new("git")
            .arg("-C")
            .arg(&dir)
            .args(args)
            .output()
            .ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    let top = git(&["rev-parse", "--show-toplevel"])?;
    if std::fs::canonicalize(&top).ok()? != std::fs::canonicalize(&dir).ok()? {
        return None;
    }
    for watched in [
        ".git/HEAD",
        ".git/logs/HEAD",
        ".git/index",
        "src",
        "Cargo.toml",
    ] {
        println!("cargo::rerun-if-changed={watched}");
    }
    let head = git(&["rev-parse", "--short=7", "HEAD"])?;
    let dirty = !git(&["status", "--porcelain", "--untracked-files=no"])?.is_empty();
    Some(if dirty { format!("{head}-dirty") } else { head })
}
