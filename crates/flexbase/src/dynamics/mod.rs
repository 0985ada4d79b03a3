//! Rigid-body dynamics: inverse dynamics (RNEA), the mass matrix (CRBA), kinetic energy
//! and forward dynamics (by CRBA + Cholesky, or by the articulated-body algorithm). All in world-aligned spatial algebra (see [`crate::spatial`]).

pub mod aba;
pub mod crba;
pub mod energy;
pub mod forward;
pub mod planar_aba;
pub mod rnea;
