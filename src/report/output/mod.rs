//! Result files: detectors.csv, patches.csv, summary.json. Each is written to a
//! temporary file in the same directory and renamed, so it is whole or absent. The files
//! of one run are written as a set ([`OutputSet`], set.rs) under a lock (lock.rs), and
//! removed by a signal that ends the run (signals.rs).

mod lock;
mod set;
mod signals;

pub use set::{check_out, check_out_not_input, OutputSet, MARKER, OUTPUT_FILES};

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
    let columns = ["I_se", "Q_se", "U_se", "V_se"];
    detector_rows(
        scene,
        e,
        se.map(|se| (se, columns, "detectors.csv: the standard error")),
    )
}

/// detectors.csv of a deterministic solve (dense, docs/model.md eq. 73; hierarchical,
/// eq. 68): the columns of [`detectors_csv`] and the error estimates I_err, Q_err, U_err,
/// V_err (then `frame` for a fixed-axis frame).
pub fn detectors_csv_with_err(scene: &Scene, e: &[Stokes], err: &[Stokes]) -> Result<Vec<u8>> {
    let columns = ["I_err", "Q_err", "U_err", "V_err"];
    detector_rows(
        scene,
        e,
        Some((err, columns, "detectors.csv: the error estimate")),
    )
}

/// The rows of detectors.csv: index, set, position, I, Q, U, V, then the four columns of
/// `extra` (standard errors or error estimates, with what to call them if one is not
/// finite), then `frame` for a fixed-axis frame.
fn detector_rows(
    scene: &Scene,
    e: &[Stokes],
    extra: Option<(&[Stokes], [&'static str; 4], &str)>,
) -> Result<Vec<u8>> {
    scene.check_finite(e, "detector", "detectors.csv: the irradiance")?;
    if let Some((x, _, what)) = extra {
        scene.check_finite(x, "detector", what)?;
    }
    let mut header: Vec<&str> = DETECTOR_COLUMNS.to_vec();
    if let Some((_, columns, _)) = extra {
        header.extend(columns);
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
        if let Some((x, _, _)) = extra {
            r.extend(x[i].iter().map(|v| num(*v)));
        }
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
