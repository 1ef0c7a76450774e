//! Concrete aliases used across ubk's kinematics. No generic scalar type.
//!
//! Kinematics, IK and calibration run on the host in `f64`: the solver must recover joint
//! variables to 1e-6 rad, below what `f32` resolves after a chain of products. The orientation
//! filter ([`crate::fusion`]) runs on the Cortex-M3 and is `f32` with its own small types.

/// A 3-vector (metres, radians or rad/s: the name of the binding says which).
pub type Vec3 = nalgebra::Vector3<f64>;
/// A 3×3 matrix.
pub type Mat3 = nalgebra::Matrix3<f64>;
/// A unit quaternion, Hamilton convention. Construct it with `Quaternion::new(w, x, y, z)`
/// (scalar first); nalgebra stores `[x, y, z, w]` internally, so never index its storage.
pub type Quat = nalgebra::UnitQuaternion<f64>;
/// A rotation matrix known to be in SO(3).
pub type RotMat = nalgebra::Rotation3<f64>;
