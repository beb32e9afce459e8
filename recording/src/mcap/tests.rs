use std::collections::BTreeMap;
use std::sync::Arc;

use super::*;
use crate::channels::{Channel, Message, Schema};

fn channel(id: u16, topic: &str) -> Arc<Channel> {
    let schema =
        Arc::new(Schema { id: 7, name: "s".into(), encoding: "jsonschema".into(), data: b"{}".to_vec() });
    Arc::new(Channel {
        id,
        topic: topic.into(),
        message_encoding: "json".into(),
        schema,
        metadata: BTreeMap::from([("k".into(), "v".into())]),
    })
}

fn messages(n: u32) -> Vec<Message> {
    let (a, b) = (channel(1, "/a"), channel(2, "/b"));
    (0..n)
        .map(|i| Message {
            channel: if i % 3 == 0 { b.clone() } else { a.clone() },
            sequence: i,
            log_time_ns: 1_000 + u64::from(i),
            publish_time_ns: u64::from(i),
            data: format!("{{\"i\":{i}}}").into_bytes(),
        })
        .collect()
}

fn write(ms: &[Message], options: WriterOptions) -> Vec<u8> {
    let mut w = McapWriter::new(Vec::new(), options).expect("header");
    for m in ms {
        w.write(m).expect("write");
    }
    w.finish().expect("finish")
}

#[test]
fn what_is_written_reads_back_in_order_with_its_channels() {
    let ms = messages(500);
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let options = WriterOptions { compression, chunk_size: 1000, ..Default::default() };
        let file = write(&ms, options);
        assert_eq!(&file[..8], &MAGIC);
        assert_eq!(&file[file.len() - 8..], &MAGIC);
        let back: Vec<_> =
            McapReader::new(&file[..]).expect("magic").collect::<Result<_, _>>().expect("reads");
        assert_eq!(back.len(), ms.len());
        for (got, want) in back.iter().zip(&ms) {
            assert_eq!(*got.channel, *want.channel);
            assert_eq!(
                (got.sequence, got.log_time_ns, got.publish_time_ns, &got.data),
                (want.sequence, want.log_time_ns, want.publish_time_ns, &want.data)
            );
        }
    }
}

#[test]
fn the_footer_points_at_a_summary_whose_crc_holds() {
    let file = write(&messages(50), WriterOptions::default());
    let footer = &file[file.len() - 8 - 29..file.len() - 8];
    assert_eq!(footer[0], op::FOOTER);
    let u64_at = |b: &[u8], i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    let summary_start = u64_at(footer, 9) as usize;
    let offsets_start = u64_at(footer, 17) as usize;
    assert!(summary_start > 0 && offsets_start > summary_start);
    assert_eq!(file[summary_start], op::SCHEMA, "the summary starts with the schemas");
    assert_eq!(file[offsets_start], op::SUMMARY_OFFSET);
    let crc = u32::from_le_bytes(footer[25..29].try_into().expect("4 bytes"));
    assert_eq!(crc32fast::hash(&file[summary_start..file.len() - 8 - 4]), crc);
}

#[test]
fn a_cut_file_yields_its_closed_chunks_then_an_error() {
    let ms = messages(400);
    let file = write(&ms, WriterOptions { chunk_size: 2000, ..Default::default() });
    let cut = &file[..file.len() / 2];
    let mut read = 0;
    let mut failed = false;
    for m in McapReader::new(cut).expect("magic") {
        match m {
            Ok(_) => read += 1,
            Err(e) => {
                assert!(matches!(e, McapError::Truncated { .. }), "{e}");
                failed = true;
            }
        }
    }
    assert!(failed && read > 0 && read < ms.len(), "read {read}");
    assert!(matches!(McapReader::new(&b"not an mcap"[..]), Err(McapError::BadMagic)));
}

#[test]
fn a_chunk_whose_crc_does_not_match_is_refused() {
    let mut file =
        write(&messages(20), WriterOptions { compression: Compression::None, ..Default::default() });
    // The first message's JSON body lies inside the only (uncompressed) chunk.
    let at = file.windows(6).position(|w| w == b"{\"i\":0").expect("message bytes");
    file[at + 5] = b'9';
    let error = McapReader::new(&file[..]).expect("magic").find_map(Result::err).expect("an error");
    assert!(error.to_string().contains("CRC"), "{error}");
}

/// A Read that counts what it was asked to fill: the reader must not size buffers from a
/// header's claim.
struct Claims<'a>(&'a [u8]);

impl std::io::Read for Claims<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        assert!(buf.len() <= 2 << 20, "asked for {} bytes at once", buf.len());
        self.0.read(buf)
    }
}

#[test]
fn a_record_that_claims_more_bytes_than_follow_is_truncated_without_allocating_them() {
    let mut file = MAGIC.to_vec();
    file.push(op::HEADER);
    file.extend_from_slice(&(read::MAX_RECORD_BYTES).to_le_bytes());
    file.extend_from_slice(b"short");
    let error = McapReader::new(Claims(&file)).expect("magic").find_map(Result::err).expect("an error");
    assert!(matches!(error, McapError::Truncated { what: "record", .. }), "{error}");
}
