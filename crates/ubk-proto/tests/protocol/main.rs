//! The protocol's integration tests, one module per file (one test executable: each one links
//! and lints the crate and proptest again).

mod strategies;

mod golden;
mod protocol_md;
mod roundtrip;
mod stream;
