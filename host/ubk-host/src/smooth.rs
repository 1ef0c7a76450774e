//! The offline smoother over solved frames: `ubk solve`'s default for offline input.
//!
//! The math (measurement model, motion prior, RTS smoother, noise estimate) is
//! [`ubk_core::smooth`]'s, documented there and in docs/SMOOTHER.md. This module runs it over
//! a take's [`BodyFrame`]s: per block (the waist, each arm) it
//!
//! 1. marks the frames that measure the block: the block's sensors have no gap, the joints
//!    are finite, and the solve was not refused ([`BodyFrame::refused`]: [`FrameSolver`]
//!    held the previous frame's joints);
//! 2. unwraps the exponential coordinates onto one continuous branch (a shoulder near
//!    `|q_s| = π` may jump to the equivalent vector between frames);
//! 3. measures σ, the orientation noise per sensor axis, from the take's own second
//!    differences;
//! 4. smooths in windows of [`WINDOW_FRAMES`] frames overlapping by [`OVERLAP_FRAMES`] on each
//!    side (bounded memory on long takes; the smoother forgets within a few tens of ms, so
//!    the seams are exact to rounding), wraps the result back to `|q| ≤ π` and recomputes the
//!    pose by forward kinematics from the measured pelvis.
//!
//! Times, gap and magnetic flags and the per-sensor residuals are kept as the per-frame solve
//! gave them (the residual is what that frame's IK could not explain). Each smoothed frame's
//! [`BodyFrame::quality`] is recomputed with the smoother's covariance
//! ([`crate::confidence`]: its variance over the one-frame variance scales each joint's σ) and
//! the largest σ the take showed. Frames the smoother
//! has no estimate for (outside every measured span, e.g. inside a gap longer than
//! [`SmootherConfig::max_gap_secs`]) keep their per-frame joints.
//!
//! [`FrameSolver`]: crate::pipeline::FrameSolver

pub mod live;

use crate::confidence::{self, SmoothedRatios};
use crate::pipeline::BodyFrame;
use nalgebra::{SMatrix, SVector, Vector4};
use ubk_core::kinematics::{JointVariables, forward};
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_core::smooth::{self as core_smooth, Measurement, Sample, Scratch, Smoothed};
use ubk_core::so3;
use ubk_core::types::Vec3;

/// The smoother's settings (re-exported from ubk-core).
pub use ubk_core::smooth::SmootherConfig;

/// Frames smoothed at once (memory: about 0.5 kB per frame and arm).
pub const WINDOW_FRAMES: usize = 16_384;

/// Frames smoothed on each side of a window and then dropped.
pub const OVERLAP_FRAMES: usize = 1_024;

/// What the smoother found in a take.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmoothReport {
    /// σ measured per block (orientation noise per sensor axis, rad): waist, right arm, left
    /// arm, pelvis; `None` when the block had too few measured frames (it is then left
    /// per-frame).
    pub sigma_rad: [Option<f64>; 4],
    /// Frames whose joints the smoother replaced (in at least one block).
    pub frames_smoothed: usize,
}

/// The blocks' names, in [`SmoothReport::sigma_rad`] order.
pub const BLOCK_NAMES: [&str; 4] = ["waist", "right arm", "left arm", "pelvis"];

/// Frames per chart of the pelvis orientation (module docs), and their overlap each side.
pub const PELVIS_CHART_FRAMES: usize = 256;

/// Smooths a take's solved frames (module docs). `model` must be the one they were solved
/// with (its elbow axes weight the arms' measurements).
pub fn smooth_frames(
    frames: &[BodyFrame],
    model: &BodyModel,
    config: &SmootherConfig,
) -> (Vec<BodyFrame>, SmoothReport) {
    smooth_windowed(frames, model, config, WINDOW_FRAMES)
}

/// [`smooth_frames`] in windows of `window` frames.
fn smooth_windowed(
    frames: &[BodyFrame],
    model: &BodyModel,
    config: &SmootherConfig,
    window: usize,
) -> (Vec<BodyFrame>, SmoothReport) {
    let n = frames.len();
    let mut joints: Vec<[f64; JointVariables::COUNT]> =
        frames.iter().map(|f| f.joints.to_array()).collect();
    let mut changed = vec![false; n];
    // Per frame, the smoother's variance ratios (crate::confidence) per block.
    let mut ratios = vec![SmoothedRatios::default(); n];
    let refused: Vec<bool> = frames.iter().map(|f| f.refused).collect();
    let mut sigma_rad = [None; 4];

    // The waist: pelvis and torso sensors.
    let measured: Vec<bool> = (0..n)
        .map(|k| {
            !refused[k]
                && !frames[k].gaps[Segment::Pelvis]
                && !frames[k].gaps[Segment::Torso]
                && frames[k].joints.waist.iter().all(|v| v.is_finite())
        })
        .collect();
    sigma_rad[0] = smooth_block::<3>(
        frames,
        &measured,
        config,
        &mut joints,
        &mut changed,
        (0, window),
        &mut Block {
            unwrap: |q: Vec3, r: Vec3| core_smooth::unwrap_rotvec(&q, &r),
            whiten: |mid: &Vec3, d: &Vec3| Some(core_smooth::waist_whitened(mid, d)),
            cov: |q: &Vec3, s| core_smooth::waist_covariance(q, s),
            ratio: |k: usize, q: &Vec3, p: &nalgebra::Matrix3<f64>, s| {
                ratios[k].waist = confidence::waist_ratio(q, p, s);
            },
        },
    );
    for (b, side) in [(1, Side::Right), (2, Side::Left)] {
        let axis = model.arms[side].elbow_axis_in_upper_arm;
        let measured: Vec<bool> = (0..n)
            .map(|k| {
                let f = &frames[k];
                !refused[k]
                    && !f.gaps[Segment::Torso]
                    && !f.gaps[side.upper_arm()]
                    && !f.gaps[side.forearm()]
                    && f.joints.shoulder[side].iter().all(|v| v.is_finite())
                    && f.joints.elbow_rad[side].is_finite()
            })
            .collect();
        sigma_rad[b] = smooth_block::<4>(
            frames,
            &measured,
            config,
            &mut joints,
            &mut changed,
            (core_smooth::BLOCKS[b].start, window),
            &mut Block {
                unwrap: |q: SVector<f64, 4>, r: SVector<f64, 4>| {
                    let s = core_smooth::unwrap_rotvec(
                        &Vec3::new(q[0], q[1], q[2]),
                        &Vec3::new(r[0], r[1], r[2]),
                    );
                    Vector4::new(s.x, s.y, s.z, core_smooth::unwrap_angle(q[3], r[3]))
                },
                whiten: |mid: &SVector<f64, 4>, d: &SVector<f64, 4>| {
                    core_smooth::arm_whitened(&axis, &Vec3::new(mid[0], mid[1], mid[2]), d)
                },
                cov: |q: &SVector<f64, 4>, s| {
                    core_smooth::arm_covariance(&axis, &Vec3::new(q[0], q[1], q[2]), s)
                },
                ratio: |k: usize, q: &SVector<f64, 4>, p: &SMatrix<f64, 4, 4>, s| {
                    let (shoulder, elbow) =
                        confidence::arm_ratios(&Vec3::new(q[0], q[1], q[2]), p, s);
                    ratios[k].shoulder[side] = shoulder;
                    ratios[k].elbow[side] = elbow;
                },
            },
        );
    }

    let (pelvis, pelvis_sigma) = smooth_pelvis(frames, &refused, config, window);
    sigma_rad[3] = pelvis_sigma;
    for (c, p) in changed.iter_mut().zip(&pelvis) {
        *c |= p.is_some();
    }

    // The sensors' noise for the confidence: the largest σ the take showed in any block.
    let noise_rad = sigma_rad
        .iter()
        .flatten()
        .copied()
        .fold(confidence::FUSION_SIGMA_RAD, f64::max);
    let mut frames_smoothed = 0;
    let out = frames
        .iter()
        .zip(&joints)
        .zip(&changed)
        .zip(&pelvis)
        .zip(&ratios)
        .map(|((((f, q), changed), smoothed_pelvis), ratios)| {
            if !*changed {
                return *f;
            }
            frames_smoothed += 1;
            let q = core_smooth::wrap_joints(&JointVariables::from_array(q));
            let pelvis = smoothed_pelvis.unwrap_or(f.pose.world_from_segment[Segment::Pelvis]);
            BodyFrame {
                joints: q,
                pose: forward(model, &pelvis, &q),
                quality: confidence::quality_of(f, noise_rad, Some(ratios)),
                ..*f
            }
        })
        .collect();
    (
        out,
        SmoothReport {
            sigma_rad,
            frames_smoothed,
        },
    )
}

/// The pelvis orientation smoothed (the grounded root of forward kinematics: its own noise
/// reaches every joint position). It turns freely, so it is smoothed in charts: per
/// [`PELVIS_CHART_FRAMES`] frames, `x_k = log(R_c⁻¹ R_k)` about the chart's middle frame `R_c`
/// (unwrapped along the chart), with covariance `σ² J_r⁻¹ J_r⁻ᵀ` of one sensor, and
/// `R_c · exp(x̂_k)` back. Charts overlap by a quarter chart on each side (the smoother forgets
/// within tens of ms). `None` where it has no estimate.
fn smooth_pelvis(
    frames: &[BodyFrame],
    refused: &[bool],
    config: &SmootherConfig,
    window: usize,
) -> (Vec<Option<ubk_core::types::Quat>>, Option<f64>) {
    let n = frames.len();
    let mut out = vec![None; n];
    let rot = |k: usize| frames[k].pose.world_from_segment[Segment::Pelvis];
    let measured: Vec<bool> = (0..n)
        .map(|k| {
            !refused[k]
                && !frames[k].gaps[Segment::Pelvis]
                && rot(k).coords.iter().all(|v| v.is_finite())
        })
        .collect();
    // σ from the increments between neighbours (a local chart at each middle frame).
    let mut values = Vec::with_capacity(3 * n);
    for k in 1..n.saturating_sub(1) {
        if !(measured[k - 1] && measured[k] && measured[k + 1]) {
            continue;
        }
        let dt = (
            frames[k].t_secs - frames[k - 1].t_secs,
            frames[k + 1].t_secs - frames[k].t_secs,
        );
        if !(dt.0 > 0.0 && dt.1 > 0.0 && dt.0 <= config.max_gap_secs && dt.1 <= config.max_gap_secs)
        {
            continue;
        }
        let c = rot(k).inverse();
        let (a, b) = (
            so3::log_quat(&(c * rot(k - 1))),
            so3::log_quat(&(c * rot(k + 1))),
        );
        // The second difference in the chart at k (x_k = 0): 6σ² per component for one
        // sensor's white noise (J_r = I at the chart's origin).
        values.extend((a + b).iter());
    }
    let Some(sigma) = core_smooth::sigma_from_whitened(&mut values) else {
        return (out, None);
    };
    let chart = PELVIS_CHART_FRAMES.min(window.max(1));
    let overlap = chart / 4;
    let mut scratch = vec![Scratch::<3>::default(); chart + 2 * overlap];
    let mut smoothed = vec![Smoothed::<3>::default(); chart + 2 * overlap];
    let mut start = 0;
    while start < n {
        let end = (start + chart).min(n);
        let (a, b) = (start.saturating_sub(overlap), (end + overlap).min(n));
        let centre = rot((start + end) / 2);
        let from_centre = centre.inverse();
        let mut prev = Vec3::zeros();
        let samples: Vec<Sample<3>> = (a..b)
            .map(|k| {
                let x = core_smooth::unwrap_rotvec(&so3::log_quat(&(from_centre * rot(k))), &prev);
                prev = x;
                Sample {
                    t_secs: frames[k].t_secs,
                    measurement: measured[k].then(|| Measurement {
                        q: x,
                        cov: core_smooth::waist_covariance(&x, sigma) * 0.5,
                    }),
                }
            })
            .collect();
        let len = b - a;
        if core_smooth::smooth(&samples, config, &mut scratch[..len], &mut smoothed[..len]).is_ok()
        {
            for k in start..end {
                let s = &smoothed[k - a];
                if s.estimated {
                    out[k] = Some(centre * so3::exp_quat(&s.q));
                }
            }
        }
        start = end;
    }
    (out, Some(sigma))
}

/// How one block's variables are unwrapped, whitened and weighted.
struct Block<U, W, C, R> {
    /// The equivalent of the first argument closest to the second.
    unwrap: U,
    /// A second difference whitened at the middle frame's value.
    whiten: W,
    /// The measurement covariance at a value for a σ.
    cov: C,
    /// Takes frame `k`'s smoothed value and covariance at the σ used (for the confidence).
    ratio: R,
}

/// Smooths the `N` variables starting at `offset` of `joints` (in place, marking `changed`);
/// returns the σ measured, `None` (block left as it is) when too few frames measure it.
fn smooth_block<const N: usize>(
    frames: &[BodyFrame],
    measured: &[bool],
    config: &SmootherConfig,
    joints: &mut [[f64; JointVariables::COUNT]],
    changed: &mut [bool],
    (offset, window): (usize, usize),
    block: &mut Block<
        impl Fn(SVector<f64, N>, SVector<f64, N>) -> SVector<f64, N>,
        impl Fn(&SVector<f64, N>, &SVector<f64, N>) -> Option<SVector<f64, N>>,
        impl Fn(&SVector<f64, N>, f64) -> SMatrix<f64, N, N>,
        impl FnMut(usize, &SVector<f64, N>, &SMatrix<f64, N, N>, f64),
    >,
) -> Option<f64> {
    let n = frames.len();
    let get = |q: &[f64; JointVariables::COUNT]| SVector::<f64, N>::from_fn(|i, _| q[offset + i]);
    // One continuous branch: each frame's value closest to the previous frame's.
    let mut unwrapped: Vec<SVector<f64, N>> = Vec::with_capacity(n);
    for (k, q) in joints.iter().enumerate() {
        let v = get(q);
        let v = match unwrapped.last() {
            Some(prev) if measured[k] => (block.unwrap)(v, *prev),
            Some(prev) => *prev,
            None => v,
        };
        unwrapped.push(v);
    }
    // σ from the whitened second differences of measured triplets.
    let mut values = Vec::with_capacity(N * n);
    for k in 1..n.saturating_sub(1) {
        if !(measured[k - 1] && measured[k] && measured[k + 1]) {
            continue;
        }
        let (dt0, dt1) = (
            frames[k].t_secs - frames[k - 1].t_secs,
            frames[k + 1].t_secs - frames[k].t_secs,
        );
        if !(dt0 > 0.0 && dt1 > 0.0 && dt0 <= config.max_gap_secs && dt1 <= config.max_gap_secs) {
            continue;
        }
        let d = unwrapped[k + 1] - unwrapped[k] * 2.0 + unwrapped[k - 1];
        if let Some(w) = (block.whiten)(&unwrapped[k], &d) {
            values.extend(w.iter());
        }
    }
    let sigma = core_smooth::sigma_from_whitened(&mut values)?;
    let samples: Vec<Sample<N>> = (0..n)
        .map(|k| Sample {
            t_secs: frames[k].t_secs,
            measurement: measured[k].then(|| Measurement {
                q: unwrapped[k],
                cov: (block.cov)(&unwrapped[k], sigma),
            }),
        })
        .collect();
    let window = window.clamp(1, n.max(1));
    let mut scratch = vec![Scratch::<N>::default(); window + 2 * OVERLAP_FRAMES];
    let mut out = vec![Smoothed::<N>::default(); window + 2 * OVERLAP_FRAMES];
    let mut start = 0;
    while start < n {
        let end = (start + window).min(n);
        let (a, b) = (
            start.saturating_sub(OVERLAP_FRAMES),
            (end + OVERLAP_FRAMES).min(n),
        );
        let len = b - a;
        if core_smooth::smooth(&samples[a..b], config, &mut scratch[..len], &mut out[..len]).is_ok()
        {
            for k in start..end {
                let s = &out[k - a];
                if s.estimated {
                    for i in 0..N {
                        joints[k][offset + i] = s.q[i];
                    }
                    changed[k] = true;
                    (block.ratio)(k, &s.q, &s.cov, sigma);
                }
            }
        }
        start = end;
    }
    Some(sigma)
}

#[cfg(test)]
mod tests;
