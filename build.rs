//! Empty on purpose: it exists so that the `[build-dependencies]` entry for `syn` in
//! Cargo.toml takes part in feature resolution (cargo ignores build-dependencies of a
//! package without a build script). That entry gives `syn` the features bindgen (the `mpi`
//! feature) and pyo3 (python/) turn on, so that the derive macros and every crate using
//! them are compiled once for all builds of the workspace.
fn main() {
    // Rerun only when this file changes, not on every change of the package's sources.
    println!("cargo:rerun-if-changed=build.rs");
}
