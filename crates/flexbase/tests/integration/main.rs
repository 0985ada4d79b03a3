//! The flexbase integration tests: one binary, one module per concern.

mod common;
mod controller;
mod golden;
mod identities;
mod simulation;
