//! Exports of solved frames: CSV, OpenSim motion (`.mot`), OpenSense orientations (`.sto`)
//! and BVH. `docs/EXPORTS.md` defines every column of every format.
//!
//! Every export is written on one uniform time grid ([`on_grid`]): `t_k = t_0 + k·dt` from
//! the first frame to the last, `dt` the stream's period inferred from the frames. A hole in
//! the solved frames (a total outage) is filled with the last frame before it, marked
//! invalid, so the rows keep real time. A segment is *invalid* in a slot when the solved
//! frame had a gap for it (`BodyFrame::gaps`: its board was late or silent, its last
//! orientation held) or when the slot is a filled hole.
//!
//! Held values are presented as data for at most [`MAX_HOLD_SECS`] (0.5 s). Past it, every
//! value that depends on a segment held longer is not written as a number: pelvis values
//! (its orientation, the waist position, the model's pelvis coordinates) depend on the
//! pelvis; trunk values (waist joint, trunk angles, torso orientation, shoulder positions)
//! on the pelvis and the torso; an arm's joint and clinical angles on the torso and both of
//! that arm's segments; its segment orientations, elbow and wrist positions on the whole
//! chain from the pelvis to its forearm.
//!
//! - **CSV** (`.csv`): `time_s`, the eleven joint variables (`…_rad`), the clinical angles
//!   (`…_deg`, see [`clinical_angles_full`]), the waist, shoulder, elbow and wrist centres
//!   (`…_m`, world ENU, pelvis origin at the world origin), every segment's orientation
//!   (`world_from_<segment>_w/x/y/z`, scalar first), then `valid` (1 when every segment is
//!   valid, else 0) and one `valid_<segment>` per segment. A value past the hold limit is
//!   an empty cell (read as missing by pandas and most CSV readers).
//! - **`.mot`**: OpenSim's motion file of the Rajagopal 2015 model's upper-body coordinates
//!   in degrees ([`opensim`]), `time` and those sixteen columns only, so that OpenSim plays
//!   it on that model. A value past the hold limit is `NaN`: OpenSim's `Storage` reads a
//!   `version=2` `.mot` with its table reader, which takes `NaN` (any non-number) as a
//!   missing value; its legacy reader for `version=1` files would stop at it, hence the
//!   version.
//! - **`_joints.mot`** (a name ending so): the same file format with ubk's own joint
//!   variables in degrees, the clinical angles and the validity columns.
//! - **`.sto`**: OpenSense's orientation file, each sensor's orientation in OpenSim's
//!   ground (see the `orientations` module): IMUPlacer and IMUInverseKinematicsTool run on it.
//!   OpenSense has no missing value, so rows past the hold limit are left out.
//! - **BVH** (`.bvh`): the model's hierarchy (pelvis root → torso → upper arms → forearms,
//!   with the wrists as end sites), offsets in centimetres, Y up (BVH's usual frame: x =
//!   east, y = up, z = −north), rotation channels `Zrotation Xrotation Yrotation`. One
//!   motion frame per grid slot and `Frame Time` the grid step, so a take with an outage
//!   plays at real speed. BVH has no missing value: an invalid segment keeps its held pose,
//!   however long (the CSV export of the same take says where).
//!
//! [`export_file`] never destroys a file: it writes a temporary file in the destination's
//! directory and renames it over the destination only once complete; on any error the
//! destination is left as it was. No frames is an error ([`ExportError::NoFrames`]) and
//! creates no file. Every writer takes a progress callback (fraction done, 0–1) for long
//! exports.

mod atomic;
mod bvh;
mod csv;
mod grid;
mod hold;
#[cfg(test)]
mod interop_tests;
mod mot;
pub mod opensim;
mod orientations;
mod stream;
#[cfg(test)]
mod tests;
mod text;

pub use bvh::euler_zxy_deg;
pub use grid::{
    FALLBACK_PERIOD_SECS, Grid, GridFrame, GridPlan, MAX_FILL_SECS, SlotInfo, Slotter, on_grid,
};
pub use hold::MAX_HOLD_SECS;
pub use stream::ExportStream;
use stream::SlotWriter;

use crate::pipeline::BodyFrame;
use std::io::Write;
use std::path::{Path, PathBuf};
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_core::types::{Quat, Vec3};

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    /// Creating, writing or renaming a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// Writing to a caller's writer failed (no file known).
    #[error("writing the export: {0}")]
    Write(#[from] std::io::Error),
    /// The file name has no known extension.
    #[error("unknown export format for {0} (use .csv, .mot, _joints.mot, .sto or .bvh)")]
    UnknownFormat(String),
    /// Nothing to export (no frame, or none with a finite time).
    #[error(
        "no frames to export: nothing was solved (did the recording have samples from the boards?)"
    )]
    NoFrames,
    /// An OpenSense `.sto` would have no row: no instant where every sensor that has data
    /// somewhere in the take has it within the hold limit.
    #[error(
        "no instant where every sensor with data has it within the {MAX_HOLD_SECS} s hold limit: an orientation file would be empty (export a CSV to see each segment's valid_* column)"
    )]
    NoValidRows,
    /// The solved frames have more holes than an export fills ([`MAX_FILL_SECS`]).
    #[error(
        "the solved frames have {filled_secs:.0} s of holes (the longest {longest_secs:.0} s, at t = {at_secs:.1} s), more than the {MAX_FILL_SECS:.0} s an export fills: were the boards off while recording?"
    )]
    TooManyHoles {
        /// Seconds of the grid with no solved frame.
        filled_secs: f64,
        /// The longest interval between two frames, seconds.
        longest_secs: f64,
        /// Where it starts, seconds.
        at_secs: f64,
    },
}

/// An export format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ExportFormat {
    /// Comma-separated values (`.csv`).
    Csv,
    /// OpenSim motion of the Rajagopal 2015 model's coordinates (`.mot`).
    Mot,
    /// OpenSim motion of ubk's own joint variables (a name ending `_joints.mot`).
    JointsMot,
    /// OpenSense orientations (`.sto`).
    Sto,
    /// Biovision hierarchy (`.bvh`).
    Bvh,
}

impl ExportFormat {
    /// The format named by `path`'s extension (any case); a `.mot` whose name ends
    /// `_joints.mot` is [`ExportFormat::JointsMot`].
    pub fn from_path(path: &Path) -> Result<Self, ExportError> {
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("csv") => Ok(Self::Csv),
            Some("mot") if name.ends_with("_joints.mot") => Ok(Self::JointsMot),
            Some("mot") => Ok(Self::Mot),
            Some("sto") => Ok(Self::Sto),
            Some("bvh") => Ok(Self::Bvh),
            _ => Err(ExportError::UnknownFormat(path.display().to_string())),
        }
    }

    /// Written frame by frame as a take is solved ([`ExportStream`]): every format but the
    /// OpenSense `.sto`, which picks its columns and rows from the whole take first.
    pub fn streams(self) -> bool {
        !matches!(self, Self::Sto)
    }
}

/// Writes `frames` to `path` in the format of its extension, atomically (see the module
/// docs): on any error an existing `path` is left as it was, and nothing is created.
pub fn export_file(
    path: &Path,
    frames: &[BodyFrame],
    model: &BodyModel,
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    let format = ExportFormat::from_path(path)?;
    // Before anything is created: no frames, too many holes.
    let grid = on_grid(frames)?;
    atomic::write_atomically(path, |out| match SlotWriter::of(format, model) {
        Some(writer) => writer.write_grid(out, &grid, progress),
        None => orientations::write(out, &grid, model, progress),
    })
}

/// Writes the CSV export of `frames` (on their grid, see the module docs) to `out`.
pub fn write_csv(
    out: &mut dyn Write,
    frames: &[BodyFrame],
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    SlotWriter::Csv(Default::default()).write_grid(out, &on_grid(frames)?, progress)
}

/// Writes the OpenSim `.mot` export of `frames` (the Rajagopal 2015 model's coordinates, on
/// their grid, see the module docs) to `out`.
pub fn write_mot(
    out: &mut dyn Write,
    frames: &[BodyFrame],
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    SlotWriter::Mot(Default::default()).write_grid(out, &on_grid(frames)?, progress)
}

/// Writes the `_joints.mot` export of `frames` (ubk's joint variables, on their grid, see the
/// module docs) to `out`.
pub fn write_joints_mot(
    out: &mut dyn Write,
    frames: &[BodyFrame],
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    SlotWriter::JointsMot.write_grid(out, &on_grid(frames)?, progress)
}

/// Writes the OpenSense orientation `.sto` export of `frames` (on their grid, see the module
/// docs), each sensor's orientation derived through `model`'s mounts, to `out`.
pub fn write_sto(
    out: &mut dyn Write,
    frames: &[BodyFrame],
    model: &BodyModel,
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    orientations::write(out, &on_grid(frames)?, model, progress)
}

/// Writes the BVH export of `frames` (on their grid, see the module docs) to `out`.
pub fn write_bvh(
    out: &mut dyn Write,
    frames: &[BodyFrame],
    model: &BodyModel,
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    SlotWriter::Bvh(model).write_grid(out, &on_grid(frames)?, progress)
}

/// The joint variables' column names, in
/// [`ubk_core::kinematics::JointVariables::to_array`] order.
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

/// The components `(w, x, y, z)` of `q`, or of `−q` (the same rotation) when that is nearer
/// `last`, the previous row's: a column's sign does not flip from one row to the next.
/// Updates `last`.
fn continuous_wxyz(q: &Quat, last: &mut Option<Quat>) -> [f64; 4] {
    let q = match last {
        Some(p) if p.coords.dot(&q.coords) < 0.0 => Quat::new_unchecked(-q.into_inner()),
        _ => *q,
    };
    *last = Some(q);
    [q.w, q.i, q.j, q.k]
}

/// Calls `progress` every 1024 rows and after the last.
fn report(progress: &mut dyn FnMut(f64), i: usize, n: usize) {
    if i.is_multiple_of(1024) || i + 1 == n {
        progress((i + 1) as f64 / n.max(1) as f64);
    }
}
