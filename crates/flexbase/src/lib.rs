//! # flexbase
//!
//! Cartesian compliance control of a manipulator mounted on a flexible base, after Ott,
//! Albu-Schäffer and Hirzinger, *A Cartesian Compliance Controller for a Manipulator
//! Mounted on a Flexible Structure* (IROS 2006).
//!
//! The library is organised as Pinocchio is: an immutable [`Model`] (built from a
//! [`ModelSpec`], a TOML model file or a URDF file), a [`Data`] holding every buffer, and
//! free functions that write into `Data`:
//!
//! - [`forward_kinematics`], [`frame_jacobian`] (world-aligned at the frame origin),
//! - [`potential_energy`], [`gravity_torques`], [`gravity_hessian`],
//! - [`rnea`], [`nonlinear_effects`], [`mass_matrix`], [`kinetic_energy`],
//!   [`forward_dynamics`] (CRBA + Cholesky) and [`aba`] (articulated-body algorithm, O(n);
//!   the simulator's plant).
//!
//! Units are SI throughout (m, kg, s, rad, N, N·m); every spatial quantity is expressed in
//! world axes unless its doc says otherwise. The first [`Model::base_dof`] DoF are the
//! unmeasured elastic base deflection `x_b`, the rest the arm angles `θ`.
//!
//! ```
//! use flexbase::{builtin, forward_kinematics, Data};
//! use nalgebra::DVector;
//! let model = builtin::paper_model();
//! let mut data = Data::new(&model);
//! let q = DVector::from_vec(vec![0.0, -0.493617, 1.739343, 1.895866]);
//! forward_kinematics(&model, &mut data, &q);
//! let tool = data.frame_positions()[model.tool_frame().unwrap()];
//! assert!((tool.x + 0.2369).abs() < 1e-4 && (tool.y - 1.4).abs() < 1e-4);
//! ```

pub mod builtin;
pub mod controller;
pub mod data;
pub mod dynamics;
pub mod error;
pub mod gravity;
pub mod identify;
pub mod io;
pub mod jacobian;
pub mod kinematics;
mod math;
pub mod model;
pub mod sampling;
pub mod scenario;
pub mod sim;
pub mod spatial;
pub mod sweep;

pub use data::{Data, Jacobian};
pub use dynamics::aba::{aba, aba_accelerations, aba_after_kinematics};
pub use dynamics::crba::mass_matrix;
pub use dynamics::energy::kinetic_energy;
pub use dynamics::forward::{forward_dynamics, forward_dynamics_after_kinematics, DynamicsError};
pub use dynamics::rnea::{nonlinear_effects, rnea};
pub use error::{LoadError, ModelError};
pub use gravity::{gravity_hessian, gravity_torques, potential_energy};
pub use jacobian::frame_jacobian;
pub use kinematics::forward_kinematics;
pub use model::{
    BaseSpec, Frame, FrameSpec, Inertia, Joint, JointKind, JointLimits, JointSpec, JointType,
    LinkSpec, Model, ModelSpec,
};
