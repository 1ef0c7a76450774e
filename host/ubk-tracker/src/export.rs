//! Exports run off the UI thread: read a recording, solve it through the same pipeline,
//! write CSV, `.mot` or BVH (by the destination's extension), reporting progress.

use crate::session::UiWaker;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use ubk_core::model::BodyModel;
use ubk_core::model::Segment;
use ubk_host::capture::Capture;
use ubk_host::export::{ExportFormat, export_file};
use ubk_host::ingest::{Ingest, IngestConfig};
use ubk_host::pipeline::BodyFrame;

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportJobError {
    /// The recording could not be read.
    #[error("reading the recording: {0}")]
    Read(#[from] ubk_host::capture::CaptureError),
    /// The export could not be written.
    #[error("{0}")]
    Write(#[from] ubk_host::export::ExportError),
}

/// A finished export.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportDone {
    /// The file written.
    pub path: PathBuf,
    /// Body frames in it.
    pub frames: usize,
}

/// A running export.
pub struct ExportJob {
    progress_permille: Arc<AtomicU32>,
    result: Receiver<Result<ExportDone, ExportJobError>>,
    /// The destination.
    pub out: PathBuf,
}

impl ExportJob {
    /// Checks the destination's format, then exports `recording` to `out` on a new thread.
    /// `segments` gives each port's segment, by port index (missing ones: index order).
    pub fn spawn(
        recording: PathBuf,
        out: PathBuf,
        model: BodyModel,
        segments: Vec<Option<Segment>>,
        waker: UiWaker,
    ) -> Result<Self, ExportJobError> {
        ExportFormat::from_path(&out)?;
        let progress_permille = Arc::new(AtomicU32::new(0));
        let (tx, result) = channel();
        let job = Self {
            progress_permille: Arc::clone(&progress_permille),
            result,
            out: out.clone(),
        };
        std::thread::spawn(move || {
            let mut last = 0u32;
            let mut report = |fraction: f64| {
                let p = (fraction.clamp(0.0, 1.0) * 1000.0) as u32;
                if p != last {
                    last = p;
                    progress_permille.store(p, Ordering::Relaxed);
                    waker();
                }
            };
            let r = (|| {
                let capture = Capture::read(&recording)?;
                report(0.05);
                let frames = solve(&capture, &model, &segments, &mut |f| {
                    report(0.05 + 0.65 * f)
                });
                export_file(&out, &frames, &model, &mut |f| report(0.7 + 0.3 * f))?;
                Ok(ExportDone {
                    path: out.clone(),
                    frames: frames.len(),
                })
            })();
            report(1.0);
            let _ = tx.send(r);
            waker();
        });
        Ok(job)
    }

    /// Progress, 0–1.
    pub fn progress(&self) -> f32 {
        self.progress_permille.load(Ordering::Relaxed) as f32 / 1000.0
    }

    /// The result, once finished. Never blocks.
    pub fn try_finish(&self) -> Option<Result<ExportDone, String>> {
        match self.result.try_recv() {
            Ok(r) => Some(r.map_err(|e| e.to_string())),
            Err(TryRecvError::Empty) => None,
            Err(TryRecvError::Disconnected) => Some(Err("the export thread stopped".into())),
        }
    }
}

/// Runs a capture through the live pipeline's ingest with the ports' segments set.
///
/// `ubk_host::offline::solve_capture` leaves segments to the boards' hellos, which a
/// recording started mid-session does not contain; the tracker knows the segments, so it
/// drives the same [`Ingest`] itself.
fn solve(
    capture: &Capture,
    model: &BodyModel,
    segments: &[Option<Segment>],
    progress: &mut dyn FnMut(f64),
) -> Vec<BodyFrame> {
    let ports = capture
        .ports
        .iter()
        .enumerate()
        .map(|(i, p)| {
            (
                p.clone(),
                segments
                    .get(i)
                    .copied()
                    .flatten()
                    .or(Segment::from_index(i)),
            )
        })
        .collect();
    let mut ingest = Ingest::new(ports, *model, IngestConfig::default());
    let mut frames = Vec::with_capacity(capture.chunks.len());
    let n = capture.chunks.len();
    for (i, c) in capture.chunks.iter().enumerate() {
        ingest.push_bytes(c.port, c.arrival_secs, &c.bytes);
        ingest.poll(c.arrival_secs, &mut frames);
        if i % 4096 == 0 {
            progress(i as f64 / n.max(1) as f64);
        }
    }
    ingest.poll(capture.duration_secs() + 1.0, &mut frames);
    frames
}
