//! `ubk hinge A.csv B.csv --out angle.csv`: the angle of any hinge joint from two raw IMU
//! logs, segment A proximal (docs/IMU-CSV.md).
//!
//! Both logs are fused with ubk's filter ([`super::fuse::fuse_log`]); B is interpolated onto
//! A's times over their overlap. The hinge axis is estimated from the data in both sensors'
//! frames, from the orientations ([`RelativeAxisAccumulator`], needs 9D: one world frame)
//! and from the angular rates ([`axes_from_rates`], Seel's method, heading-free); both are
//! printed with their agreement. With `--no-mag` the rate form is the axis, and the two
//! sensors' independent 6D headings are aligned sample by sample by turning B's world frame
//! about the vertical until the axis points the same way in both (not possible for a
//! vertical axis: refused).
//!
//! The angle is the twist of `a_from_b` about the axis in A, zero at the end of the first
//! still period (both gyros below [`STILL_RATE_RAD_S`] for [`STILL_SECS`]) or, without one,
//! at the first sample. Sign: the axis is oriented so that the larger excursion from zero
//! is positive (flexion positive for a joint that bends one way from its rest pose); the
//! angle is then right-handed about that axis.
//!
//! `--causal` estimates the axis online from the data up to each instant (the accumulator
//! pushed sample by sample); the sign is chosen by the excursion rule over the data seen
//! when the axis first becomes ready, and kept continuous after.

use std::path::PathBuf;

use anyhow::Context as _;
use ubk_core::calib::hinge::{
    HingeAxes, RelativeAxisAccumulator, axes_from_rates, hinge_angle_rad, pair_signs,
};
use ubk_core::types::{Quat, Vec3};
use ubk_host::imu_csv;

use super::fuse::{Fused, fuse_log, write_lines};

/// Both gyros below this (rad/s) count as still.
pub const STILL_RATE_RAD_S: f64 = 0.15;

/// A still period lasts at least this long (s).
pub const STILL_SECS: f64 = 0.5;

/// In 6D, the axis's horizontal part (in both world frames) must be at least this long for
/// the heading offset between the sensors to be measured at a sample.
const MIN_HORIZONTAL: f64 = 0.3;

/// Arguments of this subcommand.
#[derive(clap::Args)]
pub struct Args {
    /// IMU log of the proximal segment's sensor (A).
    pub a: PathBuf,
    /// IMU log of the distal segment's sensor (B).
    pub b: PathBuf,
    /// Where to write `t_s,angle_deg` (with `--causal` also `axis_ready`).
    #[arg(long)]
    pub out: PathBuf,
    /// 6D: ignore the magnetometers (axis from the angular rates only).
    #[arg(long)]
    pub no_mag: bool,
    /// Estimate the axis online, from the data up to each instant.
    #[arg(long)]
    pub causal: bool,
}

/// The two logs on one time base (A's times within the overlap).
struct Aligned {
    t_secs: Vec<f64>,
    world_from_a: Vec<Quat>,
    world_from_b: Vec<Quat>,
    omega_a: Vec<Vec3>,
    omega_b: Vec<Vec3>,
}

fn vec3(v: [f32; 3]) -> Vec3 {
    Vec3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]))
}

/// Normalized linear interpolation on the shorter arc: between neighbouring samples (a few
/// degrees apart) it is slerp to well below the filter's noise.
fn interpolate(q0: &Quat, q1: &Quat, f: f64) -> Quat {
    let s = if q0.coords.dot(&q1.coords) < 0.0 {
        -1.0
    } else {
        1.0
    };
    Quat::new_normalize(*q0.quaternion() * (1.0 - f) + *q1.quaternion() * (s * f))
}

fn describe(log: &imu_csv::ImuLog) -> String {
    let (t0, t1) = log.span_secs();
    format!("{} covers {t0:.3}–{t1:.3} s", log.path.display())
}

/// Puts B's orientations and rates onto A's times (the overlap only).
fn align(
    a: &imu_csv::ImuLog,
    fa: &Fused,
    b: &imu_csv::ImuLog,
    fb: &Fused,
) -> anyhow::Result<Aligned> {
    let (qa, qb) = (&fa.world_from_sensor, &fb.world_from_sensor);
    let b0 = b
        .samples
        .get(fb.first_valid)
        .map_or(f64::INFINITY, |s| s.t_secs);
    let b1 = b.span_secs().1;
    let mut out = Aligned {
        t_secs: vec![],
        world_from_a: vec![],
        world_from_b: vec![],
        omega_a: vec![],
        omega_b: vec![],
    };
    let mut j = fb.first_valid;
    // Rounding in written times: a sample within a millionth of a period of B's ends counts.
    let tol = 1e-6 * b.sample_period_secs;
    for (k, s) in a.samples.iter().enumerate().skip(fa.first_valid) {
        let t = s.t_secs;
        if t < b0 - tol || t > b1 + tol {
            continue;
        }
        while j + 1 < b.samples.len() && b.samples[j + 1].t_secs <= t {
            j += 1;
        }
        let (Some(s0), Some(q0)) = (b.samples.get(j), qb.get(j)) else {
            continue;
        };
        let (omega_b, q) = match (b.samples.get(j + 1), qb.get(j + 1)) {
            (Some(s1), Some(q1)) if t > s0.t_secs => {
                let f = ((t - s0.t_secs) / (s1.t_secs - s0.t_secs)).clamp(0.0, 1.0);
                let w = vec3(s0.gyro_rad_s) * (1.0 - f) + vec3(s1.gyro_rad_s) * f;
                (w, interpolate(q0, q1, f))
            }
            _ => (vec3(s0.gyro_rad_s), *q0),
        };
        out.t_secs.push(t);
        out.world_from_a.push(qa[k]);
        out.world_from_b.push(q);
        out.omega_a.push(vec3(s.gyro_rad_s));
        out.omega_b.push(omega_b);
    }
    anyhow::ensure!(
        out.t_secs.len() >= 2,
        "the logs do not overlap in time ({}, {}): record both on one clock, with t_s in the \
         same seconds",
        describe(a),
        describe(b)
    );
    Ok(out)
}

/// The index the angle is zero at: the last sample of the first still period (both gyros
/// below [`STILL_RATE_RAD_S`] for at least [`STILL_SECS`]) among the first `upto` samples,
/// or 0 without one.
fn zero_index(aligned: &Aligned, upto: usize, sample_period_secs: f64) -> usize {
    let need = (STILL_SECS / sample_period_secs).ceil().max(1.0) as usize;
    let mut run = 0;
    for k in 0..upto.min(aligned.t_secs.len()) {
        let still = aligned.omega_a[k].norm() < STILL_RATE_RAD_S
            && aligned.omega_b[k].norm() < STILL_RATE_RAD_S;
        if still {
            run += 1;
        } else if run >= need {
            return k - 1;
        } else {
            run = 0;
        }
    }
    if run >= need {
        upto.min(aligned.t_secs.len()).saturating_sub(1)
    } else {
        0
    }
}

fn a_from_b(aligned: &Aligned, k: usize) -> Quat {
    aligned.world_from_a[k].inverse() * aligned.world_from_b[k]
}

/// The angles (rad) about `axis_in_a` from the zero at `zero` of the samples `0..n`.
fn angles(aligned: &Aligned, zero: usize, axis_in_a: &Vec3, n: usize) -> Vec<f64> {
    let reference = a_from_b(aligned, zero);
    (0..n)
        .map(|k| hinge_angle_rad(&a_from_b(aligned, k), &reference, axis_in_a))
        .collect()
}

/// True if the larger excursion of `angles` is negative (the axis should be flipped).
fn larger_excursion_negative(angles: &[f64]) -> bool {
    let max = angles.iter().copied().fold(0.0, f64::max);
    let min = angles.iter().copied().fold(0.0, f64::min);
    -min > max
}

fn flipped(axes: &HingeAxes) -> HingeAxes {
    let mut f = *axes;
    f.axis_in_a = -axes.axis_in_a;
    f.axis_in_b = -axes.axis_in_b;
    f
}

fn fmt_axis(v: &Vec3) -> String {
    format!("{:+.5} {:+.5} {:+.5}", v.x, v.y, v.z)
}

fn angle_between_deg(a: &Vec3, b: &Vec3) -> f64 {
    a.dot(b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// In 6D: turns B's world frame about the vertical, per sample, so that the axis points the
/// same way in both world frames (holding the last offset where it is near vertical).
fn align_headings(aligned: &mut Aligned, axes: &HingeAxes, what: &str) -> anyhow::Result<()> {
    let offsets: Vec<Option<f64>> = (0..aligned.t_secs.len())
        .map(|k| {
            let ua = aligned.world_from_a[k] * axes.axis_in_a;
            let ub = aligned.world_from_b[k] * axes.axis_in_b;
            let (ha, hb) = (Vec3::new(ua.x, ua.y, 0.0), Vec3::new(ub.x, ub.y, 0.0));
            (ha.norm() >= MIN_HORIZONTAL && hb.norm() >= MIN_HORIZONTAL)
                .then(|| hb.cross(&ha).z.atan2(hb.dot(&ha)))
        })
        .collect();
    let Some(mut last) = offsets.iter().flatten().next().copied() else {
        anyhow::bail!(
            "{what}: the hinge axis stays near vertical, so with --no-mag the two sensors' \
             headings cannot be aligned and the angle is not observable: drop --no-mag"
        );
    };
    for (k, off) in offsets.iter().enumerate() {
        if let Some(o) = off {
            last = *o;
        }
        let turn = Quat::from_axis_angle(&Vec3::z_axis(), last);
        aligned.world_from_b[k] = turn * aligned.world_from_b[k];
    }
    Ok(())
}

fn print_axes(label: &str, axes: &HingeAxes, count: &str) {
    println!(
        "{label}: in A {}, in B {}; off-axis ratio {:.3}, RMS turn about the axis {:.1}°, \
         {} {count}",
        fmt_axis(&axes.axis_in_a),
        fmt_axis(&axes.axis_in_b),
        axes.off_axis_ratio,
        axes.on_axis_rms_rad.to_degrees(),
        axes.samples
    );
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let log_a = imu_csv::read(&args.a)?;
    let log_b = imu_csv::read(&args.b)?;
    anyhow::ensure!(
        !(args.causal && args.no_mag),
        "--causal needs the magnetometers: the online estimate compares the two sensors' \
         orientations in one world frame, which 6D fusion does not give; drop --no-mag"
    );
    let use_mag = !args.no_mag;
    let fused_a = fuse_log(&log_a, use_mag)?;
    let fused_b = fuse_log(&log_b, use_mag)?;
    let mut aligned = align(&log_a, &fused_a, &log_b, &fused_b)?;
    let what = format!("{} and {}", args.a.display(), args.b.display());
    let n = aligned.t_secs.len();
    println!(
        "{n} samples of {} on {}'s times ({:.1} Hz), {} fusion; {} + {} updates rejected",
        what,
        args.a.display(),
        1.0 / log_a.sample_period_secs,
        if use_mag { "9D" } else { "6D" },
        fused_a.rejected,
        fused_b.rejected
    );

    let mut rates = axes_from_rates(&aligned.omega_a, &aligned.omega_b);
    if let Ok(r) = &mut rates {
        pair_signs(r, &aligned.world_from_a, &aligned.world_from_b);
    }
    let axes = if use_mag {
        let mut acc = RelativeAxisAccumulator::new();
        for (a, b) in aligned.world_from_a.iter().zip(&aligned.world_from_b) {
            acc.push(a, b);
        }
        let axes = acc
            .estimate()
            .with_context(|| format!("{what}: no hinge axis from the orientations"))?;
        print_axes("axis from orientations", &axes, "sample pairs");
        match &mut rates {
            Ok(r) => {
                if r.axis_in_a.dot(&axes.axis_in_a) < 0.0 {
                    *r = flipped(r);
                }
                print_axes("axis from rates (Seel)", r, "samples");
                println!(
                    "agreement of the two: {:.2}° in A, {:.2}° in B",
                    angle_between_deg(&r.axis_in_a, &axes.axis_in_a),
                    angle_between_deg(&r.axis_in_b, &axes.axis_in_b)
                );
            }
            Err(e) => println!("axis from rates (Seel): none ({e})"),
        }
        axes
    } else {
        let axes = rates.with_context(|| format!("{what}: no hinge axis from the rates"))?;
        print_axes("axis from rates (Seel)", &axes, "samples");
        align_headings(&mut aligned, &axes, &what)?;
        // A check only: the orientations were aligned with this axis.
        let mut acc = RelativeAxisAccumulator::new();
        for (a, b) in aligned.world_from_a.iter().zip(&aligned.world_from_b) {
            acc.push(a, b);
        }
        match acc.estimate() {
            Ok(o) => {
                let o = if o.axis_in_a.dot(&axes.axis_in_a) < 0.0 {
                    flipped(&o)
                } else {
                    o
                };
                print_axes("axis from heading-aligned orientations", &o, "sample pairs");
                println!(
                    "agreement of the two: {:.2}° in A, {:.2}° in B",
                    angle_between_deg(&o.axis_in_a, &axes.axis_in_a),
                    angle_between_deg(&o.axis_in_b, &axes.axis_in_b)
                );
            }
            Err(e) => println!("axis from heading-aligned orientations: none ({e})"),
        }
        axes
    };

    if args.causal {
        return run_causal(&args, &aligned, log_a.sample_period_secs, &what, &axes);
    }
    let zero = zero_index(&aligned, n, log_a.sample_period_secs);
    let mut axes = axes;
    let mut theta = angles(&aligned, zero, &axes.axis_in_a, n);
    if larger_excursion_negative(&theta) {
        axes = flipped(&axes);
        theta.iter_mut().for_each(|a| *a = -*a);
    }
    anyhow::ensure!(
        theta.iter().all(|a| a.is_finite()),
        "{what}: the hinge angle is not finite at some sample (a fault in ubk: please report)"
    );
    let rows = aligned
        .t_secs
        .iter()
        .zip(&theta)
        .map(|(t, a)| format!("{t},{:.4}", a.to_degrees()));
    write_lines(
        &args.out,
        std::iter::once("t_s,angle_deg".to_string()).chain(rows),
    )?;
    println!("hinge axis in A: {}", fmt_axis(&axes.axis_in_a));
    println!("hinge axis in B: {}", fmt_axis(&axes.axis_in_b));
    let max = theta.iter().copied().fold(f64::MIN, f64::max).to_degrees();
    let min = theta.iter().copied().fold(f64::MAX, f64::min).to_degrees();
    println!(
        "angle zero at t = {} s ({}), range {min:.1}° to {max:.1}°; wrote {n} rows to {}",
        aligned.t_secs[zero],
        if zero > 0 {
            "end of the first still period"
        } else {
            "first sample: no still period found"
        },
        args.out.display()
    );
    Ok(())
}

/// `--causal`: the axis from the data up to each instant; rows before it is ready have an
/// empty angle. `batch` is the whole-file estimate, printed for comparison.
fn run_causal(
    args: &Args,
    aligned: &Aligned,
    sample_period_secs: f64,
    what: &str,
    batch: &HingeAxes,
) -> anyhow::Result<()> {
    let n = aligned.t_secs.len();
    let mut acc = RelativeAxisAccumulator::new();
    let mut current: Option<(HingeAxes, Quat)> = None;
    let mut ready_at = None;
    let mut rows = Vec::with_capacity(n + 1);
    rows.push("t_s,angle_deg,axis_ready".to_string());
    for k in 0..n {
        acc.push(&aligned.world_from_a[k], &aligned.world_from_b[k]);
        if let Ok(est) = acc.estimate() {
            current = Some(match current {
                // Keep the sign continuous with the previous estimate.
                Some((prev, reference)) => {
                    let est = if est.axis_in_a.dot(&prev.axis_in_a) < 0.0 {
                        flipped(&est)
                    } else {
                        est
                    };
                    (est, reference)
                }
                None => {
                    // First ready: the zero and the sign from the data seen so far.
                    let zero = zero_index(aligned, k + 1, sample_period_secs);
                    let seen = angles(aligned, zero, &est.axis_in_a, k + 1);
                    let est = if larger_excursion_negative(&seen) {
                        flipped(&est)
                    } else {
                        est
                    };
                    ready_at = Some(k);
                    (est, a_from_b(aligned, zero))
                }
            });
        }
        let t = aligned.t_secs[k];
        match &current {
            Some((axes, reference)) => {
                let a = hinge_angle_rad(&a_from_b(aligned, k), reference, &axes.axis_in_a);
                if a.is_finite() {
                    rows.push(format!("{t},{:.4},1", a.to_degrees()));
                } else {
                    rows.push(format!("{t},,0"));
                }
            }
            None => rows.push(format!("{t},,0")),
        }
    }
    let (Some(ready), Some((axes, _))) = (ready_at, current) else {
        // Unreachable in practice (the batch estimate succeeded on the same data), but never
        // a success message over no estimate.
        anyhow::bail!(
            "{what}: the online axis never became ready: bend and straighten the joint a few \
             times"
        );
    };
    write_lines(&args.out, rows)?;
    println!("hinge axis in A: {}", fmt_axis(&axes.axis_in_a));
    println!("hinge axis in B: {}", fmt_axis(&axes.axis_in_b));
    println!(
        "online axis ready at t = {} s (row {}); final online axis {:.2}° from the batch \
         estimate; wrote {n} rows to {}",
        aligned.t_secs[ready],
        ready + 2,
        angle_between_deg(&axes.axis_in_a, &batch.axis_in_a)
            .min(angle_between_deg(&axes.axis_in_a, &-batch.axis_in_a)),
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Aligned data whose gyros are still (`true`) or moving by the pattern, 0.1 s apart.
    fn pattern(still: &[bool]) -> Aligned {
        let rate = |s: &bool| if *s { Vec3::zeros() } else { Vec3::x() };
        Aligned {
            t_secs: (0..still.len()).map(|k| k as f64 * 0.1).collect(),
            world_from_a: vec![Quat::identity(); still.len()],
            world_from_b: vec![Quat::identity(); still.len()],
            omega_a: still.iter().map(rate).collect(),
            omega_b: still.iter().map(rate).collect(),
        }
    }

    #[test]
    fn the_zero_is_the_end_of_the_first_still_period_or_the_start() {
        let (s, m) = (true, false);
        // 0.5 s still needs 5 samples at 0.1 s.
        let moving_still_moving = pattern(&[m, m, s, s, s, s, s, s, m, m, s, s, s, s, s, s, s]);
        assert_eq!(zero_index(&moving_still_moving, 17, 0.1), 7);
        // Only what is before `upto` counts (the causal form): still so far, the last sample.
        assert_eq!(zero_index(&moving_still_moving, 7, 0.1), 6);
        assert_eq!(zero_index(&moving_still_moving, 6, 0.1), 0);
        // Too short a pause is not a still period; one at the very end is.
        let short = pattern(&[m, s, s, s, m, m, s, s, s, s, s]);
        assert_eq!(zero_index(&short, 11, 0.1), 10);
        assert_eq!(zero_index(&pattern(&[m, s, s, s, m]), 5, 0.1), 0);
        // B moving alone is not still.
        let mut b_moves = pattern(&[s; 8]);
        b_moves.omega_b[3] = Vec3::y();
        assert_eq!(zero_index(&b_moves, 8, 0.1), 0);
    }

    #[test]
    fn the_larger_excursion_decides_the_sign() {
        assert!(!larger_excursion_negative(&[0.0, 0.5, -0.2]));
        assert!(larger_excursion_negative(&[0.0, 0.2, -0.5]));
        assert!(!larger_excursion_negative(&[]));
    }
}
