//! On-disk formats: reading into and writing from the scene types — DLP (JSON), inD (CSV with
//! Lanelet2 maps) and plain trajectory tables. Nothing outside this module
//! parses files (except the sample cache, which is the sample builder's own format).

pub mod csv;
pub mod dlp;
pub mod ind;
pub mod lanelet2;
pub mod table;
pub mod utm;

/// The file names in `dir` that end in `suffix`, without it, sorted: the recordings of a layout
/// that names its files `RECORDING{suffix}`.
fn names_before(dir: &std::path::Path, suffix: &str) -> crate::Result<Vec<String>> {
    let entries = std::fs::read_dir(dir).map_err(|e| crate::Error::io(dir, e))?;
    let mut names: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().to_str().and_then(|n| n.strip_suffix(suffix)).map(str::to_string))
        .collect();
    names.sort();
    Ok(names)
}
