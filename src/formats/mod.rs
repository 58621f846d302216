//! On-disk formats: reading into and writing from the scene types — DLP (JSON), inD (CSV with
//! Lanelet2 maps) and plain trajectory tables. Nothing outside this module
//! parses files (except the sample cache, which is the sample builder's own format).

pub mod csv;
pub mod dlp;
pub mod ind;
pub mod lanelet2;
pub mod table;
pub mod utm;
