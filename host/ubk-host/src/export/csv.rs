//! The CSV export: every value ubk solves, one column each, the unit in every name.

use super::grid::GridFrame;
use super::hold::{ANGLE_MASKS, Point, Presentable, orientation_depends_on, validity_cells};
use super::text::Rows;
use super::{CLINICAL_FULL_NAMES, ExportError, JOINT_NAMES, clinical_angles_full, continuous_wxyz};
use std::io::Write;
use ubk_core::kinematics::BodyPose;
use ubk_core::model::{Segment, SegmentMap, Side};
use ubk_core::types::{Quat, Vec3};

/// Appends `,value` with `decimals`, or `,` (an empty cell, read as missing) when the value
/// is not presentable or not finite. Always inlined: every caller passes constant
/// decimals, which [`Rows::fixed`] dispatches on.
#[inline(always)]
fn cell(row: &mut Rows, value: f64, decimals: usize, presentable: bool) {
    if presentable && value.is_finite() {
        row.separated_fixed(b',', value, decimals);
    } else {
        row.byte(b',');
    }
}

/// The column names, in order (see `docs/EXPORTS.md`).
pub(super) fn header() -> Vec<String> {
    let mut header = vec!["time_s".to_string()];
    header.extend(JOINT_NAMES.iter().map(|n| format!("{n}_rad")));
    header.extend(CLINICAL_FULL_NAMES.iter().map(|n| n.to_string()));
    for axis in ["x", "y", "z"] {
        header.push(format!("{}_{axis}_m", Point::Waist.name()));
    }
    for point in Point::SIDED {
        for side in ["r", "l"] {
            for axis in ["x", "y", "z"] {
                header.push(format!("{}_{side}_{axis}_m", point.name()));
            }
        }
    }
    for s in Segment::ALL {
        for part in ["w", "x", "y", "z"] {
            header.push(format!("world_from_{}_{part}", s.name()));
        }
    }
    header.push("valid".to_string());
    header.extend(Segment::ALL.iter().map(|s| format!("valid_{}", s.name())));
    header.extend([
        "arm_residual_r_rad".to_string(),
        "arm_residual_l_rad".to_string(),
    ]);
    for joint in crate::confidence::JOINT_NAMES {
        header.push(format!("confidence_{joint}"));
        header.push(format!("sigma_{joint}_rad"));
    }
    header
}

/// Appends the three cells of a position.
#[inline(always)]
fn position(row: &mut Rows, p: &Vec3, presentable: bool) {
    for v in [p.x, p.y, p.z] {
        cell(row, v, 5, presentable);
    }
}

/// Where `point` of `side` is in `pose` (the waist, on the midline, whatever the side).
fn point_in_world_m(pose: &BodyPose, point: Point, side: Side) -> Vec3 {
    match point {
        Point::Waist => pose.waist_in_world_m,
        Point::Shoulder => pose.shoulder_in_world_m[side],
        Point::Elbow => pose.elbow_in_world_m[side],
        Point::Wrist => pose.wrist_in_world_m[side],
    }
}

/// Appends the arm residuals and every joint's confidence and σ. A slot filled over a hole
/// holds a frame that was not measured there: its joints are unknown.
fn quality_cells(row: &mut Rows, slot: &GridFrame<'_>) {
    let q = if slot.filled {
        crate::confidence::FrameQuality::default()
    } else {
        slot.frame.quality
    };
    for r in [q.arm_residual_rad.right, q.arm_residual_rad.left] {
        cell(row, r, 6, true);
    }
    for j in q.joints() {
        cell(row, j.confidence, 4, true);
        cell(row, j.sigma_rad, 6, true);
    }
}

/// Writes the column line.
pub(super) fn begin(out: &mut dyn Write) -> Result<(), ExportError> {
    writeln!(out, "{}", header().join(","))?;
    Ok(())
}

/// The CSV rows (see the [module docs](super)): what one row carries to the next, each
/// orientation's sign (kept continuous).
#[derive(Debug, Default)]
pub(super) struct CsvRows {
    last_quat: SegmentMap<Option<Quat>>,
}

impl CsvRows {
    /// Appends `slot`'s row (without its newline).
    pub(super) fn row(&mut self, row: &mut Rows, slot: &GridFrame<'_>) {
        let f = slot.frame;
        row.fixed(slot.t_secs, 6);
        let ok = Presentable::of(slot);
        let mut shown = [false; 11];
        for (shown, mask) in shown.iter_mut().zip(ANGLE_MASKS) {
            *shown = ok.all_of(mask);
        }
        for (v, shown) in f.joints.to_array().into_iter().zip(shown) {
            cell(row, v, 6, shown);
        }
        for (v, shown) in clinical_angles_full(f).into_iter().zip(shown) {
            cell(row, v, 3, shown);
        }
        let waist_shown = ok.all(Point::Waist.depends_on(Side::Right));
        let waist = point_in_world_m(&f.pose, Point::Waist, Side::Right);
        position(row, &waist, waist_shown);
        for point in Point::SIDED {
            for side in Side::ALL {
                let p = point_in_world_m(&f.pose, point, side);
                position(row, &p, ok.all(point.depends_on(side)));
            }
        }
        for s in Segment::ALL {
            let q = continuous_wxyz(&f.pose.world_from_segment[s], &mut self.last_quat[s]);
            let shown = ok.all(orientation_depends_on(s));
            for v in q {
                cell(row, v, 8, shown);
            }
        }
        validity_cells(row, slot, b',');
        quality_cells(row, slot);
    }
}
