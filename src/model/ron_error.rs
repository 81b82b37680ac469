//! One error for a RON file that does not parse, with the file, line and column, shared by every
//! reader of the project's RON files (speaker.ron, session.ron, synth specs).

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A RON file that does not parse: where, and what the parser expected.
#[derive(Debug, thiserror::Error)]
#[error("{path}, line {line}, column {col}: {message}")]
pub struct RonError {
    pub path: PathBuf,
    pub line: usize,
    pub col: usize,
    pub message: String,
}

/// Parses `text`, the contents of `path` (which only names the file in errors).
pub fn from_ron_str<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, RonError> {
    ron::from_str(text).map_err(|e: ron::error::SpannedError| RonError {
        path: path.to_path_buf(),
        line: e.span.start.line,
        col: e.span.start.col,
        message: e.code.to_string(),
    })
}
