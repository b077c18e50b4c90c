//! With the `mujoco` feature: embed an rpath to the project-local MuJoCo (`make mujoco`) so the
//! binaries run without LD_LIBRARY_PATH, and fail early with a clear message when it is missing.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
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
