//! The C ABI's integration tests: the committed header is current (`header`) and the
//! `extern "C"` functions keep their contract (`calls`): results identical to the Rust
//! API, every bad input a status with a message, never a NaN torque.

// The tests call the C functions with raw pointers, as C does.
#![allow(unsafe_code)]

mod calls;
mod header;
