//! PROTOCOL.md's table of message lengths (§3) against the lengths the code declares, so the
//! spec and the code cannot drift apart: every row's body and frame bytes, and every type
//! the code knows in the table.

#![allow(clippy::unwrap_used)] // tests may unwrap

use ubk_proto::message::body_len;
use ubk_proto::{MAX_FRAME_LEN, cobs};

const SPEC: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/PROTOCOL.md");

/// One row of the table: type code, name, body bytes, frame bytes.
#[derive(Debug)]
struct Row {
    code: u8,
    name: String,
    body: usize,
    frame: usize,
}

/// The rows of the table under "## 3. Payloads" (`| 0x01 | Hello | … | 49 | 53 |`), with the
/// line of anything in it that does not parse.
fn table(text: &str) -> Result<Vec<Row>, String> {
    let section = text
        .split("## 3. Payloads")
        .nth(1)
        .and_then(|rest| rest.split("\n### ").next())
        .ok_or("no section \"## 3. Payloads\"")?;
    let mut rows = Vec::new();
    for line in section.lines().filter(|l| l.starts_with("| 0x")) {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        let bad = || format!("cannot read the row {line:?}");
        let [code, name, _direction, body, frame] = cells[..] else {
            return Err(bad());
        };
        let number = |s: &str| s.trim_matches('*').parse::<usize>().map_err(|_| bad());
        rows.push(Row {
            code: u8::from_str_radix(code.trim_start_matches("0x"), 16).map_err(|_| bad())?,
            name: name.to_string(),
            body: number(body)?,
            frame: number(frame)?,
        });
    }
    Ok(rows)
}

/// What is wrong between `text`'s table and the code, one line per difference.
fn differences(text: &str) -> Vec<String> {
    let rows = match table(text) {
        Ok(rows) => rows,
        Err(e) => return vec![e],
    };
    let mut out = Vec::new();
    for row in &rows {
        let Some(body) = body_len(row.code) else {
            out.push(format!(
                "0x{:02x} {}: not a type of the code",
                row.code, row.name
            ));
            continue;
        };
        // Type byte + body + CRC, COBS-encoded, then the delimiter.
        let frame = cobs::max_encoded_len(1 + body + 2) + 1;
        if row.body != body {
            out.push(format!(
                "0x{:02x} {}: body {} in the table, {body} in the code",
                row.code, row.name, row.body
            ));
        }
        if row.frame != frame {
            out.push(format!(
                "0x{:02x} {}: frame {} in the table, {frame} in the code",
                row.code, row.name, row.frame
            ));
        }
        assert!(frame <= MAX_FRAME_LEN);
    }
    for code in (0..=u8::MAX).filter(|&c| body_len(c).is_some()) {
        if !rows.iter().any(|r| r.code == code) {
            out.push(format!(
                "0x{code:02x}: a type of the code missing from the table"
            ));
        }
    }
    out
}

#[test]
fn the_spec_table_matches_the_declared_lengths() {
    let text = std::fs::read_to_string(SPEC).unwrap_or_else(|e| panic!("{SPEC}: {e}"));
    assert_eq!(table(&text).map(|r| r.len()), Ok(19), "{SPEC}: rows of §3");
    let wrong = differences(&text);
    assert!(
        wrong.is_empty(),
        "{SPEC} and the code differ; fix the one that is wrong:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn a_changed_number_in_the_table_is_caught() {
    let text = std::fs::read_to_string(SPEC).unwrap_or_else(|e| panic!("{SPEC}: {e}"));
    // The Hello row with its body, then its frame bytes, one off; then the row gone.
    let row = "| 0x01 | Hello | board → host | 49 | 54 |";
    assert!(text.contains(row), "{SPEC}: no Hello row {row:?}");
    for (changed, expected) in [
        (
            "| 0x01 | Hello | board → host | 50 | 54 |",
            "body 50 in the table, 49",
        ),
        (
            "| 0x01 | Hello | board → host | 49 | 53 |",
            "frame 53 in the table, 54",
        ),
        ("", "0x01: a type of the code missing"),
    ] {
        let wrong = differences(&text.replace(row, changed));
        assert!(
            wrong.iter().any(|w| w.contains(expected)),
            "{changed:?}: {wrong:?}"
        );
    }
}

#[test]
fn the_link_budget_uses_the_declared_frame_lengths() {
    let text = std::fs::read_to_string(SPEC).unwrap_or_else(|e| panic!("{SPEC}: {e}"));
    let status = cobs::max_encoded_len(1 + ubk_proto::Status::BODY_LEN + 2) + 1;
    for (stream, frame) in [
        ("orientation Sample", ubk_proto::SAMPLE_FRAME_LEN),
        ("RawSample", ubk_proto::RAW_SAMPLE_FRAME_LEN),
        ("Status (1 Hz)", status),
    ] {
        let row = format!("| {stream} | {frame} |");
        assert!(text.contains(&row), "{SPEC} §5: no row starting {row:?}");
    }
}
