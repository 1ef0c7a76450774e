//! The QEMU board streams what the host expects (issue 5): the firmware, built for the
//! Cortex-M3 and run on QEMU's lm3s6965evb, replays raw sensor counts, and its orientations
//! must be bit-identical to `ubk_core::fusion` run here over the same counts; its commands
//! must be answered; and it keeps a sensor calibration written to it across a reset, and
//! fuses with it as the host's re-fusion of the recorded bytes does.
//!
//! Needs `qemu-system-arm` and the QEMU board's release ELF, so it is `#[ignore]`d in the
//! plain workspace run; `firmware/scripts/ci.sh` builds the ELF and runs it with
//! `cargo test -p ubk-e2e --test firmware_qemu -- --ignored --nocapture`.
//!
//! Input: the first 20 s of a BROAD trial (`UBK_FIRMWARE_TRIAL`, default
//! `21_undisturbed_fast_combined`, read from `../shared/data/broad` at run time, or from
//! `$UBK_SHARED_DIR/data/broad`), resampled
//! to 200 Hz with the magnetometer at 50 Hz and quantised to the board's raw counts; or, when
//! the shared folder is absent, the same length of `ubk_node::replay::Synthetic` motion.
//!
//! Where `qemu-system-arm` is not installed, each test prints one line saying it was skipped
//! and passes; where the shared folder is missing, it says it runs on synthetic motion.
//! `UBK_REQUIRE_SHARED=1` (set by `scripts/test-all.sh`, so CI runs them in full) turns
//! both into failures. A shared folder without the trial is always a failure.

use std::ffi::OsStr;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command as Process, Stdio};
use std::time::Instant;

use ubk_core::fusion::{Fusion, FusionConfig};
use ubk_host::capture::{Capture, Chunk};
use ubk_host::refuse::{ScaleCorrection, refuse_capture};
use ubk_node::convert::{MAG_NONE, SiScales, board_scales, mag_is_overflow};
use ubk_node::node::sample_period_secs;
use ubk_node::replay::{self, Header, Record, SiSample, Synthetic};
use ubk_proto::{
    Action, CalibrationParts, Command, Decoder, Hello, MAX_FRAME_LEN, Message, NackReason,
    Quaternion, SensorCalibration, Sensors, Streams, encode_frame, encode_payload_frame, msg_type,
};

const RATE_HZ: u16 = 200;
const MAG_EVERY: usize = 4;
const SECONDS: usize = 20;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Set to `1` to make a missing shared folder or QEMU fail these tests instead of letting
/// them skip (QEMU) or fall back to synthetic motion (the shared folder).
const REQUIRE_SHARED_ENV: &str = "UBK_REQUIRE_SHARED";

/// What to do about `missing` (a sentence naming what is missing and where), given
/// `UBK_REQUIRE_SHARED`: `Ok(line)` to print and go on without it, `Err(line)` to fail with.
fn when_missing(missing: &str, instead: &str, require: Option<&OsStr>) -> Result<String, String> {
    match require.map(OsStr::to_string_lossy).as_deref() {
        None | Some("" | "0") => Ok(format!(
            "{missing}; {instead} ({REQUIRE_SHARED_ENV}=1 makes this a failure)"
        )),
        Some("1") => Err(format!("{missing}; {REQUIRE_SHARED_ENV}=1 requires it")),
        Some(other) => Err(format!(
            "{REQUIRE_SHARED_ENV} must be 1 or 0, not {other:?}; {missing}"
        )),
    }
}

/// Prints `line` where `cargo test` shows it for a passing test too, or fails with it.
fn go_on_without(verdict: Result<String, String>) {
    match verdict {
        // Straight to stderr, in one write: the harness captures `eprintln!` of a passing test.
        Ok(line) => {
            let _ = std::io::stderr().write_all(format!("{line}\n").as_bytes());
        }
        Err(line) => panic!("{line}"),
    }
}

/// Whether `program --version` runs.
fn installed(program: &str) -> bool {
    Process::new(program)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// `false` (after the skip line) when `qemu-system-arm` is missing and not required.
fn qemu_or_skip(test: &str) -> bool {
    if installed("qemu-system-arm") {
        return true;
    }
    let missing = format!(
        "firmware_qemu::{test}: qemu-system-arm is not installed (apt-get install \
         qemu-system-arm, or run scripts/setup.sh)"
    );
    go_on_without(when_missing(
        &missing,
        "skipped",
        std::env::var_os(REQUIRE_SHARED_ENV).as_deref(),
    ));
    false
}

/// SI samples at `RATE_HZ` and a description of where they came from.
fn input_samples(test: &str) -> (Vec<SiSample>, String) {
    let n = SECONDS * usize::from(RATE_HZ);
    let trial = std::env::var("UBK_FIRMWARE_TRIAL")
        .unwrap_or_else(|_| "21_undisturbed_fast_combined".to_owned());
    let shared = ubk_eval::shared_dir(&repo_root());
    if !shared.is_dir() {
        let missing = format!(
            "firmware_qemu::{test}: no shared folder at {} (BROAD trial {trial} is read from \
             its data/broad: put the workplace's shared/ beside the clone, or set \
             UBK_SHARED_DIR)",
            shared.display()
        );
        go_on_without(when_missing(
            &missing,
            "running on synthetic motion instead",
            std::env::var_os(REQUIRE_SHARED_ENV).as_deref(),
        ));
        return (
            Synthetic::new(RATE_HZ).take(n).collect(),
            "synthetic motion (no shared folder)".to_owned(),
        );
    }
    let path = shared.join(format!("data/broad/{trial}.csv.gz"));
    let Some((src, period)) = read_broad(&path) else {
        panic!(
            "cannot read BROAD trial {} (missing, or not BROAD's gzip CSV); set \
             UBK_FIRMWARE_TRIAL to a trial in {}",
            path.display(),
            shared.join("data/broad").display()
        );
    };
    let out: Vec<SiSample> = (0..n)
        .map_while(|k| replay::interpolate(&src, period, k as f64 / f64::from(RATE_HZ)))
        .collect();
    (out, format!("BROAD {trial}"))
}

/// The IMU columns of a BROAD trial (`t_s, gyr_x..z, acc_x..z, mag_x..z, …`) and its
/// sample period; `None` if the file is missing or unreadable.
fn read_broad(path: &Path) -> Option<(Vec<SiSample>, f64)> {
    use std::io::BufRead;
    let file = std::fs::File::open(path).ok()?;
    let reader = std::io::BufReader::new(flate2::read::GzDecoder::new(file));
    let mut samples = Vec::new();
    let mut times = Vec::new();
    for line in reader.lines().skip(1) {
        let line = line.ok()?;
        let v: Vec<f64> = line
            .split(',')
            .take(10)
            .map(|x| x.trim().parse().unwrap_or(f64::NAN))
            .collect();
        if v.len() < 10 {
            return None;
        }
        let f = |i: usize| v[i] as f32;
        times.push(v[0]);
        samples.push(SiSample {
            gyro_rad_s: [f(1), f(2), f(3)],
            accel_m_s2: [f(4), f(5), f(6)],
            mag_ut: [f(7), f(8), f(9)],
        });
    }
    let period = (times.last()? - times.first()?) / (times.len() - 1) as f64;
    Some((samples, period))
}

fn replay_records(samples: &[SiSample]) -> Vec<Record> {
    let scales = SiScales::new(&board_scales());
    samples
        .iter()
        .enumerate()
        .map(|(k, s)| replay::record_from_si(s, &scales, k % MAG_EVERY == 0))
        .collect()
}

fn replay_file(records: &[Record]) -> Vec<u8> {
    let mut bytes = Header {
        rate_hz: RATE_HZ,
        count: records.len() as u32,
    }
    .encode()
    .to_vec();
    for r in records {
        bytes.extend_from_slice(&r.encode());
    }
    bytes
}

fn frame(m: &Message) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(m, &mut buf).expect("frame");
    buf[..n].to_vec()
}

/// The commands the host sends, in order.
fn commands() -> Vec<u8> {
    let cmd = |id, action| frame(&Message::Command(Command { id, action }));
    let mut bytes = Vec::new();
    bytes.extend(cmd(
        1,
        Action::StartStreaming {
            rate_hz: RATE_HZ,
            streams: Streams::ORIENTATION | Streams::RAW | Streams::STATUS,
        },
    ));
    bytes.extend(cmd(2, Action::GetInfo));
    bytes.extend(cmd(
        3,
        Action::SetTime {
            t_micros: 7_000_000,
        },
    ));
    let mut unknown = [0u8; MAX_FRAME_LEN];
    let n = encode_payload_frame(&[0xF3, 4], &mut unknown).expect("frame");
    bytes.extend_from_slice(&unknown[..n]);
    bytes.extend(cmd(
        5,
        Action::StartStreaming {
            rate_hz: 0,
            streams: Streams::ORIENTATION,
        },
    ));
    bytes
}

/// ubk-core's fusion on the host over the same counts, converted the firmware's way.
fn host_fusion(records: &[Record]) -> Vec<[f32; 4]> {
    let si = SiScales::new(&board_scales());
    let mut f = Fusion::new(FusionConfig::DEFAULT, sample_period_secs(RATE_HZ)).expect("fusion");
    records
        .iter()
        .map(|r| {
            // Rejected samples leave the state as it was, on both sides alike.
            let _ = f.update_imu(si.gyro_rad_s(r.gyro), si.accel_m_s2(r.accel));
            if r.flags & replay::FLAG_MAG != 0 && !mag_is_overflow(&r.mag) {
                let _ = f.update_mag(si.mag_micro_tesla(r.mag));
            }
            let q = f.world_from_sensor();
            [q.w, q.x, q.y, q.z]
        })
        .collect()
}

fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ubk-qemu-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let _ = std::fs::remove_file(dir.join("ubk-quat.bin"));
    dir
}

/// Runs the QEMU board in `dir` with `replay` and `commands` on UART0's input; returns
/// UART0's output and the wall time.
fn run_qemu(
    elf: &Path,
    dir: &Path,
    replay: &[u8],
    commands: &[u8],
) -> (Vec<u8>, std::time::Duration) {
    std::fs::write(dir.join("ubk-replay.bin"), replay).expect("replay");
    std::fs::write(dir.join("commands.bin"), commands).expect("commands");
    let started = Instant::now();
    let output = Process::new("timeout")
        .arg("300")
        .arg("qemu-system-arm")
        .args([
            "-cpu",
            "cortex-m3",
            "-machine",
            "lm3s6965evb",
            "-display",
            "none",
        ])
        .args(["-icount", "shift=0,align=off,sleep=off"])
        .args(["-semihosting-config", "enable=on,target=native"])
        .args(["-serial", "stdio", "-kernel"])
        .arg(elf)
        .current_dir(dir)
        .stdin(std::fs::File::open(dir.join("commands.bin")).expect("commands"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .expect("run qemu-system-arm (apt-get install qemu-system-arm)");
    let wall = started.elapsed();
    assert!(
        output.status.success(),
        "QEMU run failed ({}): {}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    (output.stdout, wall)
}

fn decode(decoder: &mut Decoder, bytes: &[u8]) -> Vec<Message> {
    let mut input = bytes;
    let mut messages = Vec::new();
    while let Some(r) = decoder.feed(&mut input) {
        messages.push(r.expect("every frame from the board decodes"));
    }
    messages
}

fn elf_path() -> PathBuf {
    std::env::var_os("UBK_FIRMWARE_QEMU_ELF")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("firmware/target/thumbv7m-none-eabi/release/ubk-qemu"))
}

#[test]
#[ignore = "needs qemu-system-arm and the QEMU board ELF: run by firmware/scripts/ci.sh"]
fn qemu_board_streams_host_identical_orientations_and_answers_commands() {
    const TEST: &str = "qemu_board_streams_host_identical_orientations_and_answers_commands";
    if !qemu_or_skip(TEST) {
        return;
    }
    let elf = elf_path();
    assert!(
        elf.exists(),
        "no firmware ELF at {} (build it: firmware/scripts/ci.sh)",
        elf.display()
    );
    let (samples, source) = input_samples(TEST);
    let records = replay_records(&samples);
    assert_eq!(records.len(), SECONDS * usize::from(RATE_HZ));

    let dir = temp_dir("stream");
    let (stdout, wall) = run_qemu(&elf, &dir, &replay_file(&records), &commands());
    let output_len = stdout.len();

    // Decode UART0.
    let mut decoder = Decoder::new();
    let messages = decode(&mut decoder, &stdout);
    let stats = *decoder.stats();
    assert_eq!(stats.damaged_frames(), 0);
    assert_eq!(stats.missed_samples, 0);
    assert!(
        matches!(messages.first(), Some(Message::Hello(_))),
        "hello first"
    );

    // Commands: acknowledged or rejected with the right reason.
    let acks: Vec<(u8, u8)> = messages
        .iter()
        .filter_map(|m| match m {
            Message::Ack(a) => Some((a.command_id, a.command_type)),
            _ => None,
        })
        .collect();
    assert_eq!(
        acks,
        [
            (1, msg_type::START_STREAMING),
            (2, msg_type::GET_INFO),
            (3, msg_type::SET_TIME)
        ]
    );
    let nacks: Vec<(u8, NackReason)> = messages
        .iter()
        .filter_map(|m| match m {
            Message::Nack(n) => Some((n.command_id, n.reason)),
            _ => None,
        })
        .collect();
    assert_eq!(
        nacks,
        [
            (4, NackReason::UnknownCommand),
            (5, NackReason::InvalidArgument)
        ]
    );
    let hellos = messages
        .iter()
        .filter(|m| matches!(m, Message::Hello(_)))
        .count();
    assert_eq!(hellos, 2, "boot hello and GetInfo's");

    // The raw stream is the replay, count for count.
    let raw: Vec<_> = messages
        .iter()
        .filter_map(|m| match m {
            Message::RawSample(r) => Some(*r),
            _ => None,
        })
        .collect();
    assert_eq!(raw.len(), records.len());
    for (r, rec) in raw.iter().zip(&records) {
        assert_eq!(r.accel, rec.accel);
        assert_eq!(r.gyro, rec.gyro);
        let mag = if rec.flags & replay::FLAG_MAG != 0 {
            rec.mag
        } else {
            MAG_NONE
        };
        assert_eq!(r.mag, mag);
    }

    // Orientations: full f32 bits (semihosting dump) and the wire's packed quaternions.
    let expected = host_fusion(&records);
    let dump = std::fs::read(dir.join("ubk-quat.bin")).expect("ubk-quat.bin from the board");
    assert_eq!(dump.len(), 16 * records.len());
    let mut first_mismatch = None;
    for (k, (chunk, e)) in dump.chunks_exact(16).zip(&expected).enumerate() {
        let got: Vec<u32> = chunk
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        let want: Vec<u32> = e.iter().map(|v| v.to_bits()).collect();
        if got != want && first_mismatch.is_none() {
            first_mismatch = Some((k, got, want));
        }
    }
    assert_eq!(
        first_mismatch, None,
        "firmware and host fusion differ (sample, got, want)"
    );
    let samples_on_wire: Vec<_> = messages
        .iter()
        .filter_map(|m| match m {
            Message::Sample(s) => Some(s.world_from_sensor),
            _ => None,
        })
        .collect();
    let expected_packed: Vec<_> = expected
        .iter()
        .map(|q| Quaternion::from_wxyz(*q).pack().expect("unit quaternion"))
        .collect();
    assert_eq!(samples_on_wire, expected_packed);

    // The host's offline re-fusion of the recorded raw stream gives the board's samples bit
    // for bit (the clock step of SetTime mid-stream included).
    let capture = Capture {
        ports: vec!["qemu".into()],
        chunks: stdout
            .split_inclusive(|b| *b == 0)
            .map(|bytes| Chunk {
                port: 0,
                arrival_secs: 0.0,
                bytes: bytes.to_vec(),
            })
            .collect(),
        ..Capture::default()
    };
    let (_, reports) = refuse_capture(&capture, ScaleCorrection::None);
    let report = &reports[0];
    assert_eq!(
        (report.compared, report.identical, report.restarts),
        (records.len(), records.len(), 0),
        "{report}"
    );
    let statuses = messages
        .iter()
        .filter(|m| matches!(m, Message::Status(_)))
        .count();
    assert_eq!(statuses, SECONDS);

    println!(
        "firmware_qemu: {} samples of {source}: {} frames, {} bytes from UART0, orientations \
         bit-identical to the host (and to its offline re-fusion of the raw stream), 3 acks + \
         2 nacks as expected; QEMU wall time {:.2} s",
        records.len(),
        messages.len(),
        output_len,
        wall.as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A QEMU board driven interactively: commands go to UART0 as the test goes (so that those
/// after a reset reach the restarted board, not the one about to reset), and its output is
/// decoded as it arrives.
struct LiveQemu {
    child: std::process::Child,
    stdin: Option<std::process::ChildStdin>,
    output: std::sync::mpsc::Receiver<Vec<u8>>,
    decoder: Decoder,
    /// Every byte from UART0 so far.
    bytes: Vec<u8>,
    /// Decoded, not yet looked at.
    pending: std::collections::VecDeque<Message>,
    /// Everything looked at, for the failure message.
    seen: Vec<Message>,
}

impl LiveQemu {
    fn start(elf: &Path, dir: &Path, replay: &[u8]) -> Self {
        std::fs::write(dir.join("ubk-replay.bin"), replay).expect("replay");
        let mut child = Process::new("timeout")
            .arg("300")
            .arg("qemu-system-arm")
            .args(["-cpu", "cortex-m3", "-machine", "lm3s6965evb"])
            .args(["-display", "none"])
            .args(["-icount", "shift=0,align=off,sleep=off"])
            .args(["-semihosting-config", "enable=on,target=native"])
            .args(["-serial", "stdio", "-kernel"])
            .arg(elf)
            .current_dir(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("run qemu-system-arm (apt-get install qemu-system-arm)");
        let stdin = child.stdin.take();
        let mut stdout = child.stdout.take().expect("QEMU's stdout");
        let (tx, output) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            use std::io::Read;
            let mut buf = [0u8; 4096];
            while let Ok(n) = stdout.read(&mut buf) {
                if n == 0 || tx.send(buf[..n].to_vec()).is_err() {
                    break;
                }
            }
        });
        Self {
            child,
            stdin,
            output,
            decoder: Decoder::new(),
            bytes: Vec::new(),
            pending: Default::default(),
            seen: Vec::new(),
        }
    }

    fn send(&mut self, id: u8, action: Action) {
        let bytes = frame(&Message::Command(Command { id, action }));
        let stdin = self.stdin.as_mut().expect("QEMU's stdin");
        stdin.write_all(&bytes).expect("write to QEMU");
        stdin.flush().expect("flush to QEMU");
    }

    /// The next message from the board (fails after 60 s of silence).
    fn next(&mut self) -> Message {
        loop {
            if let Some(m) = self.pending.pop_front() {
                self.seen.push(m);
                return m;
            }
            let chunk = self
                .output
                .recv_timeout(std::time::Duration::from_secs(60))
                .unwrap_or_else(|e| {
                    panic!(
                        "no answer from the QEMU board ({e}); so far: {:?}",
                        self.seen
                    )
                });
            self.bytes.extend_from_slice(&chunk);
            self.pending.extend(decode(&mut self.decoder, &chunk));
        }
    }

    /// Skips messages until `pick` takes one.
    fn until<T>(&mut self, mut pick: impl FnMut(&Message) -> Option<T>) -> T {
        loop {
            if let Some(v) = pick(&self.next()) {
                return v;
            }
        }
    }

    fn ack(&mut self, id: u8, ty: u8) {
        self.until(|m| match m {
            Message::Ack(a) if a.command_id == id => {
                assert_eq!(a.command_type, ty, "ack of {id}");
                Some(())
            }
            Message::Nack(n) if n.command_id == id => panic!("command {id} refused: {n:?}"),
            _ => None,
        });
    }

    fn hello(&mut self) -> Hello {
        self.until(|m| match m {
            Message::Hello(h) => Some(*h),
            _ => None,
        })
    }

    /// ReadCalibration: its Ack, then the calibration right after it.
    fn read_calibration(&mut self, id: u8) -> SensorCalibration {
        self.send(id, Action::ReadCalibration);
        self.ack(id, msg_type::READ_CALIBRATION);
        match self.next() {
            Message::Calibration(c) => c,
            other => panic!("a Calibration after the ack of {id}, not {other:?}"),
        }
    }

    /// Waits for QEMU to exit (the replay over) and returns all of UART0's bytes.
    fn finish(mut self) -> Vec<u8> {
        drop(self.stdin.take());
        let status = self.child.wait().expect("wait for QEMU");
        while let Ok(chunk) = self.output.recv_timeout(std::time::Duration::from_secs(10)) {
            self.bytes.extend_from_slice(&chunk);
        }
        assert!(status.success(), "QEMU run failed ({status})");
        self.bytes
    }
}

#[test]
#[ignore = "needs qemu-system-arm and the QEMU board ELF: run by firmware/scripts/ci.sh"]
fn qemu_board_keeps_its_calibration_across_a_reset_and_fuses_with_it() {
    const TEST: &str = "qemu_board_keeps_its_calibration_across_a_reset_and_fuses_with_it";
    if !qemu_or_skip(TEST) {
        return;
    }
    let elf = elf_path();
    assert!(elf.exists(), "no firmware ELF at {}", elf.display());
    let samples: Vec<SiSample> = Synthetic::new(RATE_HZ)
        .take(2 * usize::from(RATE_HZ))
        .collect();
    let records = replay_records(&samples);
    let calibration = SensorCalibration {
        parts: CalibrationParts::ALL,
        gyro_zero_q8: [300, -200, 77],
        accel_offset_q4: [40, -24, 64],
        accel_scale_q14: [160, -120, 80],
        mag_offset_q4: [320, -160, 240],
        mag_soft_iron_q14: [800, -600, 400, 200, -100, 50],
    };
    let dir = temp_dir("calibration");
    let mut board = LiveQemu::start(&elf, &dir, &replay_file(&records));

    // A fresh board: nothing stored, nothing refused, storage that survives a reset.
    let sensors = board.hello().sensors;
    assert_eq!(sensors.calibrated(), CalibrationParts::EMPTY);
    assert!(
        !sensors.contains(Sensors::CALIBRATION_REFUSED)
            && !sensors.contains(Sensors::CALIBRATION_VOLATILE)
    );
    assert_eq!(board.read_calibration(1), SensorCalibration::NONE);

    board.send(2, Action::WriteCalibration(calibration));
    board.ack(2, msg_type::WRITE_CALIBRATION);
    assert_eq!(board.read_calibration(3), calibration);

    // A soft reset (SYSRESETREQ): the boot hello says calibrated, and it reads back equal.
    board.send(4, Action::Reboot);
    board.ack(4, msg_type::REBOOT);
    assert_eq!(board.hello().sensors.calibrated(), CalibrationParts::ALL);
    assert_eq!(board.read_calibration(5), calibration);

    // Cleared, and still cleared after another reset.
    board.send(6, Action::ClearCalibration);
    board.ack(6, msg_type::CLEAR_CALIBRATION);
    assert_eq!(board.read_calibration(7), SensorCalibration::NONE);
    board.send(8, Action::Reboot);
    board.ack(8, msg_type::REBOOT);
    assert_eq!(board.hello().sensors.calibrated(), CalibrationParts::EMPTY);
    assert_eq!(board.read_calibration(9), SensorCalibration::NONE);

    // Written again and streamed: a recording that reads the calibration at its start.
    board.send(10, Action::WriteCalibration(calibration));
    board.ack(10, msg_type::WRITE_CALIBRATION);
    assert_eq!(board.read_calibration(11), calibration);
    board.send(
        12,
        Action::StartStreaming {
            rate_hz: RATE_HZ,
            streams: Streams::ORIENTATION | Streams::RAW,
        },
    );
    board.ack(12, msg_type::START_STREAMING);
    let stdout = board.finish();

    // The host's re-fusion of the recorded bytes, with the recorded calibration, gives the
    // board's samples bit for bit; the uncalibrated fusion does not.
    let capture = Capture {
        ports: vec!["qemu".into()],
        chunks: stdout
            .split_inclusive(|b| *b == 0)
            .map(|bytes| Chunk {
                port: 0,
                arrival_secs: 0.0,
                bytes: bytes.to_vec(),
            })
            .collect(),
        ..Capture::default()
    };
    let (_, reports) = refuse_capture(&capture, ScaleCorrection::None);
    let report = &reports[0];
    assert_eq!(
        (
            report.compared,
            report.identical,
            report.calibration_missing
        ),
        (records.len(), records.len(), false),
        "{report}"
    );
    let on_wire: Vec<_> = decode(&mut Decoder::new(), &stdout)
        .into_iter()
        .filter_map(|m| match m {
            Message::Sample(s) => Some(s.world_from_sensor),
            _ => None,
        })
        .collect();
    let uncalibrated: Vec<_> = host_fusion(&records)
        .iter()
        .map(|q| Quaternion::from_wxyz(*q).pack().expect("unit quaternion"))
        .collect();
    assert_eq!(on_wire.len(), records.len());
    assert_ne!(
        on_wire.last(),
        uncalibrated.last(),
        "the calibration changed nothing"
    );
    println!(
        "firmware_qemu: calibration written, read back, kept across a soft reset, cleared \
         (and kept cleared across another); {} samples fused with it, identical to the \
         host's re-fusion of the recorded bytes",
        records.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The QEMU board's replayed sensors, on the host: the same records, the same faults.
struct HostReplay {
    current: Record,
}

impl ubk_node::Hardware for HostReplay {
    fn read_accel(&mut self) -> Result<[i16; 3], ubk_node::SensorFault> {
        if self.current.flags & replay::FLAG_ACCEL_FAULT != 0 {
            return Err(ubk_node::SensorFault);
        }
        Ok(self.current.accel)
    }
    fn read_gyro(&mut self) -> Result<[u16; 3], ubk_node::SensorFault> {
        if self.current.flags & replay::FLAG_GYRO_FAULT != 0 {
            return Err(ubk_node::SensorFault);
        }
        Ok(self.current.gyro)
    }
    fn read_mag(&mut self) -> Result<Option<[i16; 3]>, ubk_node::SensorFault> {
        if self.current.flags & replay::FLAG_MAG_FAULT != 0 {
            return Err(ubk_node::SensorFault);
        }
        Ok((self.current.flags & replay::FLAG_MAG != 0).then_some(self.current.mag))
    }
    fn recover(&mut self, sensor: ubk_node::Sensor) -> bool {
        let flag = match sensor {
            ubk_node::Sensor::Accel => replay::FLAG_ACCEL_FAULT,
            ubk_node::Sensor::Gyro => replay::FLAG_GYRO_FAULT,
            ubk_node::Sensor::Mag => replay::FLAG_MAG_FAULT,
        };
        self.current.flags & flag == 0
    }
    fn set_sample_rate(&mut self, _rate_hz: u16) {}
    fn set_led(&mut self, _on: bool) {}
    fn now_micros(&mut self) -> u32 {
        0
    }
}

/// (seq, packed quaternion, flags) of every orientation sample, and the last status.
fn samples_and_status(messages: &[Message]) -> (Vec<(u8, u64, u8)>, Option<ubk_proto::Status>) {
    let samples = messages
        .iter()
        .filter_map(|m| match m {
            Message::Sample(s) => Some((s.seq, s.world_from_sensor.bits(), s.flags.0)),
            _ => None,
        })
        .collect();
    let status = messages.iter().rev().find_map(|m| match m {
        Message::Status(s) => Some(*s),
        _ => None,
    });
    (samples, status)
}

#[test]
#[ignore = "needs qemu-system-arm and the QEMU board ELF: run by firmware/scripts/ci.sh"]
fn qemu_board_degrades_like_the_node_on_the_host() {
    const TEST: &str = "qemu_board_degrades_like_the_node_on_the_host";
    if !qemu_or_skip(TEST) {
        return;
    }
    let elf = elf_path();
    assert!(elf.exists(), "no firmware ELF at {}", elf.display());
    let (samples, _) = input_samples(TEST);
    let mut records = replay_records(&samples);
    // The accelerometer stops answering for 2 s, the magnetometer for 1.5 s.
    for r in &mut records[1000..1400] {
        r.flags |= replay::FLAG_ACCEL_FAULT;
    }
    for r in &mut records[2000..2300] {
        r.flags |= replay::FLAG_MAG_FAULT;
    }
    let start = frame(&Message::Command(Command {
        id: 1,
        action: Action::StartStreaming {
            rate_hz: RATE_HZ,
            streams: Streams::ORIENTATION | Streams::STATUS,
        },
    }));
    let dir = temp_dir("faults");
    let (stdout, _) = run_qemu(&elf, &dir, &replay_file(&records), &start);
    let (board, board_status) = samples_and_status(&decode(&mut Decoder::new(), &stdout));

    // The same application on the host, fed the same bytes and records.
    let cfg = ubk_node::NodeConfig {
        board_id: ubk_proto::BoardId([0; 12]),
        name: ubk_proto::Name::new("host").expect("name"),
        max_rate_hz: 1000,
        idle_rate_hz: 100,
        sensors: ubk_proto::Sensors::ACCEL | ubk_proto::Sensors::GYRO | ubk_proto::Sensors::MAG,
        scales: board_scales(),
        fusion: FusionConfig::DEFAULT,
    };
    let mut node = ubk_node::Node::new(cfg).expect("node");
    let mut hw = HostReplay {
        current: Record::default(),
    };
    for &b in &start {
        node.receive(b, &mut hw);
    }
    let mut bytes = Vec::new();
    for r in &records {
        hw.current = *r;
        node.tick(&mut hw);
        node.tx().drain(|b| {
            bytes.push(b);
            true
        });
    }
    let (host, host_status) = samples_and_status(&decode(&mut Decoder::new(), &bytes));

    assert_eq!(
        board.len(),
        records.len(),
        "the board kept streaming through the faults"
    );
    assert_eq!(board, host, "board and host node differ");
    let status = board_status.expect("status frames");
    assert_eq!(Some(status.bus_errors), host_status.map(|s| s.bus_errors));
    // One failed read per fault (the sensor is then skipped and retried once a second).
    assert_eq!(status.bus_errors, 2, "{status:?}");
    println!(
        "firmware_qemu: faults replayed: {} bus errors reported, {} samples streamed, identical to the host node",
        status.bus_errors,
        board.len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_input_is_a_note_unless_required() {
    let missing = "firmware_qemu::t: qemu-system-arm is not installed";
    let note = when_missing(missing, "skipped", None).expect("a note, not a failure");
    assert!(
        note.starts_with(missing) && note.contains("skipped"),
        "{note}"
    );
    for off in ["", "0"] {
        assert_eq!(
            when_missing(missing, "skipped", Some(OsStr::new(off))),
            Ok(note.clone())
        );
    }
    let fail = when_missing(missing, "skipped", Some(OsStr::new("1"))).expect_err("required");
    assert!(
        fail.starts_with(missing) && fail.contains("requires it"),
        "{fail}"
    );
    let typo = when_missing(missing, "skipped", Some(OsStr::new("yes"))).expect_err("not 1 or 0");
    assert!(typo.contains("must be 1 or 0"), "{typo}");
}

/// The QEMU tests themselves, in a child process of this test binary with no
/// `qemu-system-arm` on its PATH: each passes with one skip line, and fails with
/// `UBK_REQUIRE_SHARED=1`.
#[test]
fn without_qemu_the_board_tests_skip_or_fail_as_told() {
    let run = |require: Option<&str>| {
        let exe = std::env::current_exe().expect("this test binary");
        let mut child = Process::new(exe);
        child
            .args(["--ignored", "qemu_board_", "--test-threads", "1"])
            .env("PATH", "")
            .env_remove(REQUIRE_SHARED_ENV);
        if let Some(value) = require {
            child.env(REQUIRE_SHARED_ENV, value);
        }
        let out = child
            .output()
            .expect("run the QEMU tests in a child process");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.success(), text)
    };
    let (passed, text) = run(None);
    assert!(passed, "the skips must pass: {text}");
    // However many QEMU tests there are ("running N tests"), each skips with one line.
    let tests: usize = text
        .lines()
        .find_map(|l| {
            l.strip_prefix("running ")?
                .strip_suffix(" tests")?
                .parse()
                .ok()
        })
        .expect("the child's test count");
    assert!(tests >= 2, "{text}");
    let skips = text
        .lines()
        .filter(|l| l.contains("qemu-system-arm is not installed") && l.contains("skipped ("))
        .count();
    assert_eq!(skips, tests, "one skip line per QEMU test: {text}");
    assert!(text.contains(&format!("{tests} passed")), "{text}");

    let (passed, text) = run(Some("1"));
    assert!(!passed, "UBK_REQUIRE_SHARED=1 must fail: {text}");
    assert!(text.contains(&format!("{tests} failed")), "{text}");
}
