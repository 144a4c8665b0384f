//! Result files: detectors.csv, patches.csv, summary.json. Each is written to a
//! temporary file in the same directory and renamed, so it is whole or absent.

use crate::error::{Error, Result};
use crate::optics::stokes::{degree_of_polarization, Stokes};
use crate::scene::Scene;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically (temporary file + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::io(dir, format!("cannot create directory: {e}")))?;
    let tmp: PathBuf = dir.join(format!(
        ".{}.tmp{}",
        path.file_name().and_then(|s| s.to_str()).unwrap_or("out"),
        std::process::id()
    ));
    let res = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, format!("cannot write: {e}")));
    }
    Ok(())
}

pub fn csv_bytes(header: &[&str], rows: impl Iterator<Item = Vec<String>>) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header)
        .map_err(|e| Error::failure(e.to_string()))?;
    for r in rows {
        w.write_record(&r)
            .map_err(|e| Error::failure(e.to_string()))?;
    }
    w.into_inner().map_err(|e| Error::failure(e.to_string()))
}

/// Shortest round-trip representation of an f64.
pub fn num(x: f64) -> String {
    // Display prints the shortest string that parses back to the same f64.
    format!("{x}")
}

pub const DETECTOR_COLUMNS: [&str; 9] = ["detector", "name", "x", "y", "z", "I", "Q", "U", "V"];

/// The last column of detectors.csv when the detectors measure in a fixed-axis frame
/// (`--frame axis:X,Y,Z`): the convention on every row. Meridian results (the default)
/// have no such column, so their files are as before.
pub const FRAME_COLUMN: &str = "frame";

/// The frame column's value for `scene`, or None for meridian frames.
fn frame_value(scene: &Scene) -> Option<String> {
    match scene.detector_frame() {
        crate::optics::frames::FrameConvention::Meridian => None,
        f => Some(f.name()),
    }
}

/// detectors.csv: one row per detector point, in file order; with standard errors when
/// `se` is given (columns I_se, Q_se, U_se, V_se), and a last column `frame` when the
/// detectors measure against a fixed axis ([`FRAME_COLUMN`]). An error (exit 1) instead of
/// a file holding NaN or infinity.
pub fn detectors_csv(scene: &Scene, e: &[Stokes], se: Option<&[Stokes]>) -> Result<Vec<u8>> {
    scene.check_finite(e, "detector", "detectors.csv: the irradiance")?;
    if let Some(se) = se {
        scene.check_finite(se, "detector", "detectors.csv: the standard error")?;
    }
    let mut header: Vec<&str> = DETECTOR_COLUMNS.to_vec();
    if se.is_some() {
        header.extend(["I_se", "Q_se", "U_se", "V_se"]);
    }
    let frame = frame_value(scene);
    if frame.is_some() {
        header.push(FRAME_COLUMN);
    }
    let rows = scene.detectors.iter().enumerate().map(|(i, d)| {
        let mut r = vec![
            i.to_string(),
            scene.detector_sets[d.set].name.clone(),
            num(d.position.x),
            num(d.position.y),
            num(d.position.z),
        ];
        r.extend(e[i].iter().map(|x| num(*x)));
        if let Some(se) = se {
            r.extend(se[i].iter().map(|x| num(*x)));
        }
        r.extend(frame.clone());
        r
    });
    csv_bytes(&header, rows)
}

/// detectors.csv of a deterministic solve (dense, docs/model.md eq. 73; hierarchical,
/// eq. 68): the columns of [`detectors_csv`] and the error estimates I_err, Q_err, U_err,
/// V_err (then `frame` for a fixed-axis frame).
pub fn detectors_csv_with_err(scene: &Scene, e: &[Stokes], err: &[Stokes]) -> Result<Vec<u8>> {
    scene.check_finite(e, "detector", "detectors.csv: the irradiance")?;
    scene.check_finite(err, "detector", "detectors.csv: the error estimate")?;
    let mut header: Vec<&str> = DETECTOR_COLUMNS.to_vec();
    header.extend(["I_err", "Q_err", "U_err", "V_err"]);
    let frame = frame_value(scene);
    if frame.is_some() {
        header.push(FRAME_COLUMN);
    }
    let rows = scene.detectors.iter().enumerate().map(|(i, d)| {
        let mut r = vec![
            i.to_string(),
            scene.detector_sets[d.set].name.clone(),
            num(d.position.x),
            num(d.position.y),
            num(d.position.z),
        ];
        r.extend(e[i].iter().map(|x| num(*x)));
        r.extend(err[i].iter().map(|x| num(*x)));
        r.extend(frame.clone());
        r
    });
    csv_bytes(&header, rows)
}

/// patches.csv: geometry and Stokes radiosity of every patch (an error, exit 1, instead
/// of a file holding NaN or infinity).
pub fn patches_csv(scene: &Scene, b: &[Stokes]) -> Result<Vec<u8>> {
    scene.check_finite(b, "patch", "patches.csv: the radiosity")?;
    let header = [
        "patch", "surface", "part", "cx", "cy", "cz", "nx", "ny", "nz", "area", "B_I", "B_Q",
        "B_U", "B_V", "dop",
    ];
    let rows = scene.patches.iter().enumerate().map(|(i, p)| {
        let mut r = vec![
            i.to_string(),
            scene.surfaces[p.surface].name.clone(),
            scene.parts[p.part].name.clone(),
            num(p.centroid.x),
            num(p.centroid.y),
            num(p.centroid.z),
            num(p.normal.x),
            num(p.normal.y),
            num(p.normal.z),
            num(p.area),
        ];
        r.extend(b[i].iter().map(|x| num(*x)));
        r.push(num(degree_of_polarization(&b[i])));
        r
    });
    csv_bytes(&header, rows)
}

/// Peak resident memory of this process (VmHWM), in bytes.
pub fn peak_memory_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A small fixed-width table of the detectors' Stokes irradiance.
pub fn detector_table(
    scene: &Scene,
    e: &[Stokes],
    se: Option<&[Stokes]>,
    max_rows: usize,
) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>5} {:<12} {:>7} {:>7} {:>7} {:>12} {:>12} {:>12} {:>12}{}",
        "det",
        "set",
        "x",
        "y",
        "z",
        "I",
        "Q",
        "U",
        "V",
        if se.is_some() { "         I_se" } else { "" }
    );
    for (i, d) in scene.detectors.iter().enumerate().take(max_rows) {
        let _ = write!(
            s,
            "{:>5} {:<12} {:>7.3} {:>7.3} {:>7.3} {:>12.6e} {:>12.4e} {:>12.4e} {:>12.4e}",
            i,
            scene.detector_sets[d.set].name,
            d.position.x,
            d.position.y,
            d.position.z,
            e[i][0],
            e[i][1],
            e[i][2],
            e[i][3]
        );
        if let Some(se) = se {
            let _ = write!(s, " {:>12.4e}", se[i][0]);
        }
        s.push('\n');
    }
    if scene.detectors.len() > max_rows {
        let _ = writeln!(
            s,
            "  … {} more rows in detectors.csv",
            scene.detectors.len() - max_rows
        );
    }
    s
}

// ---------------------------------------------------------------------------------------
// Output sets
// ---------------------------------------------------------------------------------------

/// The files polarad's commands write into an `--out` directory. A directory that holds
/// anything else is not replaced (see [`OutputSet::begin`]).
pub const OUTPUT_FILES: [&str; 17] = [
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
    "A.mtx",
    "b.mtx",
    "x.mtx",
    "system.json",
    "push.mtx",
    "links.mtx",
    "pull.mtx",
];

/// The files of one run, written as a set: into a private temporary sibling of `--out`
/// (`.NAME.tmpPID`), which [`OutputSet::commit`] swaps in for the old directory (the old
/// one is renamed aside, the new one renamed in, the old one removed), so that `--out`
/// holds either the old complete set or the new one, never a mix.
///
/// A lock file `.NAME.lock` (created with O_EXCL, holding the pid) keeps a second run from
/// writing to the same `--out` at the same time: it fails at once with a message. A lock
/// left by a killed run (its pid no longer alive) is taken over, and its leftovers removed.
/// On SIGINT or SIGTERM the temporary directory and the lock are removed before the
/// process dies of the signal; dropping the set (an error) removes them too.
pub struct OutputSet {
    out: PathBuf,
    tmp: PathBuf,
    lock: PathBuf,
    committed: bool,
}

fn sibling(out: &Path, what: &str) -> PathBuf {
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = out.file_name().and_then(|s| s.to_str()).unwrap_or("out");
    parent.join(format!(".{name}.{what}"))
}

fn pid_alive(pid: i32) -> bool {
    // kill(pid, 0): 0 or EPERM means the process exists.
    pid > 0
        && (unsafe { libc::kill(pid, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
}

impl OutputSet {
    /// Takes the lock of `out` and creates the temporary directory; refuses an `out` that
    /// is not a directory, or a directory holding files other than [`OUTPUT_FILES`] (they
    /// would be lost in the swap).
    pub fn begin(out: &Path) -> Result<OutputSet> {
        let name = out
            .file_name()
            .and_then(|s| s.to_str())
            .filter(|n| *n != "." && *n != "..")
            .ok_or_else(|| {
                Error::input(format!(
                    "--out {}: name the output directory itself (e.g. results/run1), not . or ..",
                    out.display()
                ))
            })?;
        if out.exists() {
            if !out.is_dir() {
                return Err(Error::input(format!(
                    "--out {}: exists and is not a directory",
                    out.display()
                )));
            }
            let entries = std::fs::read_dir(out)
                .map_err(|e| Error::io(out, format!("cannot list the directory: {e}")))?;
            for e in entries.flatten() {
                let f = e.file_name();
                let f = f.to_string_lossy();
                if !OUTPUT_FILES.contains(&f.as_ref()) || !e.path().is_file() {
                    return Err(Error::input(format!(
                        "--out {}: the directory holds '{f}', which polarad did not write; the output set replaces the whole directory, so choose a new or empty one",
                        out.display()
                    )));
                }
            }
        }
        let parent = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf();
        std::fs::create_dir_all(&parent)
            .map_err(|e| Error::io(&parent, format!("cannot create directory: {e}")))?;
        let lock = sibling(out, "lock");
        let pid = std::process::id();
        let mut stale = false;
        loop {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&lock)
            {
                Ok(mut f) => {
                    let _ = writeln!(f, "{pid}");
                    break;
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && !stale => {
                    let owner: Option<i32> = std::fs::read_to_string(&lock)
                        .ok()
                        .and_then(|s| s.trim().parse().ok());
                    match owner {
                        Some(p) if pid_alive(p) => {
                            return Err(Error::failure(format!(
                                "--out {}: another polarad run (pid {p}) is writing there (lock {}); wait for it or choose another --out",
                                out.display(),
                                lock.display()
                            )))
                        }
                        // Left by a run that died (or is being written this instant:
                        // then the retry fails and says so).
                        _ => {
                            stale = true;
                            let _ = std::fs::remove_file(&lock);
                        }
                    }
                }
                Err(e) => {
                    return Err(Error::io(
                        &lock,
                        format!("cannot take the lock of --out {}: {e}", out.display()),
                    ))
                }
            }
        }
        // Holding the lock: any temporary or old sibling is a killed run's leftover.
        if let Ok(entries) = std::fs::read_dir(&parent) {
            let (t, o) = (format!(".{name}.tmp"), format!(".{name}.old"));
            for e in entries.flatten() {
                let f = e.file_name().to_string_lossy().to_string();
                if f.starts_with(&t) || f.starts_with(&o) {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let tmp = sibling(out, &format!("tmp{pid}"));
        if let Err(e) = std::fs::create_dir(&tmp) {
            let _ = std::fs::remove_file(&lock);
            return Err(Error::io(&tmp, format!("cannot create directory: {e}")));
        }
        signals::register(&tmp, &lock);
        Ok(OutputSet {
            out: out.to_path_buf(),
            tmp,
            lock,
            committed: false,
        })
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

    /// Swaps the new set in for the old one. A signal arriving meanwhile is held until
    /// the swap is done (then the process dies of it, with the new set in place).
    pub fn commit(mut self) -> Result<()> {
        if !signals::begin_commit() {
            // A signal handler is cleaning up on another thread; the process is ending.
            return Err(Error::Cancelled);
        }
        let old = sibling(&self.out, &format!("old{}", std::process::id()));
        let res = (|| -> std::io::Result<()> {
            if self.out.exists() {
                std::fs::rename(&self.out, &old)?;
            }
            if let Err(e) = std::fs::rename(&self.tmp, &self.out) {
                let _ = std::fs::rename(&old, &self.out);
                return Err(e);
            }
            if old.exists() {
                std::fs::remove_dir_all(&old)?;
            }
            Ok(())
        })();
        self.committed = res.is_ok();
        let _ = std::fs::remove_file(&self.lock);
        if res.is_err() {
            let _ = std::fs::remove_dir_all(&self.tmp);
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
            let _ = std::fs::remove_dir_all(&self.tmp);
            let _ = std::fs::remove_file(&self.lock);
        }
    }
}

/// SIGINT/SIGTERM cleanup of the one output set a process writes at a time: the handler
/// unlinks the files the set may hold (by name, async-signal-safe calls only), the
/// temporary directory and the lock, then dies of the signal with the default action.
mod signals {
    use super::OUTPUT_FILES;
    use std::ffi::CString;
    use std::path::Path;
    use std::sync::atomic::{AtomicI32, AtomicPtr, AtomicU8, Ordering};

    /// What the handler removes: files first, then the directory, then the lock.
    struct Paths {
        files: Vec<CString>,
        dir: CString,
        lock: CString,
    }

    static PATHS: AtomicPtr<Paths> = AtomicPtr::new(std::ptr::null_mut());
    /// 0: idle, 1: committing (signals wait), 2: the handler is cleaning up.
    static STATE: AtomicU8 = AtomicU8::new(0);
    static PENDING: AtomicI32 = AtomicI32::new(0);

    fn c(p: &Path) -> CString {
        use std::os::unix::ffi::OsStrExt;
        CString::new(p.as_os_str().as_bytes()).unwrap_or_default()
    }

    pub(super) fn register(tmp: &Path, lock: &Path) {
        let pid = std::process::id();
        let mut files = Vec::new();
        for f in OUTPUT_FILES {
            files.push(c(&tmp.join(f)));
            // write_atomic's and the plots' temporary names.
            files.push(c(&tmp.join(format!(".{f}.tmp{pid}"))));
            if let Some((stem, ext)) = f.rsplit_once('.') {
                files.push(c(&tmp.join(format!(".{stem}.tmp{pid}.{ext}"))));
            }
        }
        let paths = Box::new(Paths {
            files,
            dir: c(tmp),
            lock: c(lock),
        });
        // Leaked on purpose: the handler may read it at any time.
        let old = PATHS.swap(Box::into_raw(paths), Ordering::SeqCst);
        let _ = old; // a previous set's paths stay leaked (a few hundred bytes).
        install();
    }

    pub(super) fn unregister() {
        PATHS.store(std::ptr::null_mut(), Ordering::SeqCst);
    }

    fn install() {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| unsafe {
            let h = handler as extern "C" fn(libc::c_int) as libc::sighandler_t;
            libc::signal(libc::SIGINT, h);
            libc::signal(libc::SIGTERM, h);
        });
    }

    extern "C" fn handler(sig: libc::c_int) {
        match STATE.compare_exchange(0, 2, Ordering::SeqCst, Ordering::SeqCst) {
            Ok(_) => {
                let p = PATHS.swap(std::ptr::null_mut(), Ordering::SeqCst);
                if !p.is_null() {
                    // SAFETY: leaked, never freed; only unlink/rmdir (async-signal-safe).
                    let p = unsafe { &*p };
                    for f in &p.files {
                        unsafe { libc::unlink(f.as_ptr()) };
                    }
                    unsafe {
                        libc::rmdir(p.dir.as_ptr());
                        libc::unlink(p.lock.as_ptr());
                    }
                }
                die(sig);
            }
            // Committing: die once the swap is done.
            Err(1) => PENDING.store(sig, Ordering::SeqCst),
            // Another thread's handler is already cleaning up.
            Err(_) => {}
        }
    }

    fn die(sig: libc::c_int) {
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
            libc::raise(sig);
        }
    }

    /// Whether the commit may go on (false: a handler is cleaning up).
    pub(super) fn begin_commit() -> bool {
        STATE
            .compare_exchange(0, 1, Ordering::SeqCst, Ordering::SeqCst)
            .is_ok()
    }

    pub(super) fn end_commit() {
        unregister();
        STATE.store(0, Ordering::SeqCst);
        let sig = PENDING.swap(0, Ordering::SeqCst);
        if sig != 0 {
            die(sig);
        }
    }
}
