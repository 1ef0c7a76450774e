//! Opening a session's source: serial ports (a reader thread each), a recording to replay,
//! or, with the `simulator` feature, virtual boards ([`super::simulator`]).

use super::calibrate::DirectedSubject;
use super::replay::ReplayState;
use super::{LiveError, SourceConfig};
use crate::capture::Capture;
use crate::serial::{PortEvent, spawn_reader_with_commands};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use ubk_core::model::{BodyModel, Segment};
use ubk_proto::Streams;

/// Frames waiting in one port's command queue at most (a calibration queues one).
const COMMAND_QUEUE_CAP: usize = 8;
/// Port events waiting for the worker at most (about 0.3 s of six boards' reads).
const EVENT_QUEUE_CAP: usize = 4096;

/// Where the worker's input comes from.
pub(super) enum Feed {
    /// The serial threads' events.
    Serial(Receiver<PortEvent>),
    /// A recording, played by the worker.
    Replay(Box<ReplayState>),
}

/// An opened source.
pub(super) struct Opened {
    pub(super) feed: Feed,
    /// Port names and fixed segments, by index.
    pub(super) ports: Vec<(String, Option<Segment>)>,
    /// Each port's command queue to its serial thread (empty for a replay).
    pub(super) commands: Vec<SyncSender<Vec<u8>>>,
    /// The model to solve with (a replayed recording's calibrated one, if it has one).
    pub(super) model: BodyModel,
    /// The model the session started with, for a recording's header.
    pub(super) initial_model: BodyModel,
    /// What runs the virtual boards (simulator source): dropped after the session's threads
    /// have stopped, which stops the boards.
    pub(super) rig: Option<RigGuard>,
    /// Directs the simulated subject (simulator source).
    pub(super) director: Option<Arc<dyn DirectedSubject>>,
    /// The virtual boards' device paths (simulator source).
    pub(super) sim_paths: Vec<PathBuf>,
}

/// Keeps a simulator's boards running until it is dropped (the session holds it and need
/// not know what runs them).
pub(super) type RigGuard = Box<dyn Send + Sync>;

/// Opens `source`: its threads go into `threads`, stopped by `stop`.
pub(super) fn open(
    source: SourceConfig,
    model: BodyModel,
    streams: Streams,
    stop: &Arc<AtomicBool>,
    threads: &mut Vec<JoinHandle<()>>,
) -> Result<Opened, LiveError> {
    match source {
        #[cfg(feature = "simulator")]
        SourceConfig::Simulator { script, seed } => {
            super::simulator::open(script, seed, model, streams, stop, threads)
        }
        SourceConfig::Serial { ports, baud } => {
            let mut commands = Vec::new();
            let ports: Vec<_> = ports.into_iter().map(|p| (p.path, p.segment)).collect();
            let feed = spawn_serial(&ports, baud, streams, stop, threads, &mut commands)?;
            Ok(Opened {
                feed,
                ports: names(&ports),
                commands,
                model,
                initial_model: model,
                rig: None,
                director: None,
                sim_paths: Vec::new(),
            })
        }
        SourceConfig::Replay {
            path,
            speed,
            start_paused,
        } => {
            let capture = Capture::read(&path)?;
            // A recording made after a calibration replays with its calibrated mounts.
            let initial_model = model;
            let model = capture.calibrated_model.unwrap_or(model);
            let ports = capture.ingest_ports();
            let replay = ReplayState::new(capture, speed, start_paused);
            Ok(Opened {
                feed: Feed::Replay(Box::new(replay)),
                ports,
                commands: Vec::new(),
                model,
                initial_model,
                rig: None,
                director: None,
                sim_paths: Vec::new(),
            })
        }
    }
}

/// Port names from their paths.
pub(super) fn names(ports: &[(PathBuf, Option<Segment>)]) -> Vec<(String, Option<Segment>)> {
    ports
        .iter()
        .map(|(p, s)| (p.to_string_lossy().into_owned(), *s))
        .collect()
}

/// Spawns a reader per port; `commands` receives each port's command queue, in port order.
pub(super) fn spawn_serial(
    ports: &[(PathBuf, Option<Segment>)],
    baud: u32,
    streams: Streams,
    stop: &Arc<AtomicBool>,
    threads: &mut Vec<JoinHandle<()>>,
    commands: &mut Vec<SyncSender<Vec<u8>>>,
) -> Result<Feed, LiveError> {
    let (tx, rx) = sync_channel(EVENT_QUEUE_CAP);
    for (i, (path, _)) in ports.iter().enumerate() {
        let (command_tx, command_rx) = sync_channel(COMMAND_QUEUE_CAP);
        threads.push(spawn_reader_with_commands(
            i,
            path.clone(),
            baud,
            streams,
            tx.clone(),
            stop.clone(),
            command_rx,
        )?);
        commands.push(command_tx);
    }
    Ok(Feed::Serial(rx))
}
