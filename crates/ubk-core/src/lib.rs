//! ubk-core: the math shared by the IMU firmware and the host.
//!
//! `no_std` and allocation-free. One of the features `std` or `libm` must be enabled: it
//! chooses where nalgebra takes its floating-point functions from. The orientation filter
//! ([`fusion`]) always uses `libm`, so that the firmware and the host compute identical bits.
//!
//! The conventions (frames, quaternion order, units, perturbations) are fixed in
//! [`conventions`]; read it before anything else.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

#[cfg(all(not(feature = "std"), not(feature = "libm")))]
compile_error!("ubk-core: enable the `std` or the `libm` feature");

pub mod calib;
pub mod clinical;
pub mod conventions;
pub mod fusion;
pub mod ik;
pub mod kinematics;
mod math;
pub mod model;
pub mod smooth;
pub mod so3;
pub mod types;
