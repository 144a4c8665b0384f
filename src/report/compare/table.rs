//! The input tables of `polarad compare`: a polarad detectors.csv or a plain CSV.

use crate::error::{Error, Result};
use crate::optics::frames::FrameConvention;
use std::path::Path;

/// One row of an input table.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// 1-based data row number in its file.
    pub row: usize,
    /// The `name` column (a detector set), or empty.
    pub label: String,
    pub pos: [f64; 3],
    pub normal: Option<[f64; 3]>,
    pub s: [f64; 4],
    /// Standard errors (0 when absent).
    pub se: [f64; 4],
    /// Deterministic error bounds (0 when absent).
    pub err: [f64; 4],
    /// The one direction in which the light this row measures travels (columns
    /// `dx,dy,dz`, towards the detector), when there is one: what a change between
    /// meridian and fixed-axis frames needs (eq. 49).
    pub direction: Option<[f64; 3]>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// The file read.
    pub source: String,
    pub rows: Vec<Row>,
    pub has_se: bool,
    pub has_err: bool,
    /// The frame the table declares in a `frame` column (polarad's detectors.csv of a
    /// `--frame axis:X,Y,Z` run, or a CSV that says so), the same on every row; None
    /// when there is no such column (then meridian for a reference).
    pub frame: Option<FrameConvention>,
}

/// Reads a CSV, or `DIR/detectors.csv` when `path` is a directory. Header names are
/// matched case-insensitively; lines starting with `#` are comments.
pub fn read_table(path: &Path) -> Result<Table> {
    let file = if path.is_dir() {
        path.join("detectors.csv")
    } else {
        path.to_path_buf()
    };
    let text = crate::error::read_text_within(&file, crate::scene::limits::MAX_TABLE_BYTES)
        .map_err(|e| Error::io(&file, format!("{e} (MAX_TABLE_BYTES)")))?;
    read_table_str(&text, &file.display().to_string())
}

/// [`read_table`] on text; `source` names it in errors.
pub fn read_table_str(text: &str, source: &str) -> Result<Table> {
    let mut rd = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let headers: Vec<String> = rd
        .headers()
        .map_err(|e| Error::input(format!("{source}: {e}")))?
        .iter()
        .map(|h| h.to_ascii_lowercase())
        .collect();
    // A column given twice would be read from its first place without a word.
    for (i, h) in headers.iter().enumerate() {
        if let Some(j) = headers[..i].iter().position(|g| g == h) {
            return Err(Error::input(format!(
                "{source}: column '{h}' appears twice (columns {} and {}); give each once",
                j + 1,
                i + 1
            )));
        }
    }
    let col = |name: &str| headers.iter().position(|h| h == name);
    let need = |name: &str| {
        col(name).ok_or_else(|| {
            Error::input(format!(
                "{source}: no column '{name}' (need x,y,z,I,Q,U,V; optional I_se…V_se, I_err…V_err, nx,ny,nz)"
            ))
        })
    };
    let pos = [need("x")?, need("y")?, need("z")?];
    let s = [need("i")?, need("q")?, need("u")?, need("v")?];
    let group = |suffix: &str| -> Result<Option<[usize; 4]>> {
        let c: Vec<Option<usize>> = ["i", "q", "u", "v"]
            .iter()
            .map(|k| col(&format!("{k}_{suffix}")))
            .collect();
        match c.iter().filter(|x| x.is_some()).count() {
            0 => Ok(None),
            4 => Ok(Some([
                c[0].unwrap(),
                c[1].unwrap(),
                c[2].unwrap(),
                c[3].unwrap(),
            ])),
            _ => Err(Error::input(format!(
                "{source}: give all four of I_{suffix},Q_{suffix},U_{suffix},V_{suffix} or none"
            ))),
        }
    };
    let se = group("se")?;
    let err = group("err")?;
    let normal = match (col("nx"), col("ny"), col("nz")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        (None, None, None) => None,
        _ => {
            return Err(Error::input(format!(
                "{source}: give all of nx,ny,nz or none"
            )))
        }
    };
    let direction = match (col("dx"), col("dy"), col("dz")) {
        (Some(a), Some(b), Some(c)) => Some([a, b, c]),
        (None, None, None) => None,
        _ => {
            return Err(Error::input(format!(
                "{source}: give all of dx,dy,dz or none"
            )))
        }
    };
    let frame_col = col("frame");
    let mut frame: Option<(FrameConvention, String)> = None;
    let label = col("name");
    let mut rows = Vec::new();
    for (k, rec) in rd.records().enumerate() {
        let rec = rec.map_err(|e| Error::input(format!("{source}: {e}")))?;
        let num = |c: usize| -> Result<f64> {
            let f = rec.get(c).unwrap_or("");
            f.parse::<f64>().map_err(|_| {
                Error::input(format!(
                    "{source}: data row {}: column '{}' is not a number: '{f}'",
                    k + 1,
                    headers[c]
                ))
            })
        };
        // Every value finite; standard errors and error columns also non-negative: an
        // infinite or NaN σ would make every z 0 (or NaN) and the comparison pass.
        let value = |c: usize, spread: bool| -> Result<f64> {
            let v = num(c)?;
            if !v.is_finite() || (spread && v < 0.0) {
                return Err(Error::input(format!(
                    "{source}: data row {}: column '{}' is {v}: {}",
                    k + 1,
                    headers[c],
                    if spread {
                        "a standard error or error column must be finite and non-negative"
                    } else {
                        "values must be finite"
                    }
                )));
            }
            Ok(v)
        };
        let four_of = |c: Option<[usize; 4]>, spread: bool| -> Result<[f64; 4]> {
            match c {
                None => Ok([0.0; 4]),
                Some(c) => Ok([
                    value(c[0], spread)?,
                    value(c[1], spread)?,
                    value(c[2], spread)?,
                    value(c[3], spread)?,
                ]),
            }
        };
        let vector = |c: Option<[usize; 3]>, what: &str| -> Result<Option<[f64; 3]>> {
            let Some(c) = c else { return Ok(None) };
            let v = [
                value(c[0], false)?,
                value(c[1], false)?,
                value(c[2], false)?,
            ];
            if v == [0.0; 3] {
                return Err(Error::input(format!(
                    "{source}: data row {}: the {what} ({}, {}, {}) is zero",
                    k + 1,
                    headers[c[0]],
                    headers[c[1]],
                    headers[c[2]]
                )));
            }
            Ok(Some(v))
        };
        if let Some(fc) = frame_col {
            let text = rec.get(fc).unwrap_or("").to_string();
            match &frame {
                Some((_, first)) if *first != text => {
                    return Err(Error::input(format!(
                        "{source}: data row {}: frame '{text}' differs from the first row's '{first}'; a table has one frame",
                        k + 1
                    )))
                }
                Some(_) => {}
                None => {
                    let f = FrameConvention::parse(&text).map_err(|e| {
                        Error::input(format!("{source}: data row {}: column 'frame': {e}", k + 1))
                    })?;
                    frame = Some((f, text));
                }
            }
        }
        rows.push(Row {
            row: k + 1,
            label: label.and_then(|c| rec.get(c)).unwrap_or("").to_string(),
            pos: [
                value(pos[0], false)?,
                value(pos[1], false)?,
                value(pos[2], false)?,
            ],
            normal: vector(normal, "normal")?,
            s: four_of(Some(s), false)?,
            se: four_of(se, true)?,
            err: four_of(err, true)?,
            direction: vector(direction, "direction")?,
        });
    }
    if rows.is_empty() {
        return Err(Error::input(format!("{source}: no data rows")));
    }
    Ok(Table {
        source: source.to_string(),
        rows,
        has_se: se.is_some(),
        has_err: err.is_some(),
        frame: frame.map(|(f, _)| f),
    })
}
