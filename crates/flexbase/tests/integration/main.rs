//! The flexbase integration tests: one binary, one module per concern.

mod audit;
mod common;
mod controller;
mod custom_task;
mod fuzz_targets;
mod golden;
mod graded_faults;
mod hardening;
mod identify;
mod identities;
mod newton;
mod nullspace;
mod panda;
mod planar;
mod pose_half_turn;
mod properties;
mod realtime;
mod shadow;
mod simulation;
mod sweep;
mod tracking;
