//! Opening a session's source: virtual boards or serial ports (a reader thread each), or a
//! recording to replay.

use super::replay::ReplayState;
use super::{LiveError, SourceConfig};
use crate::capture::Capture;
use crate::serial::{PortEvent, spawn_reader_with_commands};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;
use ubk_core::model::{BodyModel, Segment};
use ubk_proto::Streams;
use ubk_sim::rig::{PtyRig, RigConfig, RigDirector};

/// The virtual boards' baud rate (ptys ignore it; it only has to be valid).
const SIMULATOR_BAUD: u32 = 115_200;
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
    pub(super) rig: Option<PtyRig>,
    /// Directs the simulated subject (simulator source).
    pub(super) director: Option<RigDirector>,
    pub(super) sim_paths: Vec<PathBuf>,
}

static SESSION_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Opens `source`: its threads go into `threads`, stopped by `stop`.
pub(super) fn open(
    source: SourceConfig,
    mut model: BodyModel,
    streams: Streams,
    stop: &Arc<AtomicBool>,
    threads: &mut Vec<JoinHandle<()>>,
) -> Result<Opened, LiveError> {
    if matches!(source, SourceConfig::Simulator { .. }) {
        // The virtual subject wears its boards in the simulator's nominal placement (the
        // pelvis board on the sacrum facing backward, the arm boards on the lateral side).
        // Start from that placement, as a user who strapped real boards by the instructions
        // starts from theirs; the static-pose calibration then measures the mounting errors.
        let nominal = ubk_sim::subject::nominal_placements(&model);
        model = model.with_mounts(nominal.map(|_, p| p.segment_from_sensor));
    }
    let initial_model = model;
    let mut commands = Vec::new();
    let mut rig = None;
    let mut sim_paths = Vec::new();
    let (feed, ports) = match source {
        SourceConfig::Simulator { script, seed } => {
            let dir = std::env::temp_dir().join(format!(
                "ubk-sim-{}-{}",
                std::process::id(),
                SESSION_COUNTER.fetch_add(1, Ordering::Relaxed)
            ));
            let r = match PtyRig::spawn(RigConfig::realistic(script, seed), &dir) {
                Ok(r) => r,
                Err(e) => {
                    let _ = std::fs::remove_dir_all(&dir);
                    return Err(e.into());
                }
            };
            sim_paths = r.paths().to_vec();
            let ports: Vec<_> = sim_paths
                .iter()
                .zip(Segment::ALL)
                .map(|(p, s)| (p.clone(), Some(s)))
                .collect();
            let first_reader = threads.len();
            let feed = match spawn_serial(
                &ports,
                SIMULATOR_BAUD,
                streams,
                stop,
                threads,
                &mut commands,
            ) {
                Ok(feed) => feed,
                Err(e) => {
                    drop(r);
                    let _ = std::fs::remove_dir_all(&dir);
                    return Err(e);
                }
            };
            rig = Some(r);
            let readers: Vec<JoinHandle<()>> = threads.drain(first_reader..).collect();
            threads.push(remove_dir_after(readers, dir)?);
            (feed, names(&ports))
        }
        SourceConfig::Serial { ports, baud } => {
            let ports: Vec<_> = ports.into_iter().map(|p| (p.path, p.segment)).collect();
            let feed = spawn_serial(&ports, baud, streams, stop, threads, &mut commands)?;
            (feed, names(&ports))
        }
        SourceConfig::Replay {
            path,
            speed,
            start_paused,
        } => {
            let capture = Capture::read(&path)?;
            // A recording made after a calibration replays with its calibrated mounts.
            if let Some(m) = capture.calibrated_model {
                model = m;
            }
            let ports = capture.ingest_ports();
            let replay = ReplayState::new(capture, speed, start_paused);
            (Feed::Replay(Box::new(replay)), ports)
        }
    };
    let director = rig.as_ref().map(PtyRig::director);
    Ok(Opened {
        feed,
        ports,
        commands,
        model,
        initial_model,
        rig,
        director,
        sim_paths,
    })
}

/// A thread that waits for the simulator's readers (they end when the session stops) and
/// then removes the rig's temporary folder of links, which would otherwise stay behind.
fn remove_dir_after(
    readers: Vec<JoinHandle<()>>,
    dir: PathBuf,
) -> Result<JoinHandle<()>, LiveError> {
    Ok(std::thread::Builder::new()
        .name("ubk-sim-cleanup".into())
        .spawn(move || {
            for r in readers {
                let _ = r.join();
            }
            let _ = std::fs::remove_dir_all(&dir);
        })?)
}

fn names(ports: &[(PathBuf, Option<Segment>)]) -> Vec<(String, Option<Segment>)> {
    ports
        .iter()
        .map(|(p, s)| (p.to_string_lossy().into_owned(), *s))
        .collect()
}

/// Spawns a reader per port; `commands` receives each port's command queue, in port order.
fn spawn_serial(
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
