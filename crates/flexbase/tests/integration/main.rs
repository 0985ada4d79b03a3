//! The flexbase integration tests: one binary, one module per concern.

mod common;
mod controller;
mod fuzz_targets;
mod golden;
mod hardening;
mod identify;
mod identities;
mod newton;
mod nullspace;
mod panda;
mod planar;
mod properties;
mod simulation;
mod sweep;
