//! The exports written slot by slot: the writer of each format that needs no look at the
//! whole take first (every one but the OpenSense `.sto`, which picks its columns and rows
//! from all slots), driven over a whole grid ([`SlotWriter::write_grid`]) or frame by frame
//! as a take is solved ([`ExportStream`]). Both give the same bytes.

use super::atomic::AtomicFile;
use super::csv::{self, CsvRows};
use super::grid::{Grid, GridFrame, GridPlan, SlotInfo, Slotter};
use super::mot::{self, RajagopalRows};
use super::text::Rows;
use super::{ExportError, ExportFormat, bvh, report};
use crate::pipeline::BodyFrame;
use std::io::Write;
use std::path::Path;
use ubk_core::model::BodyModel;

/// A format written slot by slot, with what its rows carry from one to the next.
#[derive(Debug)]
pub(super) enum SlotWriter<'m> {
    /// CSV.
    Csv(CsvRows),
    /// The Rajagopal `.mot`.
    Mot(RajagopalRows),
    /// The `_joints.mot`.
    JointsMot,
    /// BVH, of this model's hierarchy.
    Bvh(&'m BodyModel),
}

impl<'m> SlotWriter<'m> {
    /// The writer of `format`; `None` for the OpenSense `.sto`.
    pub(super) fn of(format: ExportFormat, model: &'m BodyModel) -> Option<Self> {
        match format {
            ExportFormat::Csv => Some(Self::Csv(CsvRows::default())),
            ExportFormat::Mot => Some(Self::Mot(RajagopalRows::default())),
            ExportFormat::JointsMot => Some(Self::JointsMot),
            ExportFormat::Bvh => Some(Self::Bvh(model)),
            ExportFormat::Sto => None,
        }
    }

    /// Writes what comes before the rows of a grid of `plan`.
    fn begin(&self, out: &mut dyn Write, plan: &GridPlan) -> Result<(), ExportError> {
        match self {
            Self::Csv(_) => csv::begin(out),
            Self::Mot(_) => mot::begin_rajagopal(out, plan.slots),
            Self::JointsMot => mot::begin_joints(out, plan.slots),
            Self::Bvh(model) => bvh::begin(out, plan, model),
        }
    }

    /// Appends `slot`'s row, without its newline.
    fn row(&mut self, rows: &mut Rows, slot: &GridFrame<'_>) {
        match self {
            Self::Csv(csv) => csv.row(rows, slot),
            Self::Mot(mot) => mot.row(rows, slot),
            Self::JointsMot => mot::joints_row(rows, slot),
            Self::Bvh(_) => bvh::row(rows, slot),
        }
    }

    /// Writes `grid` whole to `out`.
    pub(super) fn write_grid(
        mut self,
        out: &mut dyn Write,
        grid: &Grid<'_>,
        progress: &mut dyn FnMut(f64),
    ) -> Result<(), ExportError> {
        self.begin(out, &grid.plan())?;
        let mut rows = Rows::new();
        let n = grid.slots.len();
        for (i, slot) in grid.slots.iter().enumerate() {
            self.row(&mut rows, slot);
            rows.end_row(out)?;
            report(progress, i, n);
        }
        rows.flush(out)?;
        Ok(())
    }
}

/// An export written as a take is solved, frame by frame: each frame goes onto the grid
/// ([`Slotter`]) and each slot's row into the file as soon as no later frame can change it,
/// so no more than two frames are ever kept. The file is written atomically as by
/// [`super::export_file`], with the same bytes: it appears, complete, at
/// [`ExportStream::finish`]; dropped before that (a refused solve), nothing is left and an
/// existing file is untouched.
pub struct ExportStream<'m> {
    file: AtomicFile,
    rows: Rows,
    writer: SlotWriter<'m>,
    slotter: Slotter<BodyFrame>,
}

impl<'m> ExportStream<'m> {
    /// Starts the export to `path` (its format from its extension) on the grid `plan`
    /// ([`GridPlan::of_sorted_times`] of the frames' times, which must all be pushed);
    /// `Ok(None)` for a format that needs the whole take first (the OpenSense `.sto`: use
    /// [`super::export_file`]).
    pub fn create(
        path: &Path,
        plan: GridPlan,
        model: &'m BodyModel,
    ) -> Result<Option<Self>, ExportError> {
        let Some(writer) = SlotWriter::of(ExportFormat::from_path(path)?, model) else {
            return Ok(None);
        };
        let mut file = AtomicFile::create(path)?;
        writer
            .begin(&mut file, &plan)
            .map_err(|e| file.name_error(e))?;
        Ok(Some(Self {
            file,
            rows: Rows::new(),
            writer,
            slotter: Slotter::new(plan),
        }))
    }

    /// Takes the next frame (in time order), writing every slot before its own.
    pub fn push(&mut self, frame: BodyFrame) -> Result<(), ExportError> {
        let Self {
            file,
            rows,
            writer,
            slotter,
        } = self;
        let t_secs = frame.t_secs;
        slotter
            .push(t_secs, frame, &mut |info, f| {
                write_slot(writer, rows, file, info, f)
            })
            .map_err(|e| file.name_error(e))
    }

    /// Writes the last slots and puts the file in place.
    pub fn finish(self) -> Result<(), ExportError> {
        let Self {
            mut file,
            mut rows,
            mut writer,
            slotter,
        } = self;
        slotter
            .finish(&mut |info, f| write_slot(&mut writer, &mut rows, &mut file, info, f))
            .and_then(|()| Ok(rows.flush(&mut file)?))
            .map_err(|e| file.name_error(e))?;
        file.commit()
    }
}

/// Writes one slot's row.
fn write_slot(
    writer: &mut SlotWriter<'_>,
    rows: &mut Rows,
    out: &mut dyn Write,
    info: SlotInfo,
    frame: &BodyFrame,
) -> Result<(), ExportError> {
    writer.row(rows, &info.with_frame(frame));
    rows.end_row(out)?;
    Ok(())
}
