//! The OpenSense orientation export (`.sto`): each sensor's orientation in OpenSim's ground,
//! the file OpenSim's IMUPlacer and IMUInverseKinematicsTool read.
//!
//! A solved frame carries segment orientations, not sensor readings, so each cell is derived
//! through the body model's mounts: `ground_from_sensor = ground_from_world ·
//! world_from_segment · segment_from_sensor` (what a perfect sensor would read on the solved
//! pose; the IK's residuals are not in it). `ground_from_world` is
//! [`super::opensim::ground_from_world`]; only the ground frame changes, a sensor's own axes
//! stay its own (IMUPlacer measures each sensor's offset to its body from the first row).
//!
//! OpenSense has no missing value: a sensor column is written only if that sensor's
//! orientation is valid somewhere in the take, and a row only where every written column's
//! value is presentable (held at most [`super::MAX_HOLD_SECS`]); the rows keep their grid
//! times, so a dropped stretch shows as a jump in `time`.

use super::grid::Grid;
use super::hold::{orientation_depends_on, presentable};
use super::opensim::ground_from_world;
use super::text::Rows;
use super::{ExportError, continuous_wxyz, report};
use crate::sto::default_sto_column;
use std::io::Write;
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::Quat;

/// Writes `grid` as an OpenSense orientation `.sto` (see the module docs), the sensor
/// orientations derived through `model`'s mounts.
pub(super) fn write(
    out: &mut dyn Write,
    grid: &Grid<'_>,
    model: &BodyModel,
    progress: &mut dyn FnMut(f64),
) -> Result<(), ExportError> {
    let columns: Vec<Segment> = Segment::ALL
        .into_iter()
        .filter(|s| {
            grid.slots
                .iter()
                .any(|slot| presentable(slot, orientation_depends_on(*s)))
        })
        .collect();
    let rows: Vec<usize> = (0..grid.slots.len())
        .filter(|k| {
            let slot = &grid.slots[*k];
            columns
                .iter()
                .all(|s| presentable(slot, orientation_depends_on(*s)))
        })
        .collect();
    if columns.is_empty() || rows.is_empty() {
        return Err(ExportError::NoValidRows);
    }
    writeln!(out, "DataRate={:.6}", 1.0 / grid.dt_secs)?;
    writeln!(out, "DataType=Quaternion")?;
    writeln!(out, "version=3")?;
    writeln!(out, "OpenSimVersion=4.1")?;
    writeln!(out, "endheader")?;
    let mut names = vec!["time"];
    names.extend(columns.iter().map(|s| default_sto_column(*s)));
    writeln!(out, "{}", names.join("\t"))?;
    let ground = ground_from_world();
    let mut last: SegmentMap<Option<Quat>> = SegmentMap::splat(None);
    let mut row = Rows::new();
    for (i, k) in rows.iter().enumerate() {
        let slot = &grid.slots[*k];
        let world_from_sensor = slot.frame.pose.world_from_sensor(model);
        row.fixed(slot.t_secs, 6);
        for s in &columns {
            let wxyz = continuous_wxyz(&(ground * world_from_sensor[*s]), &mut last[*s]);
            for (part, separator) in wxyz.into_iter().zip([b'\t', b',', b',', b',']) {
                row.byte(separator);
                row.fixed(part, 9);
            }
        }
        row.end_row(out)?;
        report(progress, i, rows.len());
    }
    row.flush(out)?;
    Ok(())
}
