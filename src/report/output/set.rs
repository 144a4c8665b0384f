//! Output sets: the files of one run written into a temporary sibling of `--out`, marked
//! and swapped in whole; what polarad may replace and remove.

use super::lock::Lock;
use super::signals;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The files polarad's commands write into an `--out` directory (the signal handler
/// removes these names, and their temporary names, from a set being written).
pub const OUTPUT_FILES: &[&str] = &[
    "detectors.csv",
    "patches.csv",
    "summary.json",
    "blocks.json",
    "sweep.csv",
    "sweep.svg",
    "sweep.png",
    "compare.csv",
    "compare.svg",
    "compare.png",
    "suite.csv",
    "suite.json",
    "suite.svg",
    "suite.png",
    "A.mtx",
    "b.mtx",
    "x.mtx",
    "system.json",
    "push.mtx",
    "links.mtx",
    "pull.mtx",
    "bench.csv",
    "history.csv",
    "bench.json",
    "convergence.svg",
    "convergence.png",
    "paper.csv",
    "floor_line.svg",
    "floor_line.png",
    "intensity.svg",
    "intensity.png",
    "floor_centre_difference.svg",
    "floor_centre_difference.png",
    "floor_centre_polarization.svg",
    "floor_centre_polarization.png",
    "floor_grid_map.svg",
    "floor_grid_map.png",
    "wall_dop_map.svg",
    "wall_dop_map.png",
    "grids.csv",
];

/// The mark of a directory polarad wrote: a small JSON manifest (the writer, the command
/// line, and the name and size of every file of the set), written into every output set
/// just before it is swapped in. An existing `--out` directory is replaced only when it is
/// empty, or carries this mark and holds nothing but the files it lists, at the sizes it
/// lists: a directory or file of the user's is never deleted, whatever its name.
pub const MARKER: &str = ".polarad-output";

/// The largest marker read (a real one is a few hundred bytes).
const MARKER_MAX_BYTES: u64 = 1 << 20;

#[derive(Serialize, Deserialize)]
struct Manifest {
    /// "polarad VERSION".
    writer: String,
    /// The command line of the run that wrote the set.
    command: Vec<String>,
    /// Every file of the set and its size in bytes.
    files: BTreeMap<String, u64>,
}

fn read_manifest(path: &Path) -> std::result::Result<Manifest, String> {
    use std::io::Read;
    let mut text = String::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MARKER_MAX_BYTES).read_to_string(&mut text))
        .map_err(|e| format!("cannot be read ({e})"))?;
    serde_json::from_str(&text).map_err(|e| format!("is not a polarad manifest ({e})"))
}

/// The name of `--out`, refusing `.`, `..`, `/` and the like.
fn out_name(out: &Path) -> Result<&str> {
    out.file_name()
        .and_then(|s| s.to_str())
        .filter(|n| *n != "." && *n != "..")
        .ok_or_else(|| {
            Error::input(format!(
                "--out {}: name the output directory itself (e.g. results/run1), not . or ..",
                out.display()
            ))
        })
}

fn parent_of(p: &Path) -> &Path {
    p.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// Where the set of `--out out` is written. A symbolic link is followed: its target
/// directory is replaced (atomically, like any other) and the link is kept; a link to
/// nothing is refused. Otherwise `out` in its canonical parent directory, so that two
/// spellings of one directory share one lock. With `create`, a missing parent is made.
fn resolve(out: &Path, create: bool) -> Result<PathBuf> {
    let name = out_name(out)?;
    if let Ok(md) = std::fs::symlink_metadata(out) {
        if md.file_type().is_symlink() {
            let to = std::fs::read_link(out).unwrap_or_default();
            let target = std::fs::canonicalize(out).map_err(|e| {
                Error::input(format!(
                    "--out {}: a symbolic link to {}, which cannot be followed ({e}); create the directory it points to, or give another --out",
                    out.display(),
                    to.display()
                ))
            })?;
            if target.file_name().is_none() {
                return Err(Error::input(format!(
                    "--out {}: a symbolic link to {}, which is not an output directory of its own",
                    out.display(),
                    target.display()
                )));
            }
            return Ok(target);
        }
    }
    let parent = parent_of(out);
    if create {
        std::fs::create_dir_all(parent)
            .map_err(|e| Error::io(parent, format!("cannot create directory: {e}")))?;
    }
    match std::fs::canonicalize(parent) {
        Ok(p) => Ok(p.join(name)),
        // No parent yet: nothing there to check.
        Err(_) if !create => Ok(out.to_path_buf()),
        Err(e) => Err(Error::io(
            parent,
            format!("cannot resolve the directory: {e}"),
        )),
    }
}

/// Refuses to replace `real` (`--out shown`) unless it is absent, an empty directory, or
/// a directory polarad wrote ([`MARKER`]) that holds only the files the marker lists, at
/// their sizes. Returns the marker's file list of a marked directory.
fn check_replaceable(shown: &Path, real: &Path) -> Result<Option<BTreeMap<String, u64>>> {
    let md = match std::fs::symlink_metadata(real) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(shown, format!("cannot inspect --out: {e}"))),
    };
    if !md.is_dir() {
        return Err(Error::input(format!(
            "--out {}: exists and is not a directory",
            shown.display()
        )));
    }
    let mut entries: Vec<(String, std::fs::Metadata)> = Vec::new();
    for e in std::fs::read_dir(real)
        .map_err(|e| Error::io(shown, format!("cannot list the directory: {e}")))?
    {
        let e = e.map_err(|e| Error::io(shown, format!("cannot list the directory: {e}")))?;
        let m = e
            .metadata()
            .map_err(|err| Error::io(&e.path(), format!("cannot inspect: {err}")))?;
        entries.push((e.file_name().to_string_lossy().into_owned(), m));
    }
    if entries.is_empty() {
        return Ok(None);
    }
    entries.sort_by(|a, b| a.0.cmp(&b.0));
    let advice = "the output set replaces the whole directory, so choose a new or empty one (or move this one aside yourself)";
    let Some((_, mm)) = entries.iter().find(|(n, _)| n == MARKER) else {
        let f = &entries[0].0;
        return Err(Error::input(format!(
            "--out {}: the directory holds '{f}' and no {MARKER}, the mark polarad leaves in the directories it writes (a result written before polarad marked its directories has none), so polarad did not write it; {advice}",
            shown.display()
        )));
    };
    let manifest = if mm.is_file() {
        read_manifest(&real.join(MARKER))
    } else {
        Err("is not a file".to_string())
    }
    .map_err(|why| {
        Error::input(format!(
            "--out {}: its {MARKER} {why}, so the directory is not known to be polarad's; {advice}",
            shown.display()
        ))
    })?;
    for (f, m) in &entries {
        if f == MARKER {
            continue;
        }
        match manifest.files.get(f) {
            None => {
                return Err(Error::input(format!(
                    "--out {}: the directory holds '{f}', which polarad did not write there; {advice}",
                    shown.display()
                )))
            }
            Some(&size) if !m.is_file() || m.len() != size => {
                return Err(Error::input(format!(
                    "--out {}: '{f}' is not the file polarad wrote there ({size} bytes; now {}), so it was changed since; {advice}",
                    shown.display(),
                    if m.is_file() { format!("{} bytes", m.len()) } else { "not a regular file".to_string() }
                )))
            }
            Some(_) => {}
        }
    }
    Ok(Some(manifest.files))
}

/// Refuses an `--out` that polarad may not replace ([`OutputSet::begin`]'s checks, without
/// taking the lock or creating anything): for the commands to call before their work.
pub fn check_out(out: &Path) -> Result<()> {
    let real = resolve(out, false)?;
    check_replaceable(out, &real).map(|_| ())
}

/// Refuses an `--out` that is one of `inputs` (result directories or files a command
/// reads) or holds one: the output set replaces the whole directory, so writing there
/// would destroy what was read (exit 2).
pub fn check_out_not_input(out: &Path, inputs: &[&Path]) -> Result<()> {
    let real = resolve(out, false)?;
    let real = std::fs::canonicalize(&real).unwrap_or(real);
    for i in inputs {
        if let Ok(ci) = std::fs::canonicalize(i) {
            if ci.starts_with(&real) {
                return Err(Error::input(format!(
                    "--out {}: {} the input {}; writing there would replace what is read, so choose another --out",
                    out.display(),
                    if ci == real { "is" } else { "holds" },
                    i.display()
                )));
            }
        }
    }
    Ok(())
}

/// A temporary name of [`write_atomic`](super::write_atomic) or of the plots (`.NAME.tmpPID…`).
fn temp_name(f: &str) -> bool {
    f.starts_with('.') && f.contains(".tmp")
}

/// Removes from `dir` (a set polarad wrote or was writing) the regular files that are
/// polarad's — listed in its marker, or named as [`OUTPUT_FILES`], the marker or a
/// temporary file — then `dir` itself if that leaves it empty. Anything else stays, and
/// so does the directory; returns whether it is gone.
fn remove_set_dir(dir: &Path) -> bool {
    let listed = read_manifest(&dir.join(MARKER))
        .map(|m| m.files)
        .unwrap_or_default();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let f = e.file_name().to_string_lossy().into_owned();
            let ours = OUTPUT_FILES.contains(&f.as_str())
                || f == MARKER
                || temp_name(&f)
                || listed.contains_key(&f);
            if ours && e.file_type().is_ok_and(|t| t.is_file()) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    std::fs::remove_dir(dir).is_ok()
}

/// The files of one run, written as a set: into a private temporary sibling of `--out`
/// (`.NAME.tmpPID`), which [`OutputSet::commit`] marks ([`MARKER`]) and swaps in for the
/// old directory (the old one is renamed aside, the new one renamed in, the old one's
/// files removed), so that `--out` holds either the old complete set or the new one,
/// never a mix. An existing `--out` is replaced only if polarad wrote it (checked again
/// just before the swap); a symbolic link is followed and its target replaced.
///
/// A lock file `.NAME.lock` keeps a second run from writing to the same `--out` at the
/// same time: it fails at once with a message. See [`Lock`] for when a lock counts as left
/// by a dead run (then it is taken over and that run's leftovers removed). On SIGINT,
/// SIGTERM or SIGHUP the temporary directory and the lock are removed before the process
/// dies of the signal; dropping the set (an error) removes them too.
pub struct OutputSet {
    /// `--out` as given (for messages).
    out: PathBuf,
    /// Where the set goes (a symbolic link's target; the canonical parent).
    real: PathBuf,
    tmp: PathBuf,
    lock: Lock,
    committed: bool,
}

fn sibling(real: &Path, what: &str) -> PathBuf {
    let name = real.file_name().and_then(|s| s.to_str()).unwrap_or("out");
    parent_of(real).join(format!(".{name}.{what}"))
}

impl OutputSet {
    /// Takes the lock of `out` and creates the temporary directory; refuses an `out` that
    /// is not a directory, or a directory polarad did not write (see [`MARKER`]).
    pub fn begin(out: &Path) -> Result<OutputSet> {
        let real = resolve(out, true)?;
        check_replaceable(out, &real)?;
        let name = out_name(&real)?.to_string();
        let lock = Lock::acquire(out, &sibling(&real, "lock"))?;
        // Holding the lock: any temporary or old sibling is a killed run's leftover.
        if let Ok(entries) = std::fs::read_dir(parent_of(&real)) {
            let (t, o) = (format!(".{name}.tmp"), format!(".{name}.old"));
            for e in entries.flatten() {
                let f = e.file_name().to_string_lossy().to_string();
                if (f.starts_with(&t) || f.starts_with(&o))
                    && e.file_type().is_ok_and(|t| t.is_dir())
                {
                    remove_set_dir(&e.path());
                }
            }
        }
        let pid = std::process::id();
        let tmp = sibling(&real, &format!("tmp{pid}"));
        if let Err(e) = std::fs::create_dir(&tmp) {
            lock.release();
            return Err(Error::io(&tmp, format!("cannot create directory: {e}")));
        }
        signals::register(&tmp, &lock.path);
        Ok(OutputSet {
            out: out.to_path_buf(),
            real,
            tmp,
            lock,
            committed: false,
        })
    }

    /// The temporary directory the set is written into (for a writer that takes a
    /// directory; its files must be among [`OUTPUT_FILES`]).
    pub fn dir(&self) -> &Path {
        &self.tmp
    }

    /// Where the file `name` (one of [`OUTPUT_FILES`]) is written before the swap.
    pub fn path(&self, name: &str) -> PathBuf {
        self.tmp.join(name)
    }

    /// Writes the file `name` of the set (into the temporary directory).
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<()> {
        let path = self.path(name);
        let res = (|| -> std::io::Result<()> {
            let mut f = std::fs::File::create(&path)?;
            f.write_all(bytes)?;
            f.sync_all()
        })();
        res.map_err(|e| Error::io(&self.out.join(name), format!("cannot write: {e}")))
    }

    /// The marker of the set in the temporary directory: every file written, its size.
    fn write_marker(&self) -> Result<()> {
        let mut files = BTreeMap::new();
        let entries = std::fs::read_dir(&self.tmp)
            .map_err(|e| Error::io(&self.tmp, format!("cannot list the directory: {e}")))?;
        for e in entries.flatten() {
            let f = e.file_name().to_string_lossy().into_owned();
            if let Ok(m) = e.metadata() {
                if m.is_file() && f != MARKER {
                    files.insert(f, m.len());
                }
            }
        }
        let m = Manifest {
            writer: format!("polarad {}", env!("CARGO_PKG_VERSION")),
            command: std::env::args().collect(),
            files,
        };
        let text = serde_json::to_vec_pretty(&m).map_err(|e| Error::failure(e.to_string()))?;
        self.write(MARKER, &text)
    }

    /// Swaps the new set in for the old one. A signal arriving meanwhile is held until
    /// the swap is done (then the process dies of it, with the new set in place). Should
    /// the old directory have gained a file of the user's during the run, nothing is
    /// replaced: the new set is left in `NAME.polarad-PID` beside it, and the error says so.
    pub fn commit(mut self) -> Result<()> {
        self.write_marker()?;
        if !signals::begin_commit() {
            // A signal handler is cleaning up on another thread; the process is ending.
            return Err(Error::Cancelled);
        }
        if let Err(e) = check_replaceable(&self.out, &self.real) {
            let kept = parent_of(&self.real).join(format!(
                "{}.polarad-{}",
                out_name(&self.real).unwrap_or("out"),
                std::process::id()
            ));
            let moved = std::fs::rename(&self.tmp, &kept).is_ok();
            self.committed = moved;
            self.lock.release();
            signals::end_commit();
            return Err(if moved {
                Error::failure(format!(
                    "{e} (it changed during the run); the new results are in {}",
                    kept.display()
                ))
            } else {
                e
            });
        }
        let old = sibling(&self.real, &format!("old{}", std::process::id()));
        let res = (|| -> std::io::Result<()> {
            if std::fs::symlink_metadata(&self.real).is_ok() {
                std::fs::rename(&self.real, &old)?;
            }
            if let Err(e) = std::fs::rename(&self.tmp, &self.real) {
                let _ = std::fs::rename(&old, &self.real);
                return Err(e);
            }
            Ok(())
        })();
        self.committed = res.is_ok();
        if res.is_ok() && old.exists() && !remove_set_dir(&old) {
            eprintln!(
                "warning: the old {} held files polarad did not write (added during the swap); they are kept in {}",
                self.out.display(),
                old.display()
            );
        }
        self.lock.release();
        if res.is_err() {
            remove_set_dir(&self.tmp);
        }
        signals::end_commit();
        res.map_err(|e| {
            Error::io(
                &self.out,
                format!("cannot replace the output directory: {e}"),
            )
        })
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        if !self.committed {
            signals::unregister();
            remove_set_dir(&self.tmp);
            self.lock.release();
        }
    }
}
