//! Where data comes from: the reader contract every format implements and the data source with
//! its split ([`source`]), the built-in simulated set, made on demand ([`builtin`]), and samples
//! with their cache policy ([`load`]). Commands and the server reach data only through here.

pub mod builtin;
mod load;
mod source;

pub use load::load_samples;
pub use source::{Format, Read, Reader, Source};
