//! The service beyond one prediction at a time: batch prediction, the server's identity and
//! conventions (info, request ids, compression, metrics), and the live stream over a real socket.

#[path = "../common/mod.rs"]
mod common;

mod batch;
mod identity;
mod stream;
