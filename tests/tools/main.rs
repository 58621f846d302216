//! The running server driven by tools built from its OpenAPI document: a generated Python
//! client, and schemathesis's property-based tests.

#[path = "../common/mod.rs"]
mod common;

mod client;
mod schema;
