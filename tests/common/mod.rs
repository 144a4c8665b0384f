//! Shared test fixtures and helpers: the TOML pieces in tests/fixtures/, composed by
//! concatenation, the bundled scenes, running the `polarad` binary and checking its exit,
//! and fresh output directories. tests/integration.rs declares this module once; the test
//! files say `use crate::common;` (tests/mpi.rs, a test binary of its own, includes it by
//! `#[path]`).

#![allow(dead_code)] // each test file uses a different subset

use polarad::scene::Scene;
use std::path::{Path, PathBuf};

/// tests/fixtures/NAME.
pub fn fixture_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("fixtures")
        .join(name)
}

/// The text of the fixtures `names`, one after the other.
pub fn compose(names: &[&str]) -> String {
    names
        .iter()
        .map(|n| {
            std::fs::read_to_string(fixture_path(n)).unwrap_or_else(|e| panic!("fixture {n}: {e}"))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// A scene from TOML text with `--set` overrides (panics with the message on error).
pub fn scene_from(text: &str, overrides: &[&str]) -> Scene {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Scene::from_str(text, &fixture_path("composed.toml"), &o).unwrap_or_else(|e| panic!("{e}"))
}

/// scenes/NAME (a bundled scene).
pub fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

/// Conductor walls lit by a linearly polarized lamp: U and V ≠ 0 off the mirror planes.
pub const CONDUCTOR_POLARIZED: [&str; 3] = [
    "materials.wall.fresnel_fraction=1",
    "materials.wall.ior=[0.2, 3.0]",
    "luminaires.0.stokes=[1, 1, 0, 0]",
];

/// The irradiance at `p` (normal `n`) from the convex polygon with corners
/// `v` (in order, wholly in view of `p`, radiance M/π with exitance M = 1): Lambert's
/// contour integral (1/2π) |Σ_i γ_i n·u_i|, written out here so the reference does not
/// share the library's code (docs/model.md eq. 67 states the same formula).
pub fn lambert_polygon(p: glam::DVec3, n: glam::DVec3, v: &[glam::DVec3]) -> f64 {
    let mut sum = 0.0;
    for i in 0..v.len() {
        let (a, b) = (v[i] - p, v[(i + 1) % v.len()] - p);
        let c = a.cross(b);
        sum += c.length().atan2(a.dot(b)) * n.dot(c) / c.length();
    }
    sum.abs() / (2.0 * std::f64::consts::PI)
}

/// The exact irradiance at a detector of tests/fixtures/glowing_wall.toml: a glowing wall
/// (exitance 1, nothing reflects) on the plane y = 2, x ∈ [0, 2], z ∈ [0, 1.5], behind a
/// black block [0, 2] × [1.2, 1.3] × [0, 0.6] as wide as the wall. A detector at
/// (1, y₀, z₀) sees the wall above a horizontal line z_min, where its rays graze the
/// block's top edge (the front edge y = 1.2 for z₀ < 0.6, the back edge y = 1.3 above),
/// so the exact irradiance is the point-to-rectangle form factor of x ∈ [0, 2],
/// z ∈ [z_min, 1.5]; 0 where that line lies above the wall's top.
pub fn glowing_wall_exact(position: glam::DVec3, normal: glam::DVec3) -> f64 {
    use glam::DVec3;
    let (y0, z0) = (position.y, position.z);
    let edge = if z0 < 0.6 { 1.2 } else { 1.3 };
    let z_min = z0 + (0.6 - z0) * (2.0 - y0) / (edge - y0);
    if z_min >= 1.5 {
        return 0.0;
    }
    let z = z_min.max(0.0);
    let v = [
        DVec3::new(0.0, 2.0, z),
        DVec3::new(2.0, 2.0, z),
        DVec3::new(2.0, 2.0, 1.5),
        DVec3::new(0.0, 2.0, 1.5),
    ];
    lambert_polygon(position, normal, &v)
}

/// Runs the `polarad` binary of this build from the repository root.
pub fn polarad(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_polarad"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cannot run the polarad binary")
}

/// Starts the `polarad` binary of this build from the repository root, its stdout
/// discarded and its stderr piped (for tests that signal or race a run).
pub fn spawn(args: &[&str]) -> std::process::Child {
    std::process::Command::new(env!("CARGO_BIN_EXE_polarad"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("cannot start the polarad binary")
}

/// Asserts the exit code of a run, showing its stdout and stderr when it differs.
pub fn assert_exit(o: &std::process::Output, code: i32, what: &str) {
    assert_eq!(
        o.status.code(),
        Some(code),
        "{what}: expected exit code {code}\nstdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The stdout of a run that must exit 0 (its stdout and stderr are shown if it did not).
pub fn ok(o: &std::process::Output, what: &str) -> String {
    assert_exit(o, 0, what);
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A path under the system's temporary directory for one test's outputs, named after
/// `tag` and this process, with nothing left there from an earlier run (not created:
/// polarad creates its `--out` directories itself).
pub fn scratch_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("polarad-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// `scratch_dir(tag)`, created (empty), for tests that write their own files into it.
pub fn empty_dir(tag: &str) -> PathBuf {
    let d = scratch_dir(tag);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

/// Bytes of a run's stdout or stderr as text.
pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A run's stdout as text.
pub fn stdout(o: &std::process::Output) -> String {
    text(&o.stdout)
}

/// A run's stderr as text.
pub fn stderr(o: &std::process::Output) -> String {
    text(&o.stderr)
}
