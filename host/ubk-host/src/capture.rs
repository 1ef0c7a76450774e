//! A capture: a recording (the project's format, `RECORDING.md`) held in memory as the
//! byte chunks the pipeline consumes.
//!
//! This is what `ubk record` writes and what `ubk solve` and the replay source read: the
//! frames go back through the very same decoder, clock sync and timeline, so an offline solve
//! reproduces the live one. The recording's header carries the body model (ubk-core's TOML
//! body-model file), the calibration (the calibrated model in the same TOML form, if any) and
//! the port ↔ board ↔ segment assignment; every frame carries its host receive time and port.
//!
//! In memory a frame is a [`Chunk`] whose bytes end with the 0x00 delimiter, ready for
//! [`crate::ingest::Ingest::push_bytes`]. [`CaptureWriter`] takes arbitrary received byte
//! chunks and cuts them into frames per port (a frame split across two reads is recorded
//! once, at the arrival of its last byte).

use crate::port_event::{CaptureEvent, PortEventKind};
use crate::recording::{
    Record, RecordingError, RecordingHeader, RecordingReader, RecordingWriter, SyncPolicy,
};
use std::ops::ControlFlow;
use std::path::Path;
use ubk_core::model::file::BodyModelFile;
use ubk_core::model::{BodyModel, Segment};

/// Why a capture could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// The recording could not be read or written.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// The header's body model or calibration is not a valid body-model TOML file.
    #[error("recording header: {0}")]
    Model(String),
    /// More ports than a recording can name (255).
    #[error("too many ports ({0})")]
    TooManyPorts(usize),
}

/// One received frame (or chunk of bytes), with its host arrival time.
#[derive(Debug, Clone, PartialEq)]
pub struct Chunk {
    /// Port index.
    pub port: usize,
    /// Host arrival time, seconds from the start of the recording.
    pub arrival_secs: f64,
    /// The bytes (read from a recording: one COBS frame followed by its 0x00 delimiter).
    pub bytes: Vec<u8>,
}

/// What a recording says about one port besides its name.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PortInfo {
    /// The segment its board is on, if known.
    pub segment: Option<Segment>,
    /// The board's id from its hello, if known.
    pub board_id: Option<ubk_proto::BoardId>,
}

/// A whole capture in memory.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Capture {
    /// Port names, by index.
    pub ports: Vec<String>,
    /// The chunks, in arrival order.
    pub chunks: Vec<Chunk>,
    /// Per port (same indices as `ports`; may be shorter): segment and board.
    pub port_info: Vec<PortInfo>,
    /// The body model the recording was made with, if it says.
    pub body_model: Option<BodyModel>,
    /// The calibrated model (mounts from a calibration), if one was done before recording.
    pub calibrated_model: Option<BodyModel>,
    /// Wall-clock time of `arrival_secs = 0`, µs since the Unix epoch (0 if unknown).
    pub start_unix_micros: u64,
    /// Regions of the file that were damaged and skipped, and a truncated tail, in words
    /// (empty for a clean file).
    pub damage: Vec<String>,
    /// The port events (connects, disconnects, assignments…), in file order among the
    /// chunks ([`CaptureEvent::before_chunk`]).
    pub events: Vec<CaptureEvent>,
}

/// The body model as the TOML text a recording header carries.
pub fn model_to_toml(model: &BodyModel) -> String {
    // Every length is written out, so the height only matters to fields the file lacks.
    toml::to_string(&BodyModelFile::from_model(1.75, model)).unwrap_or_default()
}

/// Parses header TOML text into a model (`Ok(None)` for empty text).
pub fn model_from_toml(text: &str) -> Result<Option<BodyModel>, CaptureError> {
    if text.trim().is_empty() {
        return Ok(None);
    }
    let file: BodyModelFile =
        toml::from_str(text).map_err(|e| CaptureError::Model(e.to_string()))?;
    file.to_model()
        .map(Some)
        .map_err(|e| CaptureError::Model(e.to_string()))
}

/// A segment by its header text: [`Segment::name`] (`forearm_r`) or the variant name
/// (`ForearmR`).
pub fn segment_from_text(text: &str) -> Option<Segment> {
    Segment::ALL
        .into_iter()
        .find(|s| s.name() == text || format!("{s:?}") == text)
}

impl Capture {
    /// The capture of a simulated offline run: every frame of the six virtual boards as it
    /// arrived, on ports `sim:0`…`sim:5` (no header: segments come from the boards' hellos).
    /// With the `simulator` feature.
    #[cfg(feature = "simulator")]
    pub fn from_simulation(run: &ubk_sim::rig::OfflineRun) -> Capture {
        Capture {
            ports: (0..6).map(|i| format!("sim:{i}")).collect(),
            chunks: run
                .arrivals
                .iter()
                .map(|a| Chunk {
                    port: a.board,
                    arrival_secs: a.frame.at_secs,
                    bytes: a.frame.bytes.clone(),
                })
                .collect(),
            ..Capture::default()
        }
    }

    /// Time of the last chunk, seconds.
    pub fn duration_secs(&self) -> f64 {
        self.chunks.last().map_or(0.0, |c| c.arrival_secs)
    }

    /// The events that come right before chunk `index` in the file (for `index` equal to
    /// the number of chunks: the events after the last chunk).
    pub fn events_before(&self, index: usize) -> &[CaptureEvent] {
        let from = self.events.partition_point(|e| e.before_chunk < index);
        let to = self.events.partition_point(|e| e.before_chunk <= index);
        &self.events[from..to]
    }

    /// Keeps the chunks for which `keep` is true; every event keeps its place among the
    /// chunks that stay (a capture cut to part of its ports or time).
    pub fn retain_chunks(&mut self, mut keep: impl FnMut(&Chunk) -> bool) {
        let mut kept = Vec::with_capacity(self.chunks.len());
        // Where each chunk's place is among the kept ones (one past the end: the tail).
        let mut new_index = Vec::with_capacity(self.chunks.len() + 1);
        for c in self.chunks.drain(..) {
            new_index.push(kept.len());
            if keep(&c) {
                kept.push(c);
            }
        }
        new_index.push(kept.len());
        for e in &mut self.events {
            e.before_chunk = new_index.get(e.before_chunk).copied().unwrap_or(kept.len());
        }
        self.chunks = kept;
    }

    /// Applies to `ingest` the segment assignments recorded before chunk `index`, for a
    /// pipeline that starts there (a replay's seek, a piece of a parallel solve): they still
    /// hold where it starts.
    pub fn apply_assignments_before(&self, index: usize, ingest: &mut crate::ingest::Ingest) {
        for e in &self.events {
            if e.before_chunk < index && matches!(e.kind, PortEventKind::Assigned(_)) {
                ingest.apply_event(e.port, e.arrival_secs, &e.kind);
            }
        }
    }

    /// Feeds chunks `range` to `ingest`, each preceded by its events, calling `after` after
    /// each chunk with its index and arrival time (e.g. to poll; `Break` stops the feed).
    /// The events after the last chunk are fed when the range reaches the end. This is the
    /// one way a recording is replayed into the pipeline (offline solves and the replay
    /// source alike), so that reconnects and assignments happen where they happened live.
    pub fn feed(
        &self,
        range: std::ops::Range<usize>,
        ingest: &mut crate::ingest::Ingest,
        mut after: impl FnMut(&mut crate::ingest::Ingest, usize, f64) -> ControlFlow<()>,
    ) {
        let end = range.end.min(self.chunks.len());
        for i in range.start..end {
            for e in self.events_before(i) {
                ingest.apply_event(e.port, e.arrival_secs, &e.kind);
            }
            let c = &self.chunks[i];
            ingest.push_bytes(c.port, c.arrival_secs, &c.bytes);
            if after(ingest, i, c.arrival_secs).is_break() {
                return;
            }
        }
        if end == self.chunks.len() {
            for e in self.events_before(end) {
                ingest.apply_event(e.port, e.arrival_secs, &e.kind);
            }
        }
    }

    /// The segment of port `port`, if the recording says.
    pub fn segment(&self, port: usize) -> Option<Segment> {
        self.port_info.get(port).and_then(|p| p.segment)
    }

    /// Ports as the ingest wants them: name and segment.
    pub fn ingest_ports(&self) -> Vec<(String, Option<Segment>)> {
        self.ports
            .iter()
            .enumerate()
            .map(|(i, p)| (p.clone(), self.segment(i)))
            .collect()
    }

    /// Reads a recording file (damage is skipped and described in [`Capture::damage`]).
    pub fn read(path: &Path) -> Result<Self, CaptureError> {
        let mut reader = RecordingReader::open(path)?;
        let header = reader.header().clone();
        let mut capture = Self::from_header(&header)?;
        while let Some(record) = reader.next_record()? {
            match record {
                Record::Frame(f) => {
                    let port = usize::from(f.port);
                    if port >= capture.ports.len() {
                        continue;
                    }
                    let mut bytes = f.bytes;
                    bytes.push(0);
                    capture.chunks.push(Chunk {
                        port,
                        arrival_secs: f.t_micros as f64 / 1e6,
                        bytes,
                    });
                }
                Record::Event(e) => {
                    let port = usize::from(e.port);
                    if port >= capture.ports.len() {
                        continue;
                    }
                    capture.events.push(CaptureEvent {
                        port,
                        arrival_secs: e.t_micros as f64 / 1e6,
                        before_chunk: capture.chunks.len(),
                        kind: PortEventKind::parse(&e.text),
                    });
                }
                Record::Unknown { .. } => {}
            }
        }
        let report = reader.report();
        capture.damage = report
            .skipped
            .iter()
            .map(|s| format!("{} damaged bytes skipped at offset {}", s.len, s.offset))
            .collect();
        if let Some(tail) = report.tail
            && tail != crate::recording::Tail::Clean
        {
            capture.damage.push(format!("file ends {tail:?}"));
        }
        Ok(capture)
    }

    fn from_header(header: &RecordingHeader) -> Result<Self, CaptureError> {
        let count = header
            .ports
            .iter()
            .map(|p| usize::from(p.port_index) + 1)
            .max()
            .unwrap_or(0);
        let mut ports: Vec<String> = (0..count).map(|i| format!("port{i}")).collect();
        let mut port_info = vec![PortInfo::default(); count];
        for p in &header.ports {
            let i = usize::from(p.port_index);
            ports[i] = p.port_name.clone();
            port_info[i] = PortInfo {
                segment: segment_from_text(&p.segment),
                board_id: (p.board_id != [0; 12]).then_some(ubk_proto::BoardId(p.board_id)),
            };
        }
        Ok(Self {
            ports,
            chunks: Vec::new(),
            port_info,
            body_model: model_from_toml(&header.body_model)?,
            calibrated_model: model_from_toml(&header.calibration)?,
            start_unix_micros: header.start_unix_micros,
            damage: Vec::new(),
            events: Vec::new(),
        })
    }

    /// The header describing this capture.
    pub fn header(&self) -> RecordingHeader {
        let info = |i: usize| self.port_info.get(i).cloned().unwrap_or_default();
        RecordingHeader {
            start_unix_micros: self.start_unix_micros,
            protocol_version: ubk_proto::PROTOCOL_VERSION,
            body_model: self
                .body_model
                .as_ref()
                .map(model_to_toml)
                .unwrap_or_default(),
            calibration: self
                .calibrated_model
                .as_ref()
                .map(model_to_toml)
                .unwrap_or_default(),
            ports: self
                .ports
                .iter()
                .enumerate()
                .map(|(i, name)| crate::recording::PortAssignment {
                    port_index: u8::try_from(i).unwrap_or(u8::MAX),
                    port_name: name.clone(),
                    board_id: info(i).board_id.map_or([0; 12], |b| b.0),
                    segment: info(i).segment.map_or("", |s| s.name()).to_string(),
                })
                .collect(),
        }
    }

    /// Writes the capture as a new recording at `path` (never overwrites a file).
    pub fn write(&self, path: &Path) -> Result<(), CaptureError> {
        let mut w = CaptureWriter::create(path, &self.header(), SyncPolicy::OnFinish)?;
        for (i, c) in self.chunks.iter().enumerate() {
            for e in self.events_before(i) {
                w.write_event(e.port, e.arrival_secs, &e.kind.to_text())?;
            }
            w.write_chunk(c.port, c.arrival_secs, &c.bytes)?;
        }
        for e in self.events_before(self.chunks.len()) {
            w.write_event(e.port, e.arrival_secs, &e.kind.to_text())?;
        }
        w.finish()
    }
}

/// Writes a recording from received byte chunks, cutting them into frames per port.
#[derive(Debug)]
pub struct CaptureWriter {
    out: RecordingWriter,
    pending: Vec<Vec<u8>>,
    bytes: u64,
}

/// Bytes a frame record adds to its frame (record overhead, port, time).
const FRAME_OVERHEAD: u64 = crate::recording::RECORD_OVERHEAD as u64 + 1 + 1 + 8;

impl CaptureWriter {
    /// Creates a new recording at `path` with `header` (an existing file is an error).
    pub fn create(
        path: &Path,
        header: &RecordingHeader,
        policy: SyncPolicy,
    ) -> Result<Self, CaptureError> {
        let count = header.ports.len();
        if count > usize::from(u8::MAX) {
            return Err(CaptureError::TooManyPorts(count));
        }
        Ok(Self {
            out: RecordingWriter::create(path, header, policy)?,
            pending: vec![Vec::new(); count],
            bytes: 0,
        })
    }

    /// Appends the bytes of one read on `port` at `arrival_secs`: every frame they complete
    /// becomes a frame record; a trailing partial frame waits for the next read.
    pub fn write_chunk(
        &mut self,
        port: usize,
        arrival_secs: f64,
        bytes: &[u8],
    ) -> Result<(), CaptureError> {
        let Ok(port_u8) = u8::try_from(port) else {
            return Ok(());
        };
        if port >= self.pending.len() {
            self.pending.resize(port + 1, Vec::new());
        }
        let t_micros = (arrival_secs.max(0.0) * 1e6).round() as u64;
        let mut rest = bytes;
        while let Some(end) = rest.iter().position(|b| *b == 0) {
            let (frame, tail) = rest.split_at(end);
            rest = &tail[1..];
            let pending = &mut self.pending[port];
            if pending.is_empty() {
                self.emit(port_u8, t_micros, frame)?;
            } else {
                pending.extend_from_slice(frame);
                let whole = std::mem::take(pending);
                self.emit(port_u8, t_micros, &whole)?;
            }
        }
        // Bound the partial buffer: a stream without delimiters is noise; keep its tail.
        let pending = &mut self.pending[port];
        pending.extend_from_slice(rest);
        if pending.len() > 4096 {
            let cut = pending.len() - 4096;
            pending.drain(..cut);
        }
        Ok(())
    }

    /// Records an event (`connected`, `disconnected`, an error) on `port`.
    pub fn write_event(
        &mut self,
        port: usize,
        arrival_secs: f64,
        text: &str,
    ) -> Result<(), CaptureError> {
        let t_micros = (arrival_secs.max(0.0) * 1e6).round() as u64;
        self.out
            .write_event(u8::try_from(port).unwrap_or(u8::MAX), t_micros, text)?;
        Ok(())
    }

    fn emit(&mut self, port: u8, t_micros: u64, frame: &[u8]) -> Result<(), CaptureError> {
        if frame.is_empty() {
            return Ok(()); // idle delimiters carry nothing
        }
        self.out.write_frame(port, t_micros, frame)?;
        self.bytes += frame.len() as u64 + FRAME_OVERHEAD;
        Ok(())
    }

    /// Bytes of frame records written so far (header not counted).
    pub fn bytes_written(&self) -> u64 {
        self.bytes
    }

    /// Syncs and closes the recording (partial frames still pending are dropped).
    pub fn finish(self) -> Result<(), CaptureError> {
        self.out.finish()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let p = std::env::temp_dir().join(format!("ubk-cap-{}-{name}.ubkrec", std::process::id()));
        let _ = std::fs::remove_file(&p);
        p
    }

    #[test]
    fn round_trip_through_the_recording_format() {
        let model = BodyModel::from_height(1.62).unwrap();
        let cap = Capture {
            ports: vec!["/dev/a".into(), "b".into()],
            chunks: vec![
                Chunk {
                    port: 0,
                    arrival_secs: 0.5,
                    bytes: vec![1, 2, 0],
                },
                Chunk {
                    port: 1,
                    arrival_secs: 0.75,
                    bytes: vec![3, 0],
                },
            ],
            port_info: vec![
                PortInfo {
                    segment: Some(Segment::ForearmL),
                    board_id: Some(ubk_proto::BoardId([7; 12])),
                },
                PortInfo::default(),
            ],
            body_model: Some(model),
            calibrated_model: None,
            start_unix_micros: 1_700_000_000_000_000,
            damage: Vec::new(),
            events: vec![
                CaptureEvent {
                    port: 1,
                    arrival_secs: 0.25,
                    before_chunk: 0,
                    kind: PortEventKind::Connected,
                },
                CaptureEvent {
                    port: 0,
                    arrival_secs: 0.75,
                    before_chunk: 2,
                    kind: PortEventKind::Assigned(Segment::Pelvis),
                },
            ],
        };
        let path = temp("rt");
        cap.write(&path).unwrap();
        let back = Capture::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(back.ports, cap.ports);
        assert_eq!(back.chunks, cap.chunks);
        assert_eq!(back.events, cap.events);
        assert_eq!(back.events_before(2).len(), 1);
        assert!(back.events_before(1).is_empty());
        assert_eq!(back.port_info, cap.port_info);
        assert_eq!(back.start_unix_micros, cap.start_unix_micros);
        let m = back.body_model.unwrap();
        assert!(
            (m.arms.right.wrist_in_forearm_m - model.arms.right.wrist_in_forearm_m).norm() < 1e-12
        );
        assert!(back.damage.is_empty());
    }

    #[test]
    fn frames_split_across_reads_are_recorded_whole() {
        let cap = Capture {
            ports: vec!["p".into()],
            ..Capture::default()
        };
        let path = temp("split");
        let mut w = CaptureWriter::create(&path, &cap.header(), SyncPolicy::OnFinish).unwrap();
        w.write_chunk(0, 0.1, &[0, 5, 6]).unwrap();
        w.write_chunk(0, 0.2, &[7, 0, 8, 0, 0, 9]).unwrap();
        w.finish().unwrap();
        let back = Capture::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let frames: Vec<_> = back
            .chunks
            .iter()
            .map(|c| (c.arrival_secs, c.bytes.clone()))
            .collect();
        assert_eq!(frames, vec![(0.2, vec![5, 6, 7, 0]), (0.2, vec![8, 0])]);
    }

    #[test]
    fn retained_chunks_keep_their_events_in_place() {
        let chunk = |port, t| Chunk {
            port,
            arrival_secs: t,
            bytes: vec![1, 0],
        };
        let event = |before_chunk| CaptureEvent {
            port: 0,
            arrival_secs: 0.0,
            before_chunk,
            kind: PortEventKind::Connected,
        };
        let mut cap = Capture {
            ports: vec!["a".into(), "b".into()],
            chunks: vec![chunk(0, 0.1), chunk(1, 0.2), chunk(0, 0.3), chunk(1, 0.4)],
            events: vec![event(1), event(3), event(4)],
            ..Capture::default()
        };
        cap.retain_chunks(|c| c.port == 1);
        assert_eq!(cap.chunks, vec![chunk(1, 0.2), chunk(1, 0.4)]);
        let places: Vec<usize> = cap.events.iter().map(|e| e.before_chunk).collect();
        assert_eq!(places, vec![0, 1, 2]);
    }

    #[test]
    fn a_non_recording_is_refused() {
        let path = temp("bad");
        std::fs::write(&path, b"UBKCAP1\nnonsense").unwrap();
        let r = Capture::read(&path);
        let _ = std::fs::remove_file(&path);
        assert!(matches!(
            r,
            Err(CaptureError::Recording(RecordingError::NotARecording))
        ));
    }
}
