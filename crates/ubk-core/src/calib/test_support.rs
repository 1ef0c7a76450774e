//! What the calibration modules' tests share: a seeded pseudo-random stream, and random
//! unit axes and rotations for property tests.

use crate::so3;
use crate::types::{Quat, Vec3};
use proptest::prelude::*;

/// A deterministic pseudo-random stream (tests only).
pub struct Lcg(pub u64);
impl Lcg {
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64) / ((1u64 << 53) as f64)
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform().max(1e-12), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * core::f64::consts::PI * u2).cos()
    }
    /// Three independent normals of standard deviation `sigma`.
    pub fn normal3(&mut self, sigma: f64) -> Vec3 {
        Vec3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

/// `v` normalised; the x axis for a vector too short to have a direction.
fn unit(v: [f64; 3]) -> Vec3 {
    let v = Vec3::new(v[0], v[1], v[2]);
    if v.norm() < 1e-3 {
        Vec3::x()
    } else {
        v.normalize()
    }
}

/// A random unit axis (any direction, near-zero draws mapped to x).
pub fn axis() -> impl Strategy<Value = Vec3> {
    proptest::array::uniform3(-1.0..1.0f64).prop_map(unit)
}

/// A random rotation (a rotation vector with components up to 2 rad).
pub fn rotation() -> impl Strategy<Value = Quat> {
    proptest::array::uniform3(-2.0..2.0f64)
        .prop_map(|m| so3::exp_quat(&Vec3::new(m[0], m[1], m[2])))
}
