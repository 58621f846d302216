//! Comma-separated tables with a header row, as levelXdata ships them, read with the `csv` crate:
//! streamed record by record (a tracks file runs to hundreds of megabytes), quoted fields
//! understood, columns found by name, and every error naming the file, the line and the column.

use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::str::FromStr;

pub struct Csv {
    file: PathBuf,
    header: Vec<String>,
    reader: csv::Reader<std::fs::File>,
}

/// One data row: where it starts in the file and its fields.
pub struct Row<'a> {
    file: &'a Path,
    header: &'a [String],
    byte: u64,
    record: csv::StringRecord,
}

/// The 1-based line where the record at byte `offset` of `file` begins, counted when an error
/// needs it (the reader's own count leaves out blank lines, and its offset points before them).
fn line_at(file: &Path, offset: u64) -> String {
    use std::io::Read;
    let Ok(f) = std::fs::File::open(file) else { return "line ?".into() };
    let mut head = Vec::new();
    if f.take(offset + 4096).read_to_end(&mut head).is_err() {
        return "line ?".into();
    }
    let start = offset as usize + head.iter().skip(offset as usize).take_while(|b| **b == b'\n' || **b == b'\r').count();
    format!("line {}", head[..start.min(head.len())].iter().filter(|b| **b == b'\n').count() + 1)
}

fn csv_error(file: &Path, e: csv::Error) -> Error {
    let at = e.position().map_or("file".to_string(), |p| line_at(file, p.byte()));
    match e.into_kind() {
        csv::ErrorKind::Io(io) => Error::io(file, io),
        csv::ErrorKind::UnequalLengths { expected_len, len, .. } => {
            Error::format(file, at, format!("{len} fields where the header has {expected_len}"))
        }
        csv::ErrorKind::Utf8 { .. } => Error::format(file, at, "not UTF-8 text"),
        other => Error::format(file, at, format!("{other:?}")),
    }
}

impl Csv {
    pub fn read(file: &Path) -> Result<Csv> {
        let mut reader = csv::ReaderBuilder::new().trim(csv::Trim::All).from_path(file).map_err(|e| csv_error(file, e))?;
        let header: Vec<String> = reader
            .headers()
            .map_err(|e| csv_error(file, e))?
            .iter()
            .map(|c| c.trim_start_matches('\u{feff}').to_string())
            .collect();
        if header.iter().all(String::is_empty) {
            return Err(Error::format(file, "line 1", "empty file: no header row"));
        }
        Ok(Csv { file: file.to_path_buf(), header, reader })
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
    pub fn rows(&mut self) -> impl Iterator<Item = Result<Row<'_>>> {
        let (file, header) = (self.file.as_path(), self.header.as_slice());
        self.reader.records().map(move |r| {
            let record = r.map_err(|e| csv_error(file, e))?;
            let byte = record.position().map_or(0, |p| p.byte());
            Ok(Row { file, header, byte, record })
        })
    }
}

impl Row<'_> {
    pub fn text(&self, column: usize) -> &str {
        self.record.get(column).unwrap_or_default()
    }

    /// Field `column` parsed as `T`; a number must be finite.
    pub fn get<T: FromStr + Into<f64> + Copy>(&self, column: usize) -> Result<T> {
        let raw = self.text(column);
        match raw.parse::<T>() {
            Ok(v) if v.into().is_finite() => Ok(v),
            _ => Err(self.err(format!("column `{}`: `{raw}` is not a finite number", self.header[column]))),
        }
    }

    pub fn err(&self, message: impl Into<String>) -> Error {
        Error::format(self.file, line_at(self.file, self.byte), message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(name: &str, text: &str) -> PathBuf {
        let path = std::env::temp_dir().join(format!("pd-csv-{}-{name}.csv", std::process::id()));
        std::fs::write(&path, text).unwrap();
        path
    }

    #[test]
    fn quoted_fields_blank_lines_and_positions() {
        let path = file("ok", "id,class,speed\n1,\"car, red\",2.5\n\n2, pedestrian ,1.0\n");
        let mut csv = Csv::read(&path).unwrap();
        let (class, speed) = (csv.column("class").unwrap(), csv.column("speed").unwrap());
        let rows: Vec<(String, String, f64)> = csv
            .rows()
            .map(|r| r.map(|r| (r.err("").to_string(), r.text(class).to_string(), r.get::<f64>(speed).unwrap())).unwrap())
            .collect();
        let at = |line: usize| format!("{}: line {line}: ", path.display());
        assert_eq!(rows, vec![(at(2), "car, red".to_string(), 2.5), (at(4), "pedestrian".to_string(), 1.0)]);
    }

    #[test]
    fn errors_name_the_file_line_and_column() {
        let path = file("short", "id,speed\n1,2\n3\n");
        let mut csv = Csv::read(&path).unwrap();
        let err = csv.rows().find_map(|r| r.err()).unwrap().to_string();
        assert!(err.contains("line 3") && err.contains("1 fields where the header has 2"), "{err}");
        let path = file("nan", "id,speed\n1,inf\n");
        let mut csv = Csv::read(&path).unwrap();
        let speed = csv.column("speed").unwrap();
        let err = csv.rows().next().unwrap().unwrap().get::<f64>(speed).unwrap_err().to_string();
        assert!(err.contains("line 2") && err.contains("column `speed`"), "{err}");
        assert!(csv.column("heading").unwrap_err().to_string().contains("missing column `heading`"));
    }
}
