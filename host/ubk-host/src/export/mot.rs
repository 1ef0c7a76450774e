//! The OpenSim motion (`.mot`) exports: the Rajagopal 2015 model's coordinates (what drives
//! that model in OpenSim), and ubk's own joint variables (`_joints.mot`).

use super::grid::GridFrame;
use super::hold::{ANGLE_DEPENDS_ON, RAJAGOPAL_DEPENDS_ON, presentable, validity_cells};
use super::opensim::{RAJAGOPAL_COORDINATES, rajagopal_coordinates_rad};
use super::text::Rows;
use super::{CLINICAL_FULL_NAMES, ExportError, JOINT_NAMES, clinical_angles_full};
use std::io::Write;
use ubk_core::model::Segment;

/// Appends `\tvalue` with four decimals, or `\tNaN` when the value is not presentable or not
/// finite (OpenSim's reader for `version=2` files reads it as missing).
fn cell(row: &mut Rows, value: f64, presentable: bool) {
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

/// The Rajagopal coordinates' column names, then the validity columns.
fn rajagopal_columns() -> Vec<String> {
    let mut columns = vec!["time".to_string()];
    columns.extend(RAJAGOPAL_COORDINATES.iter().map(|c| c.to_string()));
    columns.extend(validity_columns());
    columns
}

/// Writes the header of a `.mot` of the Rajagopal 2015 model's upper-body coordinates,
/// degrees (see [`super::opensim`]), for `rows` rows: `time`, the sixteen coordinates, then
/// the validity columns (OpenSim matches a motion's columns to the model's coordinates by
/// name and leaves the others, so the file still plays on the model as it is).
pub(super) fn begin_rajagopal(out: &mut dyn Write, rows: usize) -> Result<(), ExportError> {
    header(out, rows, &rajagopal_columns())
}

/// The rows of the Rajagopal `.mot`: what one row carries to the next, the previous
/// coordinates (angles kept continuous).
#[derive(Debug, Default)]
pub(super) struct RajagopalRows {
    previous: Option<[f64; 16]>,
}

impl RajagopalRows {
    /// Appends `slot`'s row (without its newline).
    pub(super) fn row(&mut self, row: &mut Rows, slot: &GridFrame<'_>) {
        let q =
            rajagopal_coordinates_rad(&slot.frame.pose.world_from_segment, self.previous.as_ref());
        self.previous = Some(q);
        row.fixed(slot.t_secs, 6);
        for (v, depends_on) in q.into_iter().zip(RAJAGOPAL_DEPENDS_ON) {
            cell(row, v.to_degrees(), presentable(slot, depends_on));
        }
        validity_cells(row, slot, b'\t');
    }
}

/// Writes the header of a `.mot` of ubk's own joint variables (see the [module
/// docs](super)), for `rows` rows.
pub(super) fn begin_joints(out: &mut dyn Write, rows: usize) -> Result<(), ExportError> {
    let mut columns = vec!["time".to_string()];
    columns.extend(JOINT_NAMES.iter().map(|n| n.to_string()));
    columns.extend(
        CLINICAL_FULL_NAMES
            .iter()
            .map(|n| n.trim_end_matches("_deg").to_string()),
    );
    columns.extend(validity_columns());
    header(out, rows, &columns)
}

/// Appends `slot`'s row of the joints `.mot` (without its newline).
pub(super) fn joints_row(row: &mut Rows, slot: &GridFrame<'_>) {
    let f = slot.frame;
    row.fixed(slot.t_secs, 6);
    let shown = ANGLE_DEPENDS_ON.map(|d| presentable(slot, d));
    for (v, shown) in f.joints.to_array().into_iter().zip(shown) {
        cell(row, v.to_degrees(), shown);
    }
    for (v, shown) in clinical_angles_full(f).into_iter().zip(shown) {
        cell(row, v, shown);
    }
    validity_cells(row, slot, b'\t');
}
