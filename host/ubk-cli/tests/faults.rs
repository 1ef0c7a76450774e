//! The fault suite: the real `ubk` binary (`record`, then `solve`) against virtual boards
//! behind fault-injection relays (`ubk_sim::relay`), checking that ubk never reports success
//! over missing or wrong data.
//!
//! Each test is named after its fault and states the contract it checks (the behaviour
//! the host is being built to). Tests that run boards on ptys in real time take a global
//! lock, so a busy machine runs one at a time; every child process has a deadline, and every
//! test removes its temporary directory, also when it fails.
//!
//! Where one run has several things to check, a test collects every broken promise and
//! fails once with all of them, so one run shows the whole picture.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};
use ubk_core::model::Segment;
use ubk_host::capture::Capture;
use ubk_host::recording::{Record, RecordingReader};
use ubk_sim::link::LinkFaultConfig;
use ubk_sim::motion::MotionScript;
use ubk_sim::pty::PtyPort;
use ubk_sim::relay::{Relay, RelayFaults};
use ubk_sim::rig::{PtyRig, RigConfig};

/// Real-time boards need the CPU: at most this many such tests at a time. Each streams six
/// virtual boards at 200 Hz for a few seconds, and the slowest of them spend most of that
/// waiting (connect timeouts, a stalled link): two side by side keep well inside the
/// frame budget: the file ran in 43 s, against 72 s one at a time (2026-12-18, with the
/// machine at load 2–3).
const REAL_TIME_SLOTS: usize = 2;

/// The slots in use, and the signal that one was freed.
static SLOTS_IN_USE: Mutex<usize> = Mutex::new(0);
static SLOT_FREED: Condvar = Condvar::new();

/// A real-time slot, held until dropped.
struct RealTimeSlot;

impl Drop for RealTimeSlot {
    fn drop(&mut self) {
        let mut used = SLOTS_IN_USE
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        *used -= 1;
        SLOT_FREED.notify_one();
    }
}

/// Waits for one of the [`REAL_TIME_SLOTS`].
fn real_time_slot() -> RealTimeSlot {
    let mut used = SLOTS_IN_USE
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    while *used >= REAL_TIME_SLOTS {
        used = SLOT_FREED
            .wait(used)
            .unwrap_or_else(std::sync::PoisonError::into_inner);
    }
    *used += 1;
    RealTimeSlot
}

/// The boards' sample period, seconds (200 Hz).
const TICK_SECS: f64 = 0.005;

/// A temporary directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("ubk-faults-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }

    fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A finished (or killed) `ubk` run.
struct Run {
    /// `None` if it missed its deadline and was killed.
    status: Option<ExitStatus>,
    stdout: String,
    stderr: String,
    elapsed: Duration,
}

impl Run {
    fn succeeded(&self) -> bool {
        self.status.is_some_and(|s| s.success())
    }

    /// Exited by itself, non-zero.
    fn failed(&self) -> bool {
        self.status.is_some_and(|s| !s.success())
    }

    fn describe(&self) -> String {
        format!(
            "status {:?} after {:.1} s\n--- stdout ---\n{}\n--- stderr ---\n{}",
            self.status,
            self.elapsed.as_secs_f64(),
            self.stdout.trim_end(),
            self.stderr.trim_end()
        )
    }
}

fn ubk() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_ubk"));
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    cmd
}

/// A running `ubk`, its output drained on threads (a full pipe would stall it).
struct Running {
    child: Child,
    started: Instant,
    out: std::thread::JoinHandle<String>,
    err: std::thread::JoinHandle<String>,
}

fn drain(mut r: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        let _ = r.read_to_end(&mut bytes);
        String::from_utf8_lossy(&bytes).into_owned()
    })
}

fn start(mut cmd: Command) -> Running {
    let started = Instant::now();
    let mut child = cmd.spawn().expect("run the ubk binary");
    let out = drain(child.stdout.take().expect("piped stdout"));
    let err = drain(child.stderr.take().expect("piped stderr"));
    Running {
        child,
        started,
        out,
        err,
    }
}

impl Running {
    /// Waits for the exit, killing the process at `deadline` after its start.
    fn finish(mut self, deadline: Duration) -> Run {
        let status = loop {
            match self.child.try_wait() {
                Ok(Some(s)) => break Some(s),
                Ok(None) if self.started.elapsed() < deadline => {
                    std::thread::sleep(Duration::from_millis(20));
                }
                _ => {
                    let _ = self.child.kill();
                    let _ = self.child.wait();
                    break None;
                }
            }
        };
        let elapsed = self.started.elapsed();
        Run {
            status,
            stdout: self.out.join().unwrap_or_default(),
            stderr: self.err.join().unwrap_or_default(),
            elapsed,
        }
    }
}

fn run(cmd: Command, deadline: Duration) -> Run {
    start(cmd).finish(deadline)
}

/// `ubk record` of `ports` (already formatted `PATH[=segment]`) to `out`.
fn record_cmd(ports: &[String], out: &Path, secs: f64) -> Command {
    let mut cmd = ubk();
    cmd.arg("record");
    for p in ports {
        cmd.arg("--port").arg(p);
    }
    cmd.arg("--out")
        .arg(out)
        .arg("--secs")
        .arg(secs.to_string());
    cmd
}

fn solve(input: &Path, out: &Path) -> Run {
    let mut cmd = ubk();
    cmd.arg("solve").arg(input).arg("--out").arg(out);
    run(cmd, Duration::from_secs(60))
}

/// `PATH=segment` for six boards in [`Segment::ALL`] order.
fn with_segments(paths: &[PathBuf]) -> Vec<String> {
    paths
        .iter()
        .zip(Segment::ALL)
        .map(|(p, s)| format!("{}={}", p.display(), s.name()))
        .collect()
}

fn plain(paths: &[PathBuf]) -> Vec<String> {
    paths.iter().map(|p| p.display().to_string()).collect()
}

fn relays_on(paths: &[PathBuf], dir: &TempDir, seed: u64) -> Vec<Relay> {
    paths
        .iter()
        .enumerate()
        .map(|(i, p)| Relay::spawn(p, &dir.join(&format!("relay{i}")), seed + i as u64).unwrap())
        .collect()
}

fn relay_paths(relays: &[Relay]) -> Vec<PathBuf> {
    relays.iter().map(|r| r.path().to_path_buf()).collect()
}

/// A solved CSV export, columns found by header name.
struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Csv {
    fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| format!("{}: empty", path.display()))?
            .split(',')
            .map(|s| s.trim().to_string())
            .collect();
        let mut rows = Vec::new();
        for (i, line) in lines.enumerate() {
            // An empty cell is a value the export left out (held past its limit): NaN here.
            let row: Result<Vec<f64>, _> = line
                .split(',')
                .map(|v| match v.trim() {
                    "" => Ok(f64::NAN),
                    v => v.parse(),
                })
                .collect();
            let row = row.map_err(|e| format!("{} row {}: {e}", path.display(), i + 2))?;
            if row.len() != header.len() {
                return Err(format!("{} row {}: wrong width", path.display(), i + 2));
            }
            rows.push(row);
        }
        Ok(Self { header, rows })
    }

    fn col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    fn times(&self) -> Vec<f64> {
        let t = self.col("time_s").unwrap_or(0);
        self.rows.iter().map(|r| r[t]).collect()
    }

    /// Whether row `i` is valid per `valid` (all rows are, without the column).
    fn valid(&self, i: usize) -> bool {
        self.col("valid").is_none_or(|c| self.rows[i][c] == 1.0)
    }
}

/// One board's line of `ubk record`'s summary.
#[derive(Debug)]
struct BoardSummary {
    lost: u64,
    lost_pct: f64,
    crc_errors: u64,
    framing_errors: u64,
}

/// Finds and parses the summary line of `port`:
/// `<port>: <segment or ?> <rate> Hz, lost <n> samples (<pct> %), CRC errors <c>, framing
/// errors <f>, reconnects <r>`.
fn summary_of(stderr: &str, port: &Path) -> Result<BoardSummary, String> {
    let prefix = format!("{}: ", port.display());
    let line = stderr
        .lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .ok_or_else(|| format!("no summary line for {}", port.display()))?;
    let bad = || {
        format!(
            "summary line of {} not in the contract's format: {line}",
            port.display()
        )
    };
    let parts: Vec<&str> = line.split(", ").collect();
    let [rate, lost, crc, framing, reconnects] = parts.as_slice() else {
        return Err(bad());
    };
    let number = |s: &str, pre: &str, post: &str| -> Result<String, String> {
        s.strip_prefix(pre)
            .and_then(|s| s.strip_suffix(post))
            .map(str::to_string)
            .ok_or_else(bad)
    };
    let mut rate_words = rate.split(' ');
    let (_segment, rate_hz, hz) = (rate_words.next(), rate_words.next(), rate_words.next());
    if hz != Some("Hz") || rate_hz.and_then(|r| r.parse::<f64>().ok()).is_none() {
        return Err(bad());
    }
    let (n, pct) = number(lost, "lost ", " %)")?
        .split_once(" samples (")
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .ok_or_else(bad)?;
    let parse_u = |s: String| s.parse::<u64>().map_err(|_| bad());
    number(reconnects, "reconnects ", "").and_then(parse_u)?;
    Ok(BoardSummary {
        lost: parse_u(n)?,
        lost_pct: pct.parse().map_err(|_| bad())?,
        crc_errors: number(crc, "CRC errors ", "").and_then(parse_u)?,
        framing_errors: number(framing, "framing errors ", "").and_then(parse_u)?,
    })
}

/// The recording's events: (port, seconds, text).
fn events_of(path: &Path) -> Vec<(usize, f64, String)> {
    let Ok(mut reader) = RecordingReader::open(path) else {
        return Vec::new();
    };
    let mut events = Vec::new();
    while let Ok(Some(record)) = reader.next_record() {
        if let Record::Event(e) = record {
            events.push((usize::from(e.port), e.t_micros as f64 / 1e6, e.text));
        }
    }
    events
}

/// Every board sample's (port, arrival seconds) in a recording, in arrival order.
fn sample_arrivals(path: &Path) -> Vec<(usize, f64)> {
    let Ok(capture) = Capture::read(path) else {
        return Vec::new();
    };
    let mut decoder = ubk_proto::FrameDecoder::new();
    let mut out = Vec::new();
    for chunk in &capture.chunks {
        decoder.reset();
        let mut bytes: &[u8] = &chunk.bytes;
        while let Some(frame) = decoder.feed(&mut bytes) {
            let Ok(frame) = frame else { continue };
            if let Ok(ubk_proto::Message::Sample(_)) =
                ubk_proto::Message::decode_payload(frame.payload)
            {
                out.push((chunk.port, chunk.arrival_secs));
            }
        }
    }
    out
}

fn fail_with(problems: &[String], context: &str) {
    assert!(
        problems.is_empty(),
        "{} broken promise(s):\n- {}\n{context}",
        problems.len(),
        problems.join("\n- ")
    );
}

// ---------------------------------------------------------------------------------------
// 1 and 6: boards that reboot mid-take.

/// The length of a reboot take, the time of the reboot in it, and how long the link is
/// cut around it, seconds.
const REBOOT_TAKE_SECS: f64 = 14.0;
const REBOOT_AT_SECS: f64 = 5.0;
const REBOOT_CUT_SECS: f64 = 1.0;

/// A reboot take: the recording's bytes (the temporary directory is gone) and the reboot
/// time measured by the test (a fallback if the recording has no `connected` events).
struct RebootTake {
    recording: Vec<u8>,
    /// Seconds after `ubk record` started when the relays switched.
    switched_secs: f64,
    record: String,
}

/// Records a reboot take: six boards behind relays; at [`REBOOT_AT_SECS`] the relays of
/// `rebooted` switch to the boards of a freshly spawned rig (clocks from zero), with a
/// [`REBOOT_CUT_SECS`] cut.
fn record_reboot_take(tag: &str, rebooted: &[usize]) -> Result<RebootTake, String> {
    let dir = TempDir::new(tag);
    let config = RigConfig::realistic(MotionScript::Random { seed: 7 }, 21);
    let rig = PtyRig::spawn(config.clone(), &dir.join("rig1")).map_err(|e| e.to_string())?;
    let relays = relays_on(rig.paths(), &dir, 100);
    let out = dir.join("take.ubkrec");
    let running = start(record_cmd(
        &with_segments(&relay_paths(&relays)),
        &out,
        REBOOT_TAKE_SECS,
    ));
    std::thread::sleep(Duration::from_secs_f64(REBOOT_AT_SECS));
    // The same seed: the same boards (ids, mounts), their clocks and motion started again.
    let rebooted_rig = PtyRig::spawn(config, &dir.join("rig2")).map_err(|e| e.to_string())?;
    let switched_secs = running.started.elapsed().as_secs_f64();
    for &i in rebooted {
        relays[i].switch_upstream(&rebooted_rig.paths()[i], REBOOT_CUT_SECS);
    }
    let record = running.finish(Duration::from_secs_f64(REBOOT_TAKE_SECS + 20.0));
    drop(relays);
    rebooted_rig.stop();
    rig.stop();
    if !record.succeeded() {
        return Err(format!("ubk record failed: {}", record.describe()));
    }
    let recording = std::fs::read(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(RebootTake {
        recording,
        switched_secs,
        record: record.describe(),
    })
}

/// The all-six reboot take, recorded once for the two tests that use it.
fn all_six_reboot_take() -> &'static Result<RebootTake, String> {
    static TAKE: OnceLock<Result<RebootTake, String>> = OnceLock::new();
    TAKE.get_or_init(|| record_reboot_take("reboot-take", &[0, 1, 2, 3, 4, 5]))
}

/// Where `t` falls in `times` (sorted): the rows before and after it and the weight of the
/// later one, if both are valid and at most two ticks apart.
fn bracket(csv: &Csv, times: &[f64], t: f64) -> Option<(usize, usize, f64)> {
    let hi = times.partition_point(|x| *x < t);
    let t_hi = *times.get(hi)?;
    if (t_hi - t).abs() < 1e-9 {
        return csv.valid(hi).then_some((hi, hi, 0.0));
    }
    let lo = hi.checked_sub(1)?;
    if t_hi - times[lo] > 2.0 * TICK_SECS + 1e-6 || !csv.valid(lo) || !csv.valid(hi) {
        return None;
    }
    Some((lo, hi, (t - times[lo]) / (t_hi - times[lo])))
}

/// The unit quaternion (w, x, y, z) of a rotation vector, rad.
fn quat_from_rotvec(r: [f64; 3]) -> [f64; 4] {
    let angle = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    if angle < 1e-12 {
        return [1.0, 0.0, 0.0, 0.0];
    }
    let k = (0.5 * angle).sin() / angle;
    [(0.5 * angle).cos(), k * r[0], k * r[1], k * r[2]]
}

fn dot4(a: [f64; 4], b: [f64; 4]) -> f64 {
    a.iter().zip(&b).map(|(x, y)| x * y).sum()
}

/// The angle between two rotations, degrees.
fn angle_between_deg(a: [f64; 4], b: [f64; 4]) -> f64 {
    let norm = (dot4(a, a) * dot4(b, b)).sqrt();
    (2.0 * (dot4(a, b).abs() / norm).min(1.0).acos()).to_degrees()
}

/// A CSV joint: a rotation vector (three columns) or an angle (one).
enum Joint {
    Rotation([(usize, usize); 3]),
    Angle(usize, usize),
}

/// How far a solve is from a reference solve, over the valid frames of `main` in
/// `[from, to)` (the reference interpolated at their times: rotations along the shorter
/// arc, so a rotation vector that flips at 180° is the same rotation).
struct Comparison {
    worst_joint_deg: f64,
    worst_joint_at: f64,
    worst_wrist_m: f64,
    compared: usize,
}

fn compare(main: &Csv, reference: &Csv, from: f64, to: f64) -> Comparison {
    let pair = |n: &str| (main.col(n).unwrap(), reference.col(n).unwrap());
    let rotation =
        |name: &str| Joint::Rotation(["x", "y", "z"].map(|a| pair(&format!("{name}_{a}_rad"))));
    let angle = |name: &str| {
        let (m, r) = pair(&format!("{name}_rad"));
        Joint::Angle(m, r)
    };
    let joints = [
        rotation("waist"),
        rotation("shoulder_r"),
        angle("elbow_r"),
        rotation("shoulder_l"),
        angle("elbow_l"),
    ];
    let wrists: Vec<[(usize, usize); 3]> = ["r", "l"]
        .iter()
        .map(|side| ["x", "y", "z"].map(|axis| pair(&format!("wrist_{side}_{axis}_m"))))
        .collect();
    let ref_t = reference.times();
    let mut c = Comparison {
        worst_joint_deg: 0.0,
        worst_joint_at: 0.0,
        worst_wrist_m: 0.0,
        compared: 0,
    };
    for (i, t) in main.times().into_iter().enumerate() {
        if t < from || t >= to || !main.valid(i) {
            continue;
        }
        let Some((lo, hi, w)) = bracket(reference, &ref_t, t) else {
            continue;
        };
        // A reference row with a gap holds a value rather than measuring it: nothing to
        // compare with there.
        if !reference.valid(lo) || !reference.valid(hi) {
            continue;
        }
        let (m, r_lo, r_hi) = (&main.rows[i], &reference.rows[lo], &reference.rows[hi]);
        let lerp = |rc: usize| r_lo[rc] + w * (r_hi[rc] - r_lo[rc]);
        c.compared += 1;
        for joint in &joints {
            let d = match joint {
                Joint::Angle(mc, rc) => (m[*mc] - lerp(*rc)).abs().to_degrees(),
                Joint::Rotation(cols) => {
                    let q_lo = quat_from_rotvec(cols.map(|(_, rc)| r_lo[rc]));
                    let q_hi = quat_from_rotvec(cols.map(|(_, rc)| r_hi[rc]));
                    // q and −q are one rotation: blend the pair on the same side.
                    let sign = if dot4(q_lo, q_hi) < 0.0 { -1.0 } else { 1.0 };
                    let q_ref: [f64; 4] =
                        std::array::from_fn(|k| (1.0 - w) * q_lo[k] + w * sign * q_hi[k]);
                    angle_between_deg(quat_from_rotvec(cols.map(|(mc, _)| m[mc])), q_ref)
                }
            };
            if d > c.worst_joint_deg || d.is_nan() {
                c.worst_joint_deg = d;
                c.worst_joint_at = t;
            }
        }
        for wrist in &wrists {
            let sq: f64 = wrist
                .iter()
                .map(|&(mc, rc)| (m[mc] - lerp(rc)).powi(2))
                .sum();
            if sq.sqrt() > c.worst_wrist_m || sq.is_nan() {
                c.worst_wrist_m = sq.sqrt();
            }
        }
    }
    c
}

impl Comparison {
    /// Adds a problem for a joint beyond 0.5° or a wrist beyond 0.5 cm (or a NaN).
    fn judge(&self, when: &str, problems: &mut Vec<String>) {
        eprintln!(
            "{when}: worst joint {:.3}° (t = {:.3} s), worst wrist {:.3} cm, {} frames",
            self.worst_joint_deg,
            self.worst_joint_at,
            100.0 * self.worst_wrist_m,
            self.compared
        );
        if self.worst_joint_deg > 0.5 || self.worst_joint_deg.is_nan() {
            problems.push(format!(
                "{when} a joint differs from the reference by {:.2}° (worst at t = {:.3} s; \
                 limit 0.5°)",
                self.worst_joint_deg, self.worst_joint_at
            ));
        }
        if self.worst_wrist_m > 0.005 || self.worst_wrist_m.is_nan() {
            problems.push(format!(
                "{when} a wrist differs from the reference by {:.2} cm (limit 0.5 cm)",
                100.0 * self.worst_wrist_m
            ));
        }
    }
}

/// Checks contract 1 on a reboot take: after the restart the solve matches a solve of only
/// the records after the restart, and frames inside the outage are flagged invalid.
fn check_reboot(tag: &str, take: &RebootTake, rebooted: &[usize]) {
    let dir = TempDir::new(tag);
    let take_path = dir.join("take.ubkrec");
    std::fs::write(&take_path, &take.recording).unwrap();
    let mut problems = Vec::new();

    // The restart: the last `connected` of each rebooted port (the reconnection after the
    // cut); the outage starts at its last `disconnected` before that.
    let events = events_of(&take_path);
    let last_event = |port: usize, what: &str, before: f64| {
        events
            .iter()
            .filter(|(p, t, text)| *p == port && text.starts_with(what) && *t < before)
            .map(|(_, t, _)| *t)
            .fold(None, |m: Option<f64>, t| Some(m.map_or(t, |m| m.max(t))))
    };
    // A rebooted board's filter starts cold with its first sample after the reconnection,
    // which can come well after the `connected` event on a loaded machine (the host sends
    // StartStreaming first): the restart is that first sample's arrival.
    // The reference below keeps each rebooted board's records from its reconnection on
    // (its hello included), the comparison starts after the last first sample.
    let samples = sample_arrivals(&take_path);
    let reconnections: Vec<Option<f64>> = rebooted
        .iter()
        .map(|&p| last_event(p, "connected", f64::INFINITY))
        .collect();
    let restarts: Vec<Option<f64>> = rebooted
        .iter()
        .zip(&reconnections)
        .map(|(&p, connected)| {
            let connected = (*connected)?;
            samples
                .iter()
                .find(|(port, t)| *port == p && *t >= connected)
                .map(|(_, t)| *t)
        })
        .collect();
    let restart_secs = if restarts.iter().all(|r| r.is_some_and(|t| t > 1.0)) {
        restarts.iter().flatten().fold(0.0_f64, |a, b| a.max(*b))
    } else {
        problems.push(format!(
            "the recording has no `connected` event after the reboot for every rebooted port \
             ({restarts:?}); using the relays' switch time"
        ));
        take.switched_secs + REBOOT_CUT_SECS
    };
    let outage_start = rebooted
        .iter()
        .filter_map(|&p| last_event(p, "disconnected", restart_secs))
        .fold(f64::INFINITY, f64::min)
        .min(restart_secs - REBOOT_CUT_SECS);

    // The reference: only the records after the restart, through the same CLI.
    // Each rebooted board's records from its own reconnection on; the other boards' all.
    let mut capture = Capture::read(&take_path).unwrap();
    let back_of = |port: usize| {
        rebooted
            .iter()
            .zip(&reconnections)
            .find(|(p, _)| **p == port)
            .map(|(_, back)| back.unwrap_or(restart_secs))
    };
    capture.retain_chunks(|c| back_of(c.port).is_none_or(|back| c.arrival_secs >= back));
    let reference_path = dir.join("after-restart.ubkrec");
    capture.write(&reference_path).unwrap();

    let main_csv = dir.join("take.csv");
    let reference_csv = dir.join("after-restart.csv");
    let solved = solve(&take_path, &main_csv);
    let solved_reference = solve(&reference_path, &reference_csv);
    if !solved.succeeded() || !solved_reference.succeeded() {
        fail_with(
            &["a solve failed".to_string()],
            &format!(
                "take: {}\nreference: {}",
                solved.describe(),
                solved_reference.describe()
            ),
        );
        return;
    }
    let main = Csv::read(&main_csv).unwrap();
    let reference = Csv::read(&reference_csv).unwrap();
    let main_t = main.times();

    // After the restart: every joint within 0.5°, both wrists within 0.5 cm, from 50 ms on.
    // A rebooted board's filter starts cold at the host's StartStreaming, as the firmware's
    // does, so its first orientations swing fast; there a solve on the take's time grid and
    // one on the reference's (a few ms apart) differ by the swing between them, not by the
    // reboot (as in ubk-host's tests/reboot.rs).
    let settled_secs = restart_secs + 0.05;
    let after = compare(&main, &reference, settled_secs, f64::INFINITY);
    after.judge("after the restart", &mut problems);
    // The reference also holds the other boards' records before the restart: count its
    // frames after it.
    let reference_after = reference
        .times()
        .iter()
        .filter(|t| **t >= settled_secs)
        .count();
    if (after.compared as f64) < 0.8 * reference_after as f64 {
        problems.push(format!(
            "only {} frames after the restart (t ≥ {restart_secs:.3} s) could be compared \
             with the reference's {} frames",
            after.compared, reference_after
        ));
    }
    // The control: before the reboot the take matches a solve of the records before it,
    // so a difference after the restart is the reboot's, not this comparison's.
    let mut before = Capture::read(&take_path).unwrap();
    before.retain_chunks(|c| c.arrival_secs < outage_start);
    let before_path = dir.join("before-reboot.ubkrec");
    before.write(&before_path).unwrap();
    let before_csv = dir.join("before-reboot.csv");
    let solved_before = solve(&before_path, &before_csv);
    match Csv::read(&before_csv) {
        Ok(csv) if solved_before.succeeded() => {
            let control = compare(&main, &csv, 0.5, outage_start - 0.5);
            control.judge("(control) before the reboot", &mut problems);
            if control.compared < 100 {
                problems.push(format!(
                    "(control) only {} frames before the reboot compared",
                    control.compared
                ));
            }
        }
        _ => problems.push(format!(
            "(control) the records before the reboot do not solve: {}",
            solved_before.describe()
        )),
    }

    // Inside the outage: `valid` = 0 until the last board is back, and each rebooted
    // segment's own flag until its own board is back.
    let mut flags = vec![("valid".to_string(), restart_secs)];
    flags.extend(rebooted.iter().zip(&restarts).map(|(&p, back)| {
        (
            format!("valid_{}", Segment::ALL[p].name()),
            back.unwrap_or(restart_secs),
        )
    }));
    for (flag, back_secs) in &flags {
        let Some(c) = main.col(flag) else {
            problems.push(format!("the CSV has no `{flag}` column"));
            continue;
        };
        let inside: Vec<usize> = (0..main.rows.len())
            .filter(|&i| main_t[i] > outage_start + 0.1 && main_t[i] < *back_secs)
            .collect();
        let wrong = inside.iter().filter(|&&i| main.rows[i][c] != 0.0).count();
        if wrong > 0 {
            problems.push(format!(
                "{wrong} of {} frames inside the outage ({outage_start:.2}–{back_secs:.2} s) \
                 have `{flag}` ≠ 0",
                inside.len()
            ));
        }
    }
    fail_with(
        &problems,
        &format!(
            "record: {}\nsolve: {}",
            take.record,
            solved.stderr.trim_end()
        ),
    );
}

#[test]
fn reboot_of_all_six_boards_mid_take_solves_as_the_records_after_it() {
    let _slot = real_time_slot();
    let take = all_six_reboot_take().as_ref().unwrap();
    check_reboot("reboot-all", take, &[0, 1, 2, 3, 4, 5]);
}

#[test]
fn reboot_of_one_board_mid_take_solves_as_the_records_after_it() {
    let _slot = real_time_slot();
    let rebooted = [3]; // forearm_r
    let take = record_reboot_take("reboot-one-take", &rebooted).unwrap();
    check_reboot("reboot-one", &take, &rebooted);
}

#[test]
fn reboot_mid_take_keeps_time_in_the_bvh_export() {
    let _slot = real_time_slot();
    let take = all_six_reboot_take().as_ref().unwrap();
    let dir = TempDir::new("reboot-bvh");
    let take_path = dir.join("take.ubkrec");
    std::fs::write(&take_path, &take.recording).unwrap();
    let (csv_path, bvh_path) = (dir.join("take.csv"), dir.join("take.bvh"));
    let csv_run = solve(&take_path, &csv_path);
    let bvh_run = solve(&take_path, &bvh_path);
    assert!(
        csv_run.succeeded() && bvh_run.succeeded(),
        "csv: {}\nbvh: {}",
        csv_run.describe(),
        bvh_run.describe()
    );
    let times = Csv::read(&csv_path).unwrap().times();
    let (first, last) = (times[0], times[times.len() - 1]);
    let bvh = std::fs::read_to_string(&bvh_path).unwrap();
    let field = |name: &str| {
        bvh.lines()
            .find_map(|l| l.trim().strip_prefix(name))
            .map(|v| v.trim().to_string())
            .unwrap_or_default()
    };
    let frames: f64 = field("Frames:").parse().unwrap();
    let expected = (last - first) / TICK_SECS + 1.0;
    let mut problems = Vec::new();
    // Without the boards back after the reboot there is no outage inside the export to
    // keep time across.
    if last - first < REBOOT_TAKE_SECS - 3.0 {
        problems.push(format!(
            "the solve spans only {first:.2}–{last:.2} s of a {REBOOT_TAKE_SECS} s take"
        ));
    }
    if field("Frame Time:") != "0.005000" {
        problems.push(format!(
            "Frame Time: {} (the boards' 5 ms period is 0.005000)",
            field("Frame Time:")
        ));
    }
    if (frames - expected).abs() > 1.0 {
        problems.push(format!(
            "{frames} frames for {first:.3}–{last:.3} s at 5 ms: {expected:.1} expected \
             (the outage must keep its frames, so that time runs true)"
        ));
    }
    fail_with(&problems, &bvh_run.describe());
}

// ---------------------------------------------------------------------------------------
// 2: `ubk record` failures.

/// Checks a `ubk record` that must fail: non-zero exit within `limit`, a stderr line that
/// contains one of `names`, and no recording at `out`.
fn expect_record_failure(run: &Run, limit: Duration, names: &[String], out: &Path) {
    let mut problems = Vec::new();
    if !run.failed() {
        problems.push("`ubk record` did not exit non-zero".to_string());
    }
    if run.elapsed > limit {
        problems.push(format!(
            "it took {:.1} s (limit {:.1} s)",
            run.elapsed.as_secs_f64(),
            limit.as_secs_f64()
        ));
    }
    if !run
        .stderr
        .lines()
        .any(|l| names.iter().any(|n| l.contains(n.as_str())))
    {
        problems.push(format!("no stderr line names {names:?}"));
    }
    if out.exists() {
        problems.push(format!("a recording was left at {}", out.display()));
    }
    fail_with(&problems, &run.describe());
}

fn record_failure_on_port(tag: &str, port: &Path) {
    let dir = TempDir::new(tag);
    let out = dir.join("x.ubkrec");
    let run = run(
        record_cmd(&[port.display().to_string()], &out, 8.0),
        Duration::from_secs(20),
    );
    expect_record_failure(
        &run,
        Duration::from_secs(6),
        &[port.display().to_string()],
        &out,
    );
}

#[test]
fn record_on_a_nonexistent_port_fails_naming_it() {
    record_failure_on_port("nonexistent", Path::new("/nonexistent/ubk-board0"));
}

#[test]
fn record_on_a_regular_file_fails_naming_it() {
    let dir = TempDir::new("regular-file-port");
    let port = dir.join("not-a-port");
    std::fs::write(&port, b"not a serial device").unwrap();
    record_failure_on_port("regular-file", &port);
}

#[test]
fn record_on_a_directory_fails_naming_it() {
    let dir = TempDir::new("directory-port");
    record_failure_on_port("directory", &dir.0);
}

/// A port that opens but never sends a valid frame, with `--connect-timeout 3`.
fn record_failure_on_silent_port(tag: &str, port: &Path) {
    let dir = TempDir::new(tag);
    let out = dir.join("x.ubkrec");
    let mut cmd = record_cmd(&[port.display().to_string()], &out, 8.0);
    cmd.arg("--connect-timeout").arg("3");
    let run = run(cmd, Duration::from_secs(20));
    expect_record_failure(
        &run,
        Duration::from_secs(6),
        &[port.display().to_string()],
        &out,
    );
}

#[test]
fn record_on_a_port_that_never_sends_a_frame_fails_after_the_connect_timeout() {
    let _slot = real_time_slot();
    let dir = TempDir::new("silent");
    let nobody = PtyPort::open(Some(&dir.join("nobody"))).unwrap();
    let relay = Relay::spawn(nobody.host_path(), &dir.join("relay"), 1).unwrap();
    record_failure_on_silent_port("silent-record", relay.path());
    relay.stop();
    nobody.vanish();
}

#[test]
fn record_on_a_stalled_port_fails_after_the_connect_timeout() {
    let _slot = real_time_slot();
    let dir = TempDir::new("stalled");
    let rig = PtyRig::spawn(
        RigConfig::realistic(MotionScript::ArmStill, 3),
        &dir.join("rig"),
    )
    .unwrap();
    let relay = Relay::spawn(&rig.paths()[0], &dir.join("relay"), 1).unwrap();
    relay.stall(60.0);
    record_failure_on_silent_port("stalled-record", relay.path());
    relay.stop();
    rig.stop();
}

#[test]
fn record_to_an_existing_output_fails_before_calibrating() {
    let _slot = real_time_slot();
    let dir = TempDir::new("out-exists");
    let rig = PtyRig::spawn(
        RigConfig::realistic(MotionScript::ArmStill, 4),
        &dir.join("rig"),
    )
    .unwrap();
    let out = dir.join("exists.ubkrec");
    std::fs::write(&out, b"an earlier take").unwrap();
    let mut cmd = record_cmd(&with_segments(rig.paths()), &out, 2.0);
    cmd.arg("--calibrate").arg("5");
    let run = run(cmd, Duration::from_secs(30));
    rig.stop();
    let mut problems = Vec::new();
    if !run.failed() {
        problems.push("`ubk record` did not exit non-zero".to_string());
    }
    if run.elapsed > Duration::from_secs(2) {
        problems.push(format!(
            "it took {:.1} s: it must fail at once, before calibrating (limit 2 s)",
            run.elapsed.as_secs_f64()
        ));
    }
    // The hold prompt: a refusal may well mention calibrating, the prompt only a start.
    if run.stderr.contains("hold the N-pose") {
        problems.push("it began to calibrate first".to_string());
    }
    if !run
        .stderr
        .lines()
        .any(|l| l.contains(&out.display().to_string()))
    {
        problems.push(format!("no stderr line names {}", out.display()));
    }
    if std::fs::read(&out).ok().as_deref() != Some(b"an earlier take".as_slice()) {
        problems.push("the existing file was changed".to_string());
    }
    fail_with(&problems, &run.describe());
}

#[test]
fn record_of_zero_seconds_fails() {
    let _slot = real_time_slot();
    let dir = TempDir::new("zero-secs");
    let port = PtyPort::open(Some(&dir.join("board"))).unwrap();
    let out = dir.join("x.ubkrec");
    let run = run(
        record_cmd(&[port.host_path().display().to_string()], &out, 0.0),
        Duration::from_secs(20),
    );
    // The argument at fault itself, or the output or port it will not use.
    expect_record_failure(
        &run,
        Duration::from_secs(3),
        &[
            "--secs".to_string(),
            out.display().to_string(),
            port.host_path().display().to_string(),
        ],
        &out,
    );
    port.vanish();
}

#[test]
fn record_on_a_full_disk_fails_naming_the_file_and_keeps_what_it_wrote() {
    let _slot = real_time_slot();
    let dir = TempDir::new("disk-full");
    let rig = PtyRig::spawn(
        RigConfig::realistic(MotionScript::Random { seed: 3 }, 5),
        &dir.join("rig"),
    )
    .unwrap();
    let out = dir.join("full.ubkrec");
    let mut cmd = record_cmd(&with_segments(rig.paths()), &out, 8.0);
    // SAFETY: between fork and exec the closure only makes two system calls (setrlimit,
    // sigaction), both async-signal-safe; it allocates nothing.
    unsafe {
        cmd.pre_exec(|| {
            // About four seconds of six boards: the write fails mid-take with EFBIG, as on
            // a full disk, instead of the process being killed by SIGXFSZ.
            nix::sys::resource::setrlimit(
                nix::sys::resource::Resource::RLIMIT_FSIZE,
                200_000,
                200_000,
            )?;
            nix::sys::signal::signal(
                nix::sys::signal::Signal::SIGXFSZ,
                nix::sys::signal::SigHandler::SigIgn,
            )?;
            Ok(())
        });
    }
    let run = run(cmd, Duration::from_secs(30));
    rig.stop();
    let mut problems = Vec::new();
    if !run.failed() {
        problems.push("`ubk record` did not exit non-zero on a failed write".to_string());
    }
    if !run
        .stderr
        .lines()
        .any(|l| l.contains(&out.display().to_string()))
    {
        problems.push(format!("no stderr line names {}", out.display()));
    }
    match Capture::read(&out) {
        Ok(c) if !c.chunks.is_empty() => {}
        Ok(_) => problems.push("the recording left behind holds no frames".to_string()),
        Err(e) => problems.push(format!("the recording left behind does not read back: {e}")),
    }
    fail_with(&problems, &run.describe());
}

// ---------------------------------------------------------------------------------------
// 3: lost hellos.

#[test]
fn lost_hellos_on_a_lossy_link_are_asked_again() {
    let _slot = real_time_slot();
    let dir = TempDir::new("lost-hello");
    let rig = PtyRig::spawn(
        RigConfig::realistic(MotionScript::Random { seed: 5 }, 6),
        &dir.join("rig"),
    )
    .unwrap();
    let relays = relays_on(rig.paths(), &dir, 200);
    // Everything is lost while the host first asks (the hellos of its opening and of the
    // recording's start), so only asking again can identify a board; then 30 % of chunks.
    for r in &relays {
        r.set_faults(RelayFaults {
            drop_chunk_prob: 1.0,
            ..RelayFaults::default()
        });
    }
    let out = dir.join("lossy.ubkrec");
    let running = start(record_cmd(&plain(&relay_paths(&relays)), &out, 8.0));
    std::thread::sleep(Duration::from_millis(1500));
    for r in &relays {
        r.set_faults(RelayFaults {
            drop_chunk_prob: 0.3,
            ..RelayFaults::default()
        });
    }
    let record = running.finish(Duration::from_secs(30));
    drop(relays);
    rig.stop();
    assert!(record.succeeded(), "{}", record.describe());
    let csv = dir.join("lossy.csv");
    let solved = solve(&out, &csv);
    assert!(
        solved.succeeded(),
        "every segment must have data\nrecord: {}\nsolve: {}",
        record.describe(),
        solved.describe()
    );
    let csv = Csv::read(&csv).unwrap();
    let mut problems = Vec::new();
    for s in Segment::ALL {
        let name = format!("valid_{}", s.name());
        let Some(c) = csv.col(&name) else {
            problems.push(format!("the CSV has no `{name}` column"));
            continue;
        };
        let ones = csv.rows.iter().filter(|r| r[c] == 1.0).count();
        if ones * 2 <= csv.rows.len() {
            problems.push(format!(
                "`{name}` is 1 in only {ones} of {} rows",
                csv.rows.len()
            ));
        }
    }
    fail_with(&problems, &record.describe());
}

// ---------------------------------------------------------------------------------------
// 4: stale bytes between two recordings.

#[test]
fn stale_bytes_from_before_a_second_record_are_not_solved() {
    let _slot = real_time_slot();
    let dir = TempDir::new("stale");
    let mut config = RigConfig::realistic(MotionScript::Random { seed: 8 }, 7);
    config.link = LinkFaultConfig::PERFECT;
    let rig = PtyRig::spawn(config, &dir.join("rig")).unwrap();
    let ports = with_segments(rig.paths());
    let first = run(
        record_cmd(&ports, &dir.join("first.ubkrec"), 2.0),
        Duration::from_secs(20),
    );
    assert!(first.succeeded(), "{}", first.describe());
    // The boards keep streaming into ports nobody reads.
    std::thread::sleep(Duration::from_secs(5));
    let second_path = dir.join("second.ubkrec");
    let second = run(
        record_cmd(&ports, &second_path, 3.0),
        Duration::from_secs(20),
    );
    rig.stop();
    assert!(second.succeeded(), "{}", second.describe());
    let csv_path = dir.join("second.csv");
    let solved = solve(&second_path, &csv_path);
    assert!(solved.succeeded(), "{}", solved.describe());
    let csv = Csv::read(&csv_path).unwrap();
    let mut problems = Vec::new();
    match csv.col("valid") {
        None => problems.push("the CSV has no `valid` column".to_string()),
        Some(c) => {
            // Between the first and the last frame with every board in: on a loaded machine
            // the six boards' first (and last read) samples can be a few hundred ms apart, and
            // the frames outside are gaps by design, not stale bytes.
            let first_full = csv.rows.iter().position(|r| r[c] != 0.0).unwrap_or(0);
            let last_full = csv.rows.iter().rposition(|r| r[c] != 0.0).unwrap_or(0);
            let rows = &csv.rows[first_full..=last_full.max(first_full)];
            let gaps = rows.iter().filter(|r| r[c] == 0.0).count();
            if rows.len() < csv.rows.len() / 2 || gaps as f64 >= 0.05 * rows.len() as f64 {
                problems.push(format!(
                    "{gaps} of the {} frames between the first and the last complete one \
                     (frames {first_full}–{last_full} of {}) have a gap (limit 5 %)",
                    rows.len(),
                    csv.rows.len()
                ));
            }
        }
    }
    for p in rig_ports(&ports) {
        match summary_of(&second.stderr, &p) {
            Ok(s) if s.lost_pct < 1.0 => {}
            Ok(s) => problems.push(format!("{}: lost {} % of samples", p.display(), s.lost_pct)),
            Err(e) => problems.push(e),
        }
    }
    fail_with(&problems, &second.describe());
}

/// The paths of `PATH=segment` port arguments.
fn rig_ports(ports: &[String]) -> Vec<PathBuf> {
    ports
        .iter()
        .map(|p| PathBuf::from(p.rsplit_once('=').map_or(p.as_str(), |(a, _)| a)))
        .collect()
}

// ---------------------------------------------------------------------------------------
// 5: the summary's counters.

#[test]
fn corrupted_bytes_are_counted_as_crc_or_framing_errors() {
    let _slot = real_time_slot();
    let dir = TempDir::new("corrupt");
    let rig = PtyRig::spawn(
        RigConfig::realistic(MotionScript::Random { seed: 9 }, 8),
        &dir.join("rig"),
    )
    .unwrap();
    let relays = relays_on(rig.paths(), &dir, 300);
    for r in &relays {
        r.set_faults(RelayFaults {
            corrupt_byte_prob: 0.002,
            ..RelayFaults::default()
        });
    }
    let paths = relay_paths(&relays);
    let record = run(
        record_cmd(&with_segments(&paths), &dir.join("corrupt.ubkrec"), 5.0),
        Duration::from_secs(30),
    );
    let corrupted: Vec<u64> = relays
        .iter()
        .map(|r| r.counters().bytes_corrupted)
        .collect();
    drop(relays);
    rig.stop();
    assert!(record.succeeded(), "{}", record.describe());
    let mut problems = Vec::new();
    for (p, n) in paths.iter().zip(&corrupted) {
        match summary_of(&record.stderr, p) {
            Ok(s) if s.crc_errors + s.framing_errors > 0 => {}
            Ok(s) => problems.push(format!(
                "{}: {n} bytes corrupted, but {} CRC and {} framing errors reported",
                p.display(),
                s.crc_errors,
                s.framing_errors
            )),
            Err(e) => problems.push(e),
        }
    }
    fail_with(&problems, &record.describe());
}

#[test]
fn a_two_second_stall_is_counted_as_about_400_lost_samples() {
    let _slot = real_time_slot();
    let dir = TempDir::new("stall");
    let rig = PtyRig::spawn(
        RigConfig::realistic(MotionScript::Random { seed: 10 }, 9),
        &dir.join("rig"),
    )
    .unwrap();
    let relays = relays_on(rig.paths(), &dir, 400);
    let paths = relay_paths(&relays);
    let running = start(record_cmd(
        &with_segments(&paths),
        &dir.join("stall.ubkrec"),
        6.0,
    ));
    std::thread::sleep(Duration::from_secs(2));
    relays[2].stall(2.0);
    let record = running.finish(Duration::from_secs(30));
    drop(relays);
    rig.stop();
    assert!(record.succeeded(), "{}", record.describe());
    let s = summary_of(&record.stderr, &paths[2]);
    let ok = s.as_ref().is_ok_and(|s| (300..=600).contains(&s.lost));
    assert!(
        ok,
        "{s:?}: about 400 lost samples expected\n{}",
        record.describe()
    );
}
