//! Spatial (6-D) motion, force and inertia in Plücker coordinates referred to the world
//! origin and world-aligned. Kept minimal: only what the recursions need.
//!
//! A motion `(ω, v)` is the angular velocity and the linear velocity of the body point that
//! coincides with the world origin; a force `(n, f)` is the moment about the world origin
//! and the force. With every quantity in one frame, composite inertias are plain sums.

use nalgebra::{Matrix3, Vector3};

/// A spatial motion vector `(ω, v_O)` (rad/s, m/s), world-aligned at the world origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// Angular part ω (rad/s or rad/s²).
    pub angular: Vector3<f64>,
    /// Linear part: velocity of the point at the world origin (m/s or m/s²).
    pub linear: Vector3<f64>,
}

/// A spatial force vector `(n_O, f)` (N·m, N), world-aligned at the world origin.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    /// Moment about the world origin (N·m).
    pub angular: Vector3<f64>,
    /// Force (N).
    pub linear: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub fn zero() -> Self {
        Self { angular: Vector3::zeros(), linear: Vector3::zeros() }
    }
    /// `self × other` for motions (the spatial cross product `crm`).
    #[inline]
    pub fn cross_motion(&self, other: &Motion) -> Motion {
        Motion {
            angular: self.angular.cross(&other.angular),
            linear: self.angular.cross(&other.linear) + self.linear.cross(&other.angular),
        }
    }
    /// `self ×* f` for a force (the dual cross product `crf`).
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            angular: self.angular.cross(&f.angular) + self.linear.cross(&f.linear),
            linear: self.angular.cross(&f.linear),
        }
    }
    /// The power pairing `self · f` (W).
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.angular.dot(&f.angular) + self.linear.dot(&f.linear)
    }
    /// `self + other * s`.
    #[inline]
    pub fn add_scaled(&self, other: &Motion, s: f64) -> Motion {
        Motion { angular: self.angular + other.angular * s, linear: self.linear + other.linear * s }
    }
}

impl Force {
    /// The zero force.
    pub fn zero() -> Self {
        Self { angular: Vector3::zeros(), linear: Vector3::zeros() }
    }
}

impl std::ops::AddAssign for Force {
    #[inline]
    fn add_assign(&mut self, o: Force) {
        self.angular += o.angular;
        self.linear += o.linear;
    }
}

/// A rigid body's spatial inertia about the world origin, world-aligned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialInertia {
    /// Mass m (kg).
    pub mass: f64,
    /// First moment h = m·c, c the centre of mass in the world (kg·m).
    pub first_moment: Vector3<f64>,
    /// Rotational inertia about the world origin, world axes (kg·m²).
    pub rotational: Matrix3<f64>,
}

impl Default for SpatialInertia {
    fn default() -> Self {
        Self::zero()
    }
}

impl SpatialInertia {
    /// Zero inertia.
    pub fn zero() -> Self {
        Self { mass: 0.0, first_moment: Vector3::zeros(), rotational: Matrix3::zeros() }
    }
    /// The inertia of a body of mass `mass` with centre of mass `com` (world, m) and
    /// world-aligned rotational inertia `about_com` about its centre of mass.
    #[inline]
    pub fn from_com(mass: f64, com: &Vector3<f64>, about_com: &Matrix3<f64>) -> Self {
        let h = com * mass;
        // I_O = I_c + m (|c|² 1 − c cᵀ)
        let mut rot = *about_com - h * com.transpose();
        let d = h.dot(com);
        rot[(0, 0)] += d;
        rot[(1, 1)] += d;
        rot[(2, 2)] += d;
        Self { mass, first_moment: h, rotational: rot }
    }
    /// The momentum `I · v` of motion `v` (N·s, N·m·s).
    #[inline]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        Force {
            angular: self.rotational * v.angular + self.first_moment.cross(&v.linear),
            linear: v.linear * self.mass - self.first_moment.cross(&v.angular),
        }
    }
}

impl std::ops::AddAssign for SpatialInertia {
    #[inline]
    fn add_assign(&mut self, o: SpatialInertia) {
        self.mass += o.mass;
        self.first_moment += o.first_moment;
        self.rotational += o.rotational;
    }
}
