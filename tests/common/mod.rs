//! Shared test fixtures: the TOML pieces in tests/fixtures/, composed by concatenation,
//! and the bundled scenes. Each test file that needs them says `mod common;`.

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
