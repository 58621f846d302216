//! Comma-separated tables with a header row, as levelXdata ships them (no quoting): columns are
//! found by name, and every error names the file, the line and the column.

use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::str::FromStr;

pub struct Csv {
    file: PathBuf,
    header: Vec<String>,
    text: String,
}

/// One data row: its line number (1-based, the header is line 1) and its fields.
pub struct Row<'a> {
    csv: &'a Csv,
    pub line: usize,
    fields: Vec<&'a str>,
}

impl Csv {
    pub fn read(file: &Path) -> Result<Csv> {
        let text = std::fs::read_to_string(file).map_err(|e| Error::io(file, e))?;
        let first = text.lines().next().ok_or_else(|| Error::format(file, "line 1", "empty file: no header row"))?;
        let header = first.trim_start_matches('\u{feff}').split(',').map(|c| c.trim().to_string()).collect();
        Ok(Csv { file: file.to_path_buf(), header, text })
    }

    pub fn file(&self) -> &Path {
        &self.file
    }

    /// The index of column `name`, or an error naming it.
    pub fn column(&self, name: &str) -> Result<usize> {
        self.header
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| Error::format(&self.file, "line 1", format!("missing column `{name}`")))
    }

    /// The data rows, skipping blank lines; a row with another number of fields than the header
    /// is an error.
    pub fn rows(&self) -> impl Iterator<Item = Result<Row<'_>>> {
        self.text.lines().enumerate().skip(1).filter(|(_, l)| !l.trim().is_empty()).map(move |(i, l)| {
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            if fields.len() != self.header.len() {
                return Err(Error::format(
                    &self.file,
                    format!("line {}", i + 1),
                    format!("{} fields where the header has {}", fields.len(), self.header.len()),
                ));
            }
            Ok(Row { csv: self, line: i + 1, fields })
        })
    }
}

impl Row<'_> {
    pub fn text(&self, column: usize) -> &str {
        self.fields[column]
    }

    /// Field `column` parsed as `T`; a number must be finite.
    pub fn get<T: FromStr + Into<f64> + Copy>(&self, column: usize) -> Result<T> {
        let raw = self.fields[column];
        match raw.parse::<T>() {
            Ok(v) if v.into().is_finite() => Ok(v),
            _ => Err(self.err(format!("column `{}`: `{raw}` is not a finite number", self.csv.header[column]))),
        }
    }

    pub fn err(&self, message: impl Into<String>) -> Error {
        Error::format(&self.csv.file, format!("line {}", self.line), message)
    }
}
