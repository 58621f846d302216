//! Data that is complete or refused, and the fuzz targets' corpora replayed.

mod data;
mod fuzz_corpus;
