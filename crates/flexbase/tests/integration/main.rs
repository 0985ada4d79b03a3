//! The flexbase integration tests: one binary, one module per concern.

mod common;
mod golden;
mod identities;
