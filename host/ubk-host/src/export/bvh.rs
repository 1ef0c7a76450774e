//! The BVH export.

use super::ExportError;
use super::grid::{GridFrame, GridPlan};
use super::text::Rows;
use std::io::Write;
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_core::types::{Mat3, Quat, Vec3};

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

/// Writes the BVH hierarchy of `model` and the motion header (see the [module
/// docs](super)): one motion frame per slot of `plan`, `Frame Time` its step.
pub(super) fn begin(
    out: &mut dyn Write,
    plan: &GridPlan,
    model: &BodyModel,
) -> Result<(), ExportError> {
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
    writeln!(out, "Frames: {}", plan.slots)?;
    writeln!(out, "Frame Time: {:.6}", plan.dt_secs)?;
    Ok(())
}

/// Appends `slot`'s motion frame (without its newline).
pub(super) fn row(row: &mut Rows, slot: &GridFrame<'_>) {
    let order = [
        (None, Segment::Pelvis),
        (Some(Segment::Pelvis), Segment::Torso),
        (Some(Segment::Torso), Segment::UpperArmR),
        (Some(Segment::UpperArmR), Segment::ForearmR),
        (Some(Segment::Torso), Segment::UpperArmL),
        (Some(Segment::UpperArmL), Segment::ForearmL),
    ];
    let w = &slot.frame.pose.world_from_segment;
    // The root's position: the pelvis stays at the origin.
    row.text("0.0000 0.0000 0.0000");
    for (parent, child) in order {
        let local = match parent {
            None => w[child],
            Some(p) => w[p].inverse() * w[child],
        };
        for angle in euler_zxy_deg(&rot_bvh(&local)) {
            row.byte(b' ');
            row.fixed(angle, 4);
        }
    }
}
