//! Recording round trips, damage reports, and the kill -9 test.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};

use proptest::prelude::*;

use super::*;

/// A fresh path in the temp dir, removed when dropped.
struct TempPath(PathBuf);

impl TempPath {
    fn new(tag: &str) -> Self {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let path =
            std::env::temp_dir().join(format!("ubk-rec-{tag}-{}-{n}.ubkrec", std::process::id()));
        let _ = std::fs::remove_file(&path);
        Self(path)
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn header() -> RecordingHeader {
    RecordingHeader {
        start_unix_micros: 1_765_000_000_000_000,
        protocol_version: ubk_proto::PROTOCOL_VERSION,
        body_model: "[torso]\nlen_m = 0.5\n".into(),
        calibration: "# none yet\n".into(),
        ports: vec![
            PortAssignment {
                port_index: 0,
                port_name: "/dev/rfcomm0".into(),
                board_id: [1; 12],
                segment: "Thorax".into(),
            },
            PortAssignment {
                port_index: 1,
                port_name: "/dev/pts/7".into(),
                board_id: [0; 12],
                segment: "ForearmL".into(),
            },
        ],
    }
}

/// Frame `i` of the test streams: length and content derived from `i`, so a reader can
/// check that record `i` is intact and in place.
fn frame(i: u64) -> FrameRecord {
    let len = (i * 7 % 90) as usize;
    FrameRecord {
        port: (i % 6) as u8,
        t_micros: i * 5000,
        bytes: (0..len).map(|k| (i as usize + k) as u8).collect(),
    }
}

fn write_file(path: &Path, n: u64) -> Vec<u64> {
    let mut writer = RecordingWriter::create(path, &header(), SyncPolicy::OnFinish).unwrap();
    let mut ends = Vec::new();
    for i in 0..n {
        if i % 10 == 3 {
            writer.write_event(1, i * 5000, "disconnected").unwrap();
        } else {
            writer.write_frame_record(&frame(i)).unwrap();
        }
        ends.push(std::fs::metadata(path).unwrap().len());
    }
    writer.finish().unwrap();
    ends
}

fn expected(i: u64) -> Record {
    if i % 10 == 3 {
        Record::Event(EventRecord {
            port: 1,
            t_micros: i * 5000,
            text: "disconnected".into(),
        })
    } else {
        Record::Frame(frame(i))
    }
}

#[test]
fn roundtrip() {
    let path = TempPath::new("roundtrip");
    write_file(&path.0, 50);
    let (head, records, report) = read_recording(&path.0).unwrap();
    assert_eq!(head, header());
    assert_eq!(records, (0..50).map(expected).collect::<Vec<_>>());
    assert!(report.is_clean());
    assert_eq!(report.tail, Some(Tail::Clean));
    assert_eq!(report.records, 50);
    // Never overwrites.
    assert!(RecordingWriter::create(&path.0, &header(), SyncPolicy::EveryRecord).is_err());
}

#[test]
fn truncation_at_every_byte_reads_back_to_the_last_whole_record() {
    let path = TempPath::new("trunc");
    let ends = write_file(&path.0, 12);
    let full = std::fs::read(&path.0).unwrap();
    for cut in 0..=full.len() {
        let result = RecordingReader::new(&full[..cut]);
        let Ok(mut reader) = result else {
            // Only a cut inside the magic or the header may fail, and with a typed error.
            assert!((cut as u64) < ends[0], "cut {cut} failed");
            continue;
        };
        let mut got = Vec::new();
        while let Some(record) = reader.next_record().unwrap() {
            got.push(record);
        }
        let whole = ends.iter().filter(|&&e| e <= cut as u64).count();
        assert_eq!(
            got,
            (0..whole as u64).map(expected).collect::<Vec<_>>(),
            "cut {cut}"
        );
        let report = reader.report();
        assert!(report.skipped.is_empty(), "cut {cut}: {report:?}");
        if ends.contains(&(cut as u64)) || whole == 0 && reader.report().tail == Some(Tail::Clean) {
            assert_eq!(report.tail, Some(Tail::Clean), "cut {cut}");
        } else {
            assert!(
                matches!(report.tail, Some(Tail::Truncated { .. })),
                "cut {cut}: {report:?}"
            );
        }
    }
}

#[test]
fn a_damaged_record_is_skipped_and_reported() {
    let path = TempPath::new("damage");
    let ends = write_file(&path.0, 20);
    let mut bytes = std::fs::read(&path.0).unwrap();
    // Damage a byte inside record 5 (between ends[4] and ends[5]).
    let at = (ends[4] + 6) as usize;
    bytes[at] ^= 0x40;
    let mut reader = RecordingReader::new(&bytes[..]).unwrap();
    let got: Vec<_> = reader.by_ref().map(Result::unwrap).collect();
    let want: Vec<_> = (0..20).filter(|&i| i != 5).map(expected).collect();
    assert_eq!(got, want);
    let report = reader.report();
    assert_eq!(
        report.skipped,
        vec![SkippedRegion {
            offset: ends[4],
            len: ends[5] - ends[4]
        }]
    );
    assert_eq!(report.tail, Some(Tail::Clean));
    assert!(!report.is_clean());

    // A damaged length field too.
    let mut bytes = std::fs::read(&path.0).unwrap();
    bytes[ends[9] as usize + 3] = 0xFF;
    let got: Vec<_> = RecordingReader::new(&bytes[..])
        .unwrap()
        .map(Result::unwrap)
        .collect();
    assert_eq!(
        got,
        (0..20)
            .filter(|&i| i != 10)
            .map(expected)
            .collect::<Vec<_>>()
    );

    // Garbage at the end is a corrupt tail, not a truncation.
    let mut bytes = std::fs::read(&path.0).unwrap();
    bytes.extend_from_slice(&[0xFF; 40]);
    let mut reader = RecordingReader::new(&bytes[..]).unwrap();
    assert_eq!(reader.by_ref().count(), 20);
    assert!(matches!(
        reader.report().tail,
        Some(Tail::Corrupt { len: 40, .. })
    ));
}

#[test]
fn bad_starts_are_typed_errors() {
    assert!(matches!(
        RecordingReader::new(&b"not a recording"[..]),
        Err(RecordingError::NotARecording)
    ));
    assert!(matches!(
        RecordingReader::new(&MAGIC[..]),
        Err(RecordingError::BadHeader)
    ));
    let mut wrong_version = MAGIC.to_vec();
    format::frame_record(&mut wrong_version, 1, &[9, 0]).unwrap();
    assert!(matches!(
        RecordingReader::new(&wrong_version[..]),
        Err(RecordingError::UnsupportedVersion(9))
    ));
}

#[test]
fn unknown_record_kinds_are_passed_over() {
    let path = TempPath::new("unknown");
    let mut writer = RecordingWriter::create(&path.0, &header(), SyncPolicy::EveryRecord).unwrap();
    writer
        .write_record(&Record::Unknown {
            kind: 200,
            body: vec![1, 2, 3],
        })
        .unwrap();
    writer.write_frame(2, 7, &[5, 6]).unwrap();
    writer.finish().unwrap();
    let (_, records, report) = read_recording(&path.0).unwrap();
    assert_eq!(records.len(), 2);
    assert_eq!(
        records[0],
        Record::Unknown {
            kind: 200,
            body: vec![1, 2, 3]
        }
    );
    assert!(report.is_clean());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn random_damage_never_panics_and_keeps_undamaged_records(
        hits in proptest::collection::vec((any::<proptest::sample::Index>(), any::<u8>()), 0..6),
        cut in any::<proptest::sample::Index>(),
        tail_garbage in proptest::collection::vec(any::<u8>(), 0..64),
    ) {
        let path = TempPath::new("prop");
        write_file(&path.0, 30);
        let mut bytes = std::fs::read(&path.0).unwrap();
        for (index, value) in &hits {
            let at = index.index(bytes.len());
            bytes[at] = *value;
        }
        let keep = cut.index(bytes.len() + 1);
        bytes.truncate(keep);
        bytes.extend_from_slice(&tail_garbage);
        if let Ok(reader) = RecordingReader::new(&bytes[..]) {
            let all: Vec<Record> = (0..30).map(expected).collect();
            for record in reader {
                let record = record.unwrap();
                // Every record returned is one that was written (CRC-32 false positives aside).
                prop_assert!(all.contains(&record));
            }
        }
    }
}

/// Record `i` of the kill test: up to 300 kB, far bigger than real frames, so that the
/// kill often lands inside a write (Linux stops a killed writer at a page boundary).
fn child_record(i: u64) -> FrameRecord {
    let mut rec = frame(i);
    rec.bytes.resize(
        rec.bytes.len() + (i % 4) as usize * 100_000,
        (i % 251) as u8,
    );
    rec
}

/// Env var telling the child helper where to write.
const CHILD_ENV: &str = "UBK_RECORDING_KILL_CHILD";

/// The child side of `killed_writer_reads_back_to_its_last_record`: a no-op unless the
/// env var is set; then it writes records forever (up to a bound), reporting each one.
#[test]
fn recording_child_writer() {
    let Ok(path) = std::env::var(CHILD_ENV) else {
        return;
    };
    let mut writer =
        RecordingWriter::create(Path::new(&path), &header(), SyncPolicy::OnFinish).unwrap();
    for i in 0..5_000_000u64 {
        let rec = child_record(i);
        writer.write_frame_record(&rec).unwrap();
        println!("wrote {i}");
    }
}

#[test]
fn killed_writer_reads_back_to_its_last_record() {
    let path = TempPath::new("kill");
    let mut truncated = 0;
    for round in 0..4u64 {
        let _ = std::fs::remove_file(&path.0);
        let exe = std::env::current_exe().unwrap();
        let mut child = Command::new(exe)
            .args([
                "recording::tests::recording_child_writer",
                "--exact",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(CHILD_ENV, &path.0)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let stdout = child.stdout.take().unwrap();
        // Drain the child's reports on a thread, so that the child never blocks on a full
        // pipe and the kill lands wherever the child happens to be (often inside a write).
        let (tx, rx) = std::sync::mpsc::channel();
        let drain = std::thread::spawn(move || {
            let mut last = None;
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if let Some(n) = line
                    .strip_prefix("wrote ")
                    .and_then(|n| n.trim().parse::<u64>().ok())
                {
                    last = Some(n);
                    let _ = tx.send(n);
                }
            }
            last
        });
        let target = 50 + round * 50;
        while rx.recv().is_ok_and(|n| n < target) {}
        // SIGKILL while the child keeps writing, a little later each round.
        std::thread::sleep(std::time::Duration::from_micros(300 + 700 * round));
        child.kill().unwrap();
        child.wait().unwrap();
        let acknowledged = drain.join().unwrap().unwrap();

        let mut reader = RecordingReader::open(&path.0).unwrap();
        assert_eq!(reader.header(), &header());
        let mut count = 0u64;
        while let Some(record) = reader.next_record().unwrap() {
            let Record::Frame(f) = record else {
                panic!("unexpected record")
            };
            assert_eq!(f, child_record(count), "record {count}");
            count += 1;
        }
        let report = reader.report();
        // Everything the child finished writing is there, and nothing is damaged but,
        // possibly, the one record it was writing when killed.
        assert!(
            count > acknowledged,
            "read {count}, child had written {}",
            acknowledged + 1
        );
        assert!(report.skipped.is_empty(), "{report:?}");
        assert!(
            matches!(report.tail, Some(Tail::Clean | Tail::Truncated { .. })),
            "{report:?}"
        );
        truncated += usize::from(matches!(report.tail, Some(Tail::Truncated { .. })));
        println!(
            "kill round {round}: {count} records read back, tail {:?}",
            report.tail
        );
    }
    // How often the kill landed inside a record (informative; timing decides).
    println!("kills inside a record: {truncated} of 4");
}

#[test]
fn a_read_frame_has_room_for_its_delimiter() {
    // A capture appends the 0x00 delimiter to every frame it reads: the reader leaves room
    // for it, so that append does not reallocate each frame.
    let path = TempPath::new("spare");
    write_file(&path.0, 30);
    let (_, records, _) = read_recording(&path.0).unwrap();
    let mut frames = 0;
    for r in records {
        if let Record::Frame(f) = r {
            assert!(f.bytes.capacity() > f.bytes.len(), "{}", f.bytes.len());
            frames += 1;
        }
    }
    assert!(frames > 20);
}
