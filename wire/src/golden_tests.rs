//! The worked example of `WIRE.md` is produced by this crate: the encoding of
//! [`golden_state`] must equal the hex printed in `WIRE.md` (whole and annotated) and the
//! test vector of `python/decode_state.py`, so none of them can drift.

use std::path::Path;

use crate::samples::golden_state;
use crate::{decode, encode, AgentState};

const WIRE_MD: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../WIRE.md");
const DECODE_STATE_PY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/python/decode_state.py");

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn read(path: &str) -> String {
    std::fs::read_to_string(Path::new(path)).unwrap_or_else(|e| panic!("reading {path}: {e}"))
}

/// The lines of the fenced code block that follows the line `marker`.
fn fenced_block_after<'a>(text: &'a str, marker: &str) -> Vec<&'a str> {
    let mut lines = text.lines().skip_while(|l| l.trim() != marker).skip(1);
    assert_eq!(lines.next().map(str::trim), Some("```"), "no code block after {marker}");
    lines.take_while(|l| l.trim() != "```").collect()
}

#[test]
fn golden_state_has_the_documented_encoding() {
    let bytes = encode(&golden_state());
    let encoded = hex(&bytes);
    let doc = read(WIRE_MD);
    let size = format!("Encoded ({} bytes)", bytes.len());
    assert!(doc.contains(&size), "WIRE.md should say {size:?}");

    let whole: String = fenced_block_after(&doc, "<!-- golden-hex -->").concat().split_whitespace().collect();
    assert_eq!(whole, encoded, "WIRE.md golden hex is stale; the encoding is:\n{encoded}");

    // Annotated table: `bytes | meaning`; the bytes column, concatenated, is the same payload.
    let annotated: String = fenced_block_after(&doc, "<!-- golden-annotated -->")
        .iter()
        .map(|line| line.split('|').next().unwrap_or_default())
        .flat_map(str::split_whitespace)
        .collect();
    assert_eq!(annotated, encoded, "WIRE.md annotated example is stale");
}

#[test]
fn python_test_vector_is_the_golden_state() {
    let encoded = hex(&encode(&golden_state()));
    let py = read(DECODE_STATE_PY);
    let vector: String = py
        .lines()
        .skip_while(|l| l.trim() != "# BEGIN golden hex (checked by wire/src/golden_tests.rs)")
        .skip(1)
        .take_while(|l| l.trim() != "# END golden hex")
        .map(|l| l.trim().trim_matches('"'))
        .collect();
    assert_eq!(vector, encoded, "python/decode_state.py test vector is stale");
}

#[test]
fn golden_hex_decodes_back() {
    let bytes = encode(&golden_state());
    assert_eq!(decode::<AgentState>(&bytes), Ok(golden_state()));
}

/// The Reform round trip of `WIRE.md` section 6, byte for byte.
#[test]
fn reform_request_and_reply_have_the_documented_encoding() {
    use crate::{AgentId, FormationSpec, MissionReply, MissionRequest};
    let request = MissionRequest::Reform {
        mission: 7,
        formation: Some(FormationSpec::Shape { name: "line".into(), spacing_m: 1.5 }),
        leader: Some(AgentId(3)),
    };
    let reply = MissionReply::Reformed { mission: 7, epoch: 3, leader: AgentId(3) };
    let doc = read(WIRE_MD);
    let documented = |marker: &str| -> String {
        fenced_block_after(&doc, marker)
            .iter()
            .map(|line| line.split('|').next().unwrap_or_default())
            .flat_map(str::split_whitespace)
            .collect()
    };
    assert_eq!(hex(&encode(&request)), "0403070100046c696e65000000000000f83f0103");
    assert_eq!(
        documented("<!-- golden-reform -->"),
        hex(&encode(&request)),
        "WIRE.md Reform example is stale"
    );
    assert_eq!(hex(&encode(&reply)), "0404070303");
    assert_eq!(
        documented("<!-- golden-reformed -->"),
        hex(&encode(&reply)),
        "WIRE.md Reformed example is stale"
    );
}

/// The CommandJournal example of `WIRE.md` section 5.
#[test]
fn a_command_journal_has_the_documented_encoding() {
    use crate::{CommandJournal, MissionReply, MissionRequest};
    let journal = CommandJournal {
        request: Some(MissionRequest::Stop { mission: 7 }),
        reply: MissionReply::Stopped { mission: 7 },
    };
    let documented: String = fenced_block_after(&read(WIRE_MD), "<!-- golden-journal -->")
        .iter()
        .map(|line| line.split('|').next().unwrap_or_default())
        .flat_map(str::split_whitespace)
        .collect();
    assert_eq!(hex(&encode(&journal)), "040101070307");
    assert_eq!(documented, hex(&encode(&journal)), "WIRE.md CommandJournal example is stale");
    assert_eq!(decode::<CommandJournal>(&encode(&journal)), Ok(journal));
}
