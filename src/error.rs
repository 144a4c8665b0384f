//! Errors a person can act on: what went wrong, and where.
//!
//! [`Error`] is an enum a caller can match: a parse error carries its file, line and
//! column; a memory refusal carries the bytes needed and allowed; a solver that did not
//! converge carries its iterations and residual. Its `Display` is the message the command
//! line prints after "error: ".

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scene file (or a value given to it) is malformed or out of range, at a known
    /// place of the file (exit code 2).
    #[error("{}:{line}:{col}: {message}", file.display())]
    Parse {
        file: PathBuf,
        line: usize,
        col: usize,
        message: String,
    },
    /// Bad input without a line to point at: an argument, a value given by `--set`, a
    /// combination of options (exit code 2).
    #[error("{0}")]
    Input(String),
    /// The run would need more memory than allowed (exit code 1).
    #[error("{message}")]
    Memory {
        needed: u64,
        available: u64,
        message: String,
    },
    /// An iterative solver stopped above its tolerance (exit code 1).
    #[error("{message}")]
    NoConvergence {
        solver: &'static str,
        iterations: usize,
        residual: f64,
        message: String,
    },
    /// Reading or writing a file failed (exit code 1).
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
    /// The caller asked the run to stop (Ctrl-C); exit code 130.
    #[error("interrupted")]
    Cancelled,
    /// Anything else (exit code 1).
    #[error("{0}")]
    Failure(String),
}

impl Error {
    pub fn input(msg: impl Into<String>) -> Self {
        Error::Input(msg.into())
    }
    pub fn failure(msg: impl Into<String>) -> Self {
        Error::Failure(msg.into())
    }
    pub fn io(path: &Path, msg: impl std::fmt::Display) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            message: msg.to_string(),
        }
    }
    /// Whether the error is the user's input (a scene or an argument), not a failure.
    pub fn is_input(&self) -> bool {
        matches!(self, Error::Parse { .. } | Error::Input(_))
    }
    /// The process exit code for this error: 2 for bad input, 130 when interrupted, 1
    /// otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Parse { .. } | Error::Input(_) => 2,
            Error::Cancelled => 130,
            _ => 1,
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// 1-based (line, column) of byte offset `pos` in `text`.
pub fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let pos = pos.min(text.len());
    let before = &text[..pos];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// The [`Error::Parse`] at a byte span of a source file.
pub fn at_span(path: &Path, text: &str, span: std::ops::Range<usize>, msg: &str) -> Error {
    let (line, col) = line_col(text, span.start);
    parse_at(path, line, col, msg)
}

/// The [`Error::Parse`] at a 1-based line and column of `path`.
pub fn parse_at(path: &Path, line: usize, col: usize, msg: &str) -> Error {
    Error::Parse {
        file: path.to_path_buf(),
        line,
        col,
        message: msg.to_string(),
    }
}

/// The text of a user's file, read no further than `limit` bytes: a regular file only
/// (not a device, a FIFO or a directory: `/dev/zero` would be read without end), its size
/// checked from its metadata first. The error is the reason, for the caller to place.
pub fn read_text_within(path: &Path, limit: u64) -> std::result::Result<String, String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("is not a regular file; only regular files are read".to_string());
    }
    if meta.len() > limit {
        return Err(format!(
            "is {} bytes, more than the limit of {limit} bytes",
            meta.len()
        ));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::fs::File::open(path)
        .and_then(|f| f.take(limit + 1).read_to_end(&mut bytes))
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > limit {
        return Err(format!(
            "grew past the limit of {limit} bytes while it was read"
        ));
    }
    String::from_utf8(bytes).map_err(|e| format!("is not UTF-8 text: {e}"))
}
