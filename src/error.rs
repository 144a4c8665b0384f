//! Errors a person can act on: what went wrong, and where.

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input: a scene file, an argument or a value out of range (exit code 2).
    #[error("{0}")]
    Input(String),
    /// Anything else: I/O, a solver that failed, not enough memory (exit code 1).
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
    /// The process exit code for this error: 2 for bad input, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) => 2,
            Error::Failure(_) => 1,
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

/// "FILE:LINE:COL: MESSAGE" for a byte span of a source file.
pub fn at_span(path: &Path, text: &str, span: std::ops::Range<usize>, msg: &str) -> Error {
    let (line, col) = line_col(text, span.start);
    Error::Input(format!("{}:{line}:{col}: {msg}", path.display()))
}
