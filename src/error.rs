//! The crate's one error type. Every variant names where the problem is (a file, a token or line,
//! a field) so that a user can fix their input; nothing here panics on bad data.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    /// A file whose content is wrong: `at` says where (a token, a line, a record), `message` what.
    #[error("{}: {at}: {message}", file.display())]
    Format { file: PathBuf, at: String, message: String },
    /// A bad argument or configuration value.
    #[error("{0}")]
    Invalid(String),
    /// A failure inside the model's tensor library (a shape or a weight that does not fit).
    #[error("model: {0}")]
    Model(#[from] candle_core::Error),
}

pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// The process exit status for this error's class (the README's table): 2 a bad argument or
    /// configuration (as clap's usage errors), 3 bad data, 4 input or output, 5 inside the model.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Invalid(_) => 2,
            Error::Format { .. } => 3,
            Error::Io { .. } => 4,
            Error::Model(_) => 5,
        }
    }

    pub fn io(path: &Path, source: std::io::Error) -> Error {
        Error::Io { path: path.to_path_buf(), source }
    }

    pub fn format(file: &Path, at: impl Into<String>, message: impl Into<String>) -> Error {
        Error::Format { file: file.to_path_buf(), at: at.into(), message: message.into() }
    }
}

/// Reads a whole file, naming it on failure.
pub fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Reads a JSON file into `T`, naming the file, line and column of any error.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = read_file(path)?;
    serde_json::from_slice(&bytes)
        .map_err(|e| Error::format(path, format!("line {} column {}", e.line(), e.column()), e.to_string()))
}

/// Creates a file for buffered writing, naming it on failure.
pub fn create_file(path: &Path) -> Result<std::io::BufWriter<std::fs::File>> {
    std::fs::File::create(path).map(std::io::BufWriter::new).map_err(|e| Error::io(path, e))
}

/// Writes `bytes` to `path` through a temporary file beside it, renamed into place when complete:
/// a kill at any moment leaves the old file or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = std::path::PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}
