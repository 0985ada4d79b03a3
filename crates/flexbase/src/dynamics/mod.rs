//! Rigid-body dynamics: inverse dynamics (RNEA), the mass matrix (CRBA), kinetic energy
//! and forward dynamics. All in world-aligned spatial algebra (see [`crate::spatial`]).

pub mod crba;
pub mod energy;
pub mod forward;
pub mod rnea;
