//! On-disk formats: reading into and writing from the scene types. Nothing outside this module
//! parses files (except the sample cache, which is the sample builder's own format).

pub mod dlp;
