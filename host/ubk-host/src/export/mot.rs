//! The OpenSim motion (`.mot`) exports: the Rajagopal 2015 model's coordinates (what drives
//! that model in OpenSim), and ubk's own joint variables (`_joints.mot`).

use super::grid::Grid;
use super::hold::{ANGLE_DEPENDS_ON, RAJAGOPAL_DEPENDS_ON, presentable, validity_cells};
use super::opensim::{RAJAGOPAL_COORDINATES, rajagopal_coordinates_rad};
use super::text::Rows;
use super::{CLINICAL_FULL_NAMES, ExportError, JOINT_NAMES, clinical_angles_full, report};
use std::io::Write;
use ubk_core::model::Segment;

/// Appends `\tvalue` with four decimals, or `\tNaN` when the value is not presentable or not
/// finite (OpenSim's reader for `version=2` files reads it as missing).
fn cell(row: &mut Rows<'_>, value: f64, presentable: bool) {
    if presentable && value.is_finite() {
        row.byte(b'\t');
        row.fixed(value, 4);
    } else {
        row.text("\tNaN");
    }
}

/// The names of the validity columns ([`validity_cells`]).
fn validity_columns() -> impl Iterator<Item = String> {
    std::iter::once("valid".to_string())
        .chain(Segment::ALL.iter().map(|s| format!("valid_{}", s.name())))
}

/// Writes the header block and the column line.
fn header(out: &mut dyn Write, rows: usize, columns: &[String]) -> Result<(), ExportError> {
    writeln!(out, "ubk")?;
    // Version 2: OpenSim's Storage reads version ≤ 1 with its legacy stream reader, which
    // stops at the first `NaN`; later versions go through its table reader, which takes
    // `NaN` as a missing value.
    writeln!(out, "version=2")?;
    writeln!(out, "nRows={rows}")?;
    writeln!(out, "nColumns={}", columns.len())?;
    writeln!(out, "inDegrees=yes")?;
    writeln!(out, "endheader")?;
    writeln!(out, "{}", columns.join("\t"))?;
    Ok(())
}

/// Writes `grid` as a `.mot` of the Rajagopal 2015 model's upper-body coordinates, degrees
/// (see [`super::opensim`]): `time`, the sixteen coordinates, then the validity columns
/// (OpenSim matches a motion's columns to the model's coordinates by name and leaves the
/// others, so the file still plays on the model as it is).
pub(super) fn write_rajagopal(
    out: &mut dyn Write,
    grid: &Grid<'_>,
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    let mut columns = vec!["time".to_string()];
    columns.extend(RAJAGOPAL_COORDINATES.iter().map(|c| c.to_string()));
    columns.extend(validity_columns());
    let n = grid.slots.len();
    header(out, n, &columns)?;
    let mut row = Rows::new(out);
    let mut previous: Option<[f64; 16]> = None;
    for (i, slot) in grid.slots.iter().enumerate() {
        let q = rajagopal_coordinates_rad(&slot.frame.pose.world_from_segment, previous.as_ref());
        previous = Some(q);
        row.fixed(slot.t_secs, 6);
        for (v, depends_on) in q.into_iter().zip(RAJAGOPAL_DEPENDS_ON) {
            cell(&mut row, v.to_degrees(), presentable(slot, depends_on));
        }
        validity_cells(&mut row, slot, b'\t');
        row.end_row()?;
        report(progress, i, n);
    }
    row.finish()?;
    Ok(())
}

/// Writes `grid` as a `.mot` of ubk's own joint variables (see the [module docs](super)).
pub(super) fn write_joints(
    out: &mut dyn Write,
    grid: &Grid<'_>,
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    let mut columns = vec!["time".to_string()];
    columns.extend(JOINT_NAMES.iter().map(|n| n.to_string()));
    columns.extend(
        CLINICAL_FULL_NAMES
            .iter()
            .map(|n| n.trim_end_matches("_deg").to_string()),
    );
    columns.extend(validity_columns());
    let n = grid.slots.len();
    header(out, n, &columns)?;
    let mut row = Rows::new(out);
    for (i, slot) in grid.slots.iter().enumerate() {
        let f = slot.frame;
        row.fixed(slot.t_secs, 6);
        let shown = ANGLE_DEPENDS_ON.map(|d| presentable(slot, d));
        for (v, shown) in f.joints.to_array().into_iter().zip(shown) {
            cell(&mut row, v.to_degrees(), shown);
        }
        for (v, shown) in clinical_angles_full(f).into_iter().zip(shown) {
            cell(&mut row, v, shown);
        }
        validity_cells(&mut row, slot, b'\t');
        row.end_row()?;
        report(progress, i, n);
    }
    row.finish()?;
    Ok(())
}
