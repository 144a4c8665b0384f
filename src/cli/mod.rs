//! The command line's shared parts: scene arguments, default output folders, argument
//! checks and the terminal progress bars. One file per command beside this one.

pub mod check;
pub mod compare;
pub mod mc;
pub mod merge;
pub mod mueller;
pub mod paper;
pub mod progress;
pub mod solve;
pub mod sweep;

use clap::Args;
use polarad::error::{Error, Result};
use polarad::scene::Scene;
use std::path::{Path, PathBuf};

#[derive(Args, Clone)]
pub struct SceneArgs {
    /// The scene file (TOML; see README.md for the format).
    pub scene: PathBuf,
    /// Override a value of the scene file, e.g. --set materials.wall.fresnel_fraction=0.3
    /// (array entries by index: --set surfaces.0.divisions=4). Repeatable.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub set: Vec<String>,
}

impl SceneArgs {
    pub fn load(&self) -> Result<Scene> {
        Scene::load(&self.scene, &self.set)
    }
}

/// results/<scene file stem><suffix>.
pub fn default_out(scene: &Path, suffix: &str) -> PathBuf {
    let stem = scene
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("scene");
    PathBuf::from("results").join(format!("{stem}{suffix}"))
}

pub fn check_tol(tol: f64) -> Result<()> {
    if !(tol.is_finite() && tol > 0.0 && tol < 1.0) {
        return Err(Error::input(format!("--tol must lie in (0, 1), got {tol}")));
    }
    Ok(())
}

pub fn check_walks(walks: u64) -> Result<()> {
    if walks == 0 {
        return Err(Error::input("--walks must be at least 1"));
    }
    Ok(())
}

/// Refuses an output path that exists and is not a directory (a bad argument, exit 2),
/// before any work is done.
pub fn check_out_dir(out: &Path) -> Result<()> {
    if out.exists() && !out.is_dir() {
        return Err(Error::input(format!(
            "--out {}: exists and is not a directory",
            out.display()
        )));
    }
    Ok(())
}

/// The worker-thread count: at least 1, at most [`MAX_THREADS_PER_CORE`] per core (more
/// threads only add scheduling cost: 10000 threads took over 60 s for 20000 walks).
/// A larger request is clamped with a notice on stderr.
pub fn check_threads(threads: Option<usize>) -> Result<Option<usize>> {
    let Some(t) = threads else { return Ok(None) };
    if t == 0 {
        return Err(Error::input("--threads must be at least 1"));
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let max = MAX_THREADS_PER_CORE * cores;
    if t > max {
        eprintln!("note: --threads {t} clamped to {max} ({MAX_THREADS_PER_CORE} per core, {cores} cores); results do not depend on the thread count");
        return Ok(Some(max));
    }
    Ok(Some(t))
}

/// See [`check_threads`].
pub const MAX_THREADS_PER_CORE: usize = 4;
