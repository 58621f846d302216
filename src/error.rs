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

/// Reads a whole file, naming it on failure; a file whose name ends in `.gz` is decompressed.
pub fn read_file(path: &Path) -> Result<Vec<u8>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if path.extension().is_none_or(|e| e != "gz") {
        return Ok(bytes);
    }
    let mut out = Vec::with_capacity(bytes.len() * 5);
    std::io::Read::read_to_end(&mut flate2::read::MultiGzDecoder::new(bytes.as_slice()), &mut out)
        .map_err(|e| Error::format(path, "gzip stream", format!("cannot be decompressed: {e}")))?;
    Ok(out)
}

/// Reads a JSON file into `T`, naming the file, field, line and column of any error.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    crate::plain_json::decode(&read_file(path)?).map_err(|f| {
        let position = format!("line {} column {}", f.error.line(), f.error.column());
        let at = if f.field == "." { position } else { format!("field `{}`, {position}", f.field) };
        Error::format(path, at, f.words())
    })
}

/// Creates a file for buffered writing, naming it on failure.
pub fn create_file(path: &Path) -> Result<std::io::BufWriter<std::fs::File>> {
    std::fs::File::create(path).map(std::io::BufWriter::new).map_err(|e| Error::io(path, e))
}

/// Writes `bytes` to `path` through a temporary file beside it, synced and renamed into place
/// when complete: a kill at any moment leaves the old file or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut file = AtomicFile::create(path)?;
    std::io::Write::write_all(&mut file, bytes).map_err(|e| Error::io(path, e))?;
    file.commit()
}

/// A file written through a temporary one beside it (`NAME.partial`), which [`AtomicFile::commit`]
/// syncs and renames into place; dropped uncommitted, the temporary file is removed and the old
/// file, if any, stays.
pub struct AtomicFile {
    out: Option<std::io::BufWriter<std::fs::File>>,
    tmp: PathBuf,
    path: PathBuf,
}

impl AtomicFile {
    pub fn create(path: &Path) -> Result<AtomicFile> {
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".partial");
        let tmp = PathBuf::from(tmp);
        let out = std::fs::File::create(&tmp).map(std::io::BufWriter::new).map_err(|e| Error::io(&tmp, e))?;
        Ok(AtomicFile { out: Some(out), tmp, path: path.to_path_buf() })
    }

    pub fn commit(mut self) -> Result<()> {
        let out = self.out.take().expect("an atomic file is committed once");
        let file = out.into_inner().map_err(|e| Error::io(&self.tmp, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(&self.tmp, e))?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))
    }
}

impl std::io::Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.out.as_mut().expect("not yet committed").write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.as_mut().expect("not yet committed").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
