//! Exports of solved frames: CSV, OpenSim motion (`.mot`) and BVH.
//!
//! Every writer takes a progress callback (fraction done, 0–1) for long exports.
//!
//! - **CSV**: `time`, the eleven joint variables (rad: waist and shoulder rotation vectors,
//!   elbow angles), clinical angles in degrees (see [`clinical_angles_full`]), and the shoulder,
//!   elbow and wrist positions of both arms (m, world ENU).
//! - **`.mot`**: OpenSim's motion file (header, `endheader`, tab-separated columns, angles in
//!   degrees): the joint variables in degrees and the clinical angles.
//! - **BVH**: the model's hierarchy (pelvis root → torso → upper arms → forearms, with the
//!   wrists as end sites), offsets in centimetres, Y up (BVH's usual frame: x = east,
//!   y = up, z = −north), rotation channels `Zrotation Xrotation Yrotation`.

use crate::pipeline::BodyFrame;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_core::types::{Mat3, Quat, Vec3};

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    /// An I/O error.
    #[error("export I/O: {0}")]
    Io(#[from] std::io::Error),
    /// The file name has no known extension.
    #[error("unknown export format for {0} (use .csv, .mot or .bvh)")]
    UnknownFormat(String),
    /// Nothing to export.
    #[error("no frames to export")]
    NoFrames,
}

/// An export format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    /// Comma-separated values.
    Csv,
    /// OpenSim motion.
    Mot,
    /// Biovision hierarchy.
    Bvh,
}

impl ExportFormat {
    /// The format named by `path`'s extension.
    pub fn from_path(path: &Path) -> Result<Self, ExportError> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("csv") => Ok(Self::Csv),
            Some("mot") => Ok(Self::Mot),
            Some("bvh") => Ok(Self::Bvh),
            _ => Err(ExportError::UnknownFormat(path.display().to_string())),
        }
    }
}

/// Writes `frames` to `path` in the format of its extension.
pub fn export_file(
    path: &Path,
    frames: &[BodyFrame],
    model: &BodyModel,
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    let format = ExportFormat::from_path(path)?;
    let mut out = BufWriter::new(File::create(path)?);
    match format {
        ExportFormat::Csv => write_csv(&mut out, frames, progress)?,
        ExportFormat::Mot => write_mot(&mut out, frames, progress)?,
        ExportFormat::Bvh => write_bvh(&mut out, frames, model, progress)?,
    }
    out.flush()?;
    Ok(())
}

const JOINT_NAMES: [&str; 11] = [
    "waist_x",
    "waist_y",
    "waist_z",
    "shoulder_r_x",
    "shoulder_r_y",
    "shoulder_r_z",
    "elbow_r",
    "shoulder_l_x",
    "shoulder_l_y",
    "shoulder_l_z",
    "elbow_l",
];

/// Names of [`clinical_angles`], in order (a short summary, e.g. for plots).
pub const CLINICAL_NAMES: [&str; 7] = [
    "trunk_flexion_deg",
    "trunk_lateral_bend_deg",
    "trunk_rotation_deg",
    "shoulder_elevation_r_deg",
    "elbow_flexion_r_deg",
    "shoulder_elevation_l_deg",
    "elbow_flexion_l_deg",
];

/// Names of [`clinical_angles_full`], in order (the CSV and `.mot` columns).
pub const CLINICAL_FULL_NAMES: [&str; 11] = [
    "trunk_flexion_deg",
    "trunk_lateral_bending_deg",
    "trunk_axial_rotation_deg",
    "shoulder_flexion_r_deg",
    "shoulder_abduction_r_deg",
    "shoulder_internal_rotation_r_deg",
    "elbow_flexion_r_deg",
    "shoulder_flexion_l_deg",
    "shoulder_abduction_l_deg",
    "shoulder_internal_rotation_l_deg",
    "elbow_flexion_l_deg",
];

/// Every clinical angle of one frame, degrees, from ubk-core's [`ubk_core::clinical`]
/// (trunk Y-X′-Z″ relative to the pelvis; shoulder flexion, abduction, internal rotation
/// Y-X′-Z″ relative to the torso; elbow flexion), in [`CLINICAL_FULL_NAMES`] order.
pub fn clinical_angles_full(frame: &BodyFrame) -> [f64; 11] {
    let c = ubk_core::clinical::clinical_angles(&frame.joints);
    let sh = |side: Side| {
        let a = c.shoulder[side];
        [
            a.flexion_rad,
            a.abduction_rad,
            a.internal_rotation_rad,
            c.elbow_flexion_rad[side],
        ]
    };
    let [rf, ra, rr, re] = sh(Side::Right);
    let [lf, la, lr, le] = sh(Side::Left);
    [
        c.trunk.flexion_rad,
        c.trunk.lateral_bending_rad,
        c.trunk.axial_rotation_rad,
        rf,
        ra,
        rr,
        re,
        lf,
        la,
        lr,
        le,
    ]
    .map(f64::to_degrees)
}

/// A summary of the clinical angles of one frame, degrees: trunk flexion (forward +),
/// lateral bending (to the left +) and axial rotation (to the left +) of the torso relative
/// to the pelvis (ubk-core's [`ubk_core::clinical::trunk_angles`]); each shoulder's
/// elevation (the angle between the upper arm and the torso's downward axis, 0 hanging, 90
/// horizontal, whatever the plane); each elbow's flexion.
pub fn clinical_angles(frame: &BodyFrame) -> [f64; 7] {
    let trunk = ubk_core::clinical::trunk_angles(&frame.joints.waist);
    let elevation = |side: Side| {
        let torso = frame.pose.world_from_segment[Segment::Torso];
        let upper = frame.pose.world_from_segment[side.upper_arm()];
        let arm_in_torso = (torso.inverse() * upper) * (-Vec3::z());
        arm_in_torso
            .dot(&-Vec3::z())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees()
    };
    [
        trunk.flexion_rad.to_degrees(),
        trunk.lateral_bending_rad.to_degrees(),
        trunk.axial_rotation_rad.to_degrees(),
        elevation(Side::Right),
        frame.joints.elbow_rad.right.to_degrees(),
        elevation(Side::Left),
        frame.joints.elbow_rad.left.to_degrees(),
    ]
}

fn report(progress: &mut dyn FnMut(f64), i: usize, n: usize) {
    if i.is_multiple_of(1024) || i + 1 == n {
        progress((i + 1) as f64 / n.max(1) as f64);
    }
}

/// Writes the CSV export.
pub fn write_csv(
    out: &mut dyn Write,
    frames: &[BodyFrame],
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    let mut header = vec!["time".to_string()];
    header.extend(JOINT_NAMES.iter().map(|n| format!("{n}_rad")));
    header.extend(CLINICAL_FULL_NAMES.iter().map(|n| n.to_string()));
    for point in ["shoulder", "elbow", "wrist"] {
        for side in ["r", "l"] {
            for axis in ["x", "y", "z"] {
                header.push(format!("{point}_{side}_{axis}_m"));
            }
        }
    }
    writeln!(out, "{}", header.join(","))?;
    for (i, f) in frames.iter().enumerate() {
        let mut row = format!("{:.6}", f.t_secs);
        for v in f.joints.to_array() {
            row.push_str(&format!(",{v:.6}"));
        }
        for v in clinical_angles_full(f) {
            row.push_str(&format!(",{v:.3}"));
        }
        for points in [
            &f.pose.shoulder_in_world_m,
            &f.pose.elbow_in_world_m,
            &f.pose.wrist_in_world_m,
        ] {
            for p in [points.right, points.left] {
                row.push_str(&format!(",{:.5},{:.5},{:.5}", p.x, p.y, p.z));
            }
        }
        writeln!(out, "{row}")?;
        report(progress, i, frames.len());
    }
    Ok(())
}

/// Writes the OpenSim `.mot` export.
pub fn write_mot(
    out: &mut dyn Write,
    frames: &[BodyFrame],
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    let columns = 1 + JOINT_NAMES.len() + CLINICAL_FULL_NAMES.len();
    writeln!(out, "ubk")?;
    writeln!(out, "version=1")?;
    writeln!(out, "nRows={}", frames.len())?;
    writeln!(out, "nColumns={columns}")?;
    writeln!(out, "inDegrees=yes")?;
    writeln!(out, "endheader")?;
    let mut header = vec!["time".to_string()];
    header.extend(JOINT_NAMES.iter().map(|n| n.to_string()));
    header.extend(
        CLINICAL_FULL_NAMES
            .iter()
            .map(|n| n.trim_end_matches("_deg").to_string()),
    );
    writeln!(out, "{}", header.join("\t"))?;
    for (i, f) in frames.iter().enumerate() {
        let mut row = format!("{:.6}", f.t_secs);
        for v in f.joints.to_array() {
            row.push_str(&format!("\t{:.4}", v.to_degrees()));
        }
        for v in clinical_angles_full(f) {
            row.push_str(&format!("\t{v:.4}"));
        }
        writeln!(out, "{row}")?;
        report(progress, i, frames.len());
    }
    Ok(())
}

/// ENU (z up) to BVH's y-up frame: x stays, y = up, z = −north.
fn to_bvh(v: &Vec3) -> Vec3 {
    Vec3::new(v.x, v.z, -v.y)
}

fn bvh_axes() -> Mat3 {
    Mat3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0)
}

/// Z-X-Y Euler angles (degrees) of `r` = Rz(a)·Rx(b)·Ry(c), BVH's `Zrotation Xrotation
/// Yrotation` order.
pub fn euler_zxy_deg(r: &Mat3) -> [f64; 3] {
    let b = r[(2, 1)].clamp(-1.0, 1.0).asin();
    let a = (-r[(0, 1)]).atan2(r[(1, 1)]);
    let c = (-r[(2, 0)]).atan2(r[(2, 2)]);
    [a.to_degrees(), b.to_degrees(), c.to_degrees()]
}

fn rot_bvh(q: &Quat) -> Mat3 {
    let p = bvh_axes();
    p * q.to_rotation_matrix().matrix() * p.transpose()
}

/// Writes the BVH export.
pub fn write_bvh(
    out: &mut dyn Write,
    frames: &[BodyFrame],
    model: &BodyModel,
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    if frames.is_empty() {
        return Err(ExportError::NoFrames);
    }
    let cm = |v: &Vec3| {
        let b = to_bvh(v) * 100.0;
        format!("{:.4} {:.4} {:.4}", b.x, b.y, b.z)
    };
    let rot = "CHANNELS 3 Zrotation Xrotation Yrotation";
    writeln!(out, "HIERARCHY")?;
    writeln!(out, "ROOT pelvis")?;
    writeln!(out, "{{")?;
    writeln!(out, "\tOFFSET 0.0000 0.0000 0.0000")?;
    writeln!(
        out,
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
    )?;
    writeln!(out, "\tJOINT torso")?;
    writeln!(out, "\t{{")?;
    writeln!(out, "\t\tOFFSET {}", cm(&model.waist_in_pelvis_m))?;
    writeln!(out, "\t\t{rot}")?;
    for side in Side::ALL {
        let arm = &model.arms[side];
        writeln!(out, "\t\tJOINT {}", side.upper_arm().name())?;
        writeln!(out, "\t\t{{")?;
        writeln!(out, "\t\t\tOFFSET {}", cm(&arm.shoulder_in_torso_m))?;
        writeln!(out, "\t\t\t{rot}")?;
        writeln!(out, "\t\t\tJOINT {}", side.forearm().name())?;
        writeln!(out, "\t\t\t{{")?;
        writeln!(out, "\t\t\t\tOFFSET {}", cm(&arm.elbow_in_upper_arm_m))?;
        writeln!(out, "\t\t\t\t{rot}")?;
        writeln!(out, "\t\t\t\tEnd Site")?;
        writeln!(out, "\t\t\t\t{{")?;
        writeln!(out, "\t\t\t\t\tOFFSET {}", cm(&arm.wrist_in_forearm_m))?;
        writeln!(out, "\t\t\t\t}}")?;
        writeln!(out, "\t\t\t}}")?;
        writeln!(out, "\t\t}}")?;
    }
    writeln!(out, "\t}}")?;
    writeln!(out, "}}")?;
    writeln!(out, "MOTION")?;
    writeln!(out, "Frames: {}", frames.len())?;
    let frame_time = if frames.len() > 1 {
        ((frames[frames.len() - 1].t_secs - frames[0].t_secs) / (frames.len() - 1) as f64).max(1e-4)
    } else {
        0.005
    };
    writeln!(out, "Frame Time: {frame_time:.6}")?;
    let order = [
        (None, Segment::Pelvis),
        (Some(Segment::Pelvis), Segment::Torso),
        (Some(Segment::Torso), Segment::UpperArmR),
        (Some(Segment::UpperArmR), Segment::ForearmR),
        (Some(Segment::Torso), Segment::UpperArmL),
        (Some(Segment::UpperArmL), Segment::ForearmL),
    ];
    for (i, f) in frames.iter().enumerate() {
        let w = &f.pose.world_from_segment;
        let mut row = String::from("0.0000 0.0000 0.0000");
        for (parent, child) in order {
            let local = match parent {
                None => w[child],
                Some(p) => w[p].inverse() * w[child],
            };
            let [a, b, c] = euler_zxy_deg(&rot_bvh(&local));
            row.push_str(&format!(" {a:.4} {b:.4} {c:.4}"));
        }
        writeln!(out, "{row}")?;
        report(progress, i, frames.len());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_core::so3;

    #[test]
    fn zxy_euler_round_trip() {
        let (a, b, c) = (0.3_f64, -0.4_f64, 1.1_f64);
        let r = so3::exp(&Vec3::new(0.0, 0.0, a)).into_inner()
            * so3::exp(&Vec3::new(b, 0.0, 0.0)).into_inner()
            * so3::exp(&Vec3::new(0.0, c, 0.0)).into_inner();
        let e = euler_zxy_deg(&r);
        assert!((e[0] - a.to_degrees()).abs() < 1e-9);
        assert!((e[1] - b.to_degrees()).abs() < 1e-9);
        assert!((e[2] - c.to_degrees()).abs() < 1e-9);
    }
}
