//! `samples.arrow`: the per-sample table as an Arrow IPC file (Arrow's columnar format, what
//! pyarrow, polars, pandas `read_feather` and DuckDB open), written by hand: the format's
//! flatbuffer metadata for the three column types a campaign needs is small, and the `arrow`
//! crates are not (issue 15 asks for Arrow "if a small crate fits").
//!
//! Layout (Arrow columnar format 1.x, metadata version V5, little-endian): the magic
//! `ARROW1\0\0`, the schema message, one record batch per campaign chunk (so memory stays
//! independent of the sample count), the end-of-stream marker, the footer (schema again and
//! where each batch is) and its length, `ARROW1`. Every message is
//! `0xFFFFFFFF, i32 metadata length, flatbuffer (padded to 8), body`; every body buffer starts
//! and ends on 8 bytes. No column has nulls (NaN and infinity are values, as in the CSV).

use std::io::{self, Write};

/// The magic that opens and closes an Arrow file.
const MAGIC: &[u8; 6] = b"ARROW1";
/// Metadata version V5 (`Schema.fbs`: `MetadataVersion.V5 = 4`).
const V5: i16 = 4;

/// A column's Arrow type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColumnType {
    UInt64,
    Float64,
    Bool,
}

/// One batch's values of one column.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    UInt64(Vec<u64>),
    Float64(Vec<f64>),
    Bool(Vec<bool>),
}

impl Column {
    fn len(&self) -> usize {
        match self {
            Column::UInt64(v) => v.len(),
            Column::Float64(v) => v.len(),
            Column::Bool(v) => v.len(),
        }
    }

    fn kind(&self) -> ColumnType {
        match self {
            Column::UInt64(_) => ColumnType::UInt64,
            Column::Float64(_) => ColumnType::Float64,
            Column::Bool(_) => ColumnType::Bool,
        }
    }

    /// The values buffer: little-endian words, or bits least significant first.
    fn values(&self) -> Vec<u8> {
        match self {
            Column::UInt64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Column::Float64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Column::Bool(v) => {
                let mut bits = vec![0u8; v.len().div_ceil(8)];
                for (i, _) in v.iter().enumerate().filter(|(_, b)| **b) {
                    bits[i / 8] |= 1 << (i % 8);
                }
                bits
            }
        }
    }
}

/// Where a record batch is in the file (the footer's `Block`).
#[derive(Debug, Clone, Copy)]
struct Block {
    offset: u64,
    metadata_len: u32,
    body_len: u64,
}

/// Writes an Arrow IPC file batch by batch.
pub struct ArrowWriter<W: Write> {
    out: W,
    at: u64,
    fields: Vec<(String, ColumnType)>,
    blocks: Vec<Block>,
}

impl<W: Write> ArrowWriter<W> {
    /// Opens the file: the magic and the schema of `fields` (name, type), in column order.
    pub fn new(out: W, fields: Vec<(String, ColumnType)>) -> io::Result<Self> {
        let mut w = Self { out, at: 0, fields, blocks: Vec::new() };
        w.put(MAGIC)?;
        w.put(&[0, 0])?;
        let schema = message(1, schema(&w.fields), 0);
        w.message(&schema, &[])?;
        Ok(w)
    }

    /// One record batch: a column per field, in the schema's order and types, of equal lengths.
    pub fn batch(&mut self, columns: &[Column]) -> io::Result<()> {
        let rows = columns.first().map_or(0, Column::len);
        let fits = columns.len() == self.fields.len()
            && columns.iter().zip(&self.fields).all(|(c, (_, t))| c.kind() == *t && c.len() == rows);
        if !fits {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "columns do not match the Arrow schema"));
        }
        // (offset, length) of every buffer: per column an empty validity buffer (no nulls),
        // then the values, padded to 8 bytes.
        let (mut body, mut buffers) = (Vec::new(), Vec::<u64>::new());
        for c in columns {
            let values = c.values();
            buffers.extend([body.len() as u64, 0, body.len() as u64, values.len() as u64]);
            body.extend_from_slice(&values);
            body.resize(body.len().next_multiple_of(8), 0);
        }
        let nodes: Vec<u8> =
            columns.iter().flat_map(|_| [rows as u64, 0]).flat_map(u64::to_le_bytes).collect();
        let buffers = Ref::Structs {
            bytes: buffers.iter().flat_map(|b| b.to_le_bytes()).collect(),
            count: buffers.len() / 2,
        };
        let batch = vec![
            (0, Node::I64(rows as i64)),
            (1, Node::Ref(Ref::Structs { bytes: nodes, count: columns.len() })),
            (2, Node::Ref(buffers)),
        ];
        let offset = self.at;
        let metadata_len = self.message(&message(3, batch, body.len() as i64), &body)?;
        self.blocks.push(Block { offset, metadata_len, body_len: body.len() as u64 });
        Ok(())
    }

    /// Closes the file: end of stream, the footer and its length, the magic. Returns the writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.put(&[0xFF, 0xFF, 0xFF, 0xFF, 0, 0, 0, 0])?;
        let blocks: Vec<u8> = self
            .blocks
            .iter()
            .flat_map(|b| {
                let mut s = b.offset.to_le_bytes().to_vec();
                s.extend(b.metadata_len.to_le_bytes());
                s.extend([0; 4]);
                s.extend(b.body_len.to_le_bytes());
                s
            })
            .collect();
        let footer = vec![
            (0, Node::I16(V5)),
            (1, Node::Ref(Ref::Table(schema(&self.fields)))),
            (2, Node::Ref(Ref::Structs { bytes: Vec::new(), count: 0 })),
            (3, Node::Ref(Ref::Structs { bytes: blocks, count: self.blocks.len() })),
        ];
        let bytes = flatbuffer(&footer);
        self.put(&bytes)?;
        self.put(&(bytes.len() as u32).to_le_bytes())?;
        self.put(MAGIC)?;
        self.out.flush()?;
        Ok(self.out)
    }

    /// An encapsulated message: continuation, length, metadata padded to 8, body. Returns the
    /// length of the part before the body (the footer's `metaDataLength`).
    fn message(&mut self, metadata: &[(u16, Node)], body: &[u8]) -> io::Result<u32> {
        let mut fb = flatbuffer(metadata);
        fb.resize(fb.len().next_multiple_of(8), 0);
        self.put(&[0xFF; 4])?;
        self.put(&(fb.len() as u32).to_le_bytes())?;
        self.put(&fb)?;
        self.put(body)?;
        Ok(8 + fb.len() as u32)
    }

    fn put(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.at += bytes.len() as u64;
        Ok(())
    }
}

/// `Message { version, header_type, header, bodyLength }` (`Message.fbs`); header types:
/// Schema 1, RecordBatch 3.
fn message(header_type: u8, header: Table, body_len: i64) -> Table {
    vec![
        (0, Node::I16(V5)),
        (1, Node::U8(header_type)),
        (2, Node::Ref(Ref::Table(header))),
        (3, Node::I64(body_len)),
    ]
}

/// `Schema { endianness: Little, fields }`, each `Field { name, nullable: false, type, children: [] }`.
fn schema(fields: &[(String, ColumnType)]) -> Table {
    let fields = fields
        .iter()
        .map(|(name, t)| {
            // The `Type` union: Int 2 { bitWidth, is_signed }, FloatingPoint 3 { precision:
            // DOUBLE = 2 }, Bool 6 {}.
            let (tag, ty) = match t {
                ColumnType::UInt64 => (2, vec![(0, Node::I32(64)), (1, Node::U8(0))]),
                ColumnType::Float64 => (3, vec![(0, Node::I16(2))]),
                ColumnType::Bool => (6, vec![]),
            };
            vec![
                (0, Node::Ref(Ref::Str(name.clone()))),
                (1, Node::U8(0)),
                (2, Node::U8(tag)),
                (3, Node::Ref(Ref::Table(ty))),
                (5, Node::Ref(Ref::Tables(Vec::new()))),
            ]
        })
        .collect();
    vec![(0, Node::I16(0)), (1, Node::Ref(Ref::Tables(fields)))]
}

/// A flatbuffer table: (field slot, value) pairs.
type Table = Vec<(u16, Node)>;

/// A table field: a scalar inline, or an offset to what [`Ref`] holds.
#[derive(Debug, Clone)]
enum Node {
    U8(u8),
    I16(i16),
    I32(i32),
    I64(i64),
    Ref(Ref),
}

/// What a table refers to by offset.
#[derive(Debug, Clone)]
enum Ref {
    Str(String),
    Table(Table),
    Tables(Vec<Table>),
    /// A vector of `count` 8-aligned structs, `bytes` their packed little-endian contents.
    Structs {
        bytes: Vec<u8>,
        count: usize,
    },
}

impl Node {
    /// Inline size in a table: the scalar, or a 4-byte offset.
    fn inline_size(&self) -> usize {
        match self {
            Node::U8(_) => 1,
            Node::I16(_) => 2,
            Node::I32(_) | Node::Ref(_) => 4,
            Node::I64(_) => 8,
        }
    }
}

/// A finished flatbuffer whose root is the table `root`, written front to back: every table,
/// string and vector is placed after the offset that refers to it (flatbuffer offsets point
/// forward), and every scalar is aligned to its size from the buffer's start.
fn flatbuffer(root: &[(u16, Node)]) -> Vec<u8> {
    let mut buf = vec![0u8; 4];
    let at = table(&mut buf, root);
    patch(&mut buf, 0, at);
    buf
}

fn pad_to(buf: &mut Vec<u8>, align: usize, plus: usize) {
    while !(buf.len() + plus).is_multiple_of(align) {
        buf.push(0);
    }
}

/// Sets the offset at `slot` to point at `target`.
fn patch(buf: &mut [u8], slot: usize, target: usize) {
    buf[slot..slot + 4].copy_from_slice(&((target - slot) as u32).to_le_bytes());
}

/// Writes a table (its vtable first, then the table 8-aligned, then what its offsets refer
/// to) and returns where the table starts.
fn table(buf: &mut Vec<u8>, fields: &[(u16, Node)]) -> usize {
    // Inline layout after the 4-byte vtable offset: widest first, so each is aligned.
    let mut order: Vec<&(u16, Node)> = fields.iter().collect();
    order.sort_by_key(|(_, n)| std::cmp::Reverse(n.inline_size()));
    let mut place = Vec::with_capacity(order.len());
    let mut size: usize = 4;
    for (slot, node) in order {
        let s = node.inline_size();
        size = size.next_multiple_of(s);
        place.push((*slot, node, size));
        size += s;
    }
    let table_size = size.next_multiple_of(4);
    let slots = fields.iter().map(|(s, _)| *s as usize + 1).max().unwrap_or(0);
    let vtable_len = 4 + 2 * slots;
    pad_to(buf, 8, vtable_len);
    let vtable = buf.len();
    buf.extend((vtable_len as u16).to_le_bytes());
    buf.extend((table_size as u16).to_le_bytes());
    let mut entries = vec![0u16; slots];
    for (slot, _, at) in &place {
        entries[*slot as usize] = *at as u16;
    }
    buf.extend(entries.iter().flat_map(|e| e.to_le_bytes()));
    let start = buf.len();
    buf.resize(start + table_size, 0);
    buf[start..start + 4].copy_from_slice(&((start - vtable) as i32).to_le_bytes());
    let mut children = Vec::new();
    for (_, node, at) in place {
        let p = start + at;
        match node {
            Node::U8(v) => buf[p] = *v,
            Node::I16(v) => buf[p..p + 2].copy_from_slice(&v.to_le_bytes()),
            Node::I32(v) => buf[p..p + 4].copy_from_slice(&v.to_le_bytes()),
            Node::I64(v) => buf[p..p + 8].copy_from_slice(&v.to_le_bytes()),
            Node::Ref(r) => children.push((p, r)),
        }
    }
    for (slot, r) in children {
        let target = child(buf, r);
        patch(buf, slot, target);
    }
    start
}

/// Writes a string, a vector or a table referred to by an offset; returns where it starts.
fn child(buf: &mut Vec<u8>, r: &Ref) -> usize {
    match r {
        Ref::Str(s) => {
            pad_to(buf, 4, 0);
            let at = buf.len();
            buf.extend((s.len() as u32).to_le_bytes());
            buf.extend(s.as_bytes());
            buf.push(0);
            at
        }
        Ref::Structs { bytes, count } => {
            pad_to(buf, 8, 4);
            let at = buf.len();
            buf.extend((*count as u32).to_le_bytes());
            buf.extend(bytes);
            at
        }
        Ref::Tables(tables) => {
            pad_to(buf, 4, 0);
            let at = buf.len();
            buf.extend((tables.len() as u32).to_le_bytes());
            buf.resize(at + 4 + 4 * tables.len(), 0);
            for (i, t) in tables.iter().enumerate() {
                let target = table(buf, t);
                patch(buf, at + 4 + 4 * i, target);
            }
            at
        }
        Ref::Table(fields) => table(buf, fields),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file() -> Vec<u8> {
        let fields = vec![
            ("sample".to_string(), ColumnType::UInt64),
            ("x".to_string(), ColumnType::Float64),
            ("ok".to_string(), ColumnType::Bool),
        ];
        let mut w = ArrowWriter::new(Vec::new(), fields).expect("schema");
        for first in [0u64, 3] {
            let c = vec![
                Column::UInt64((first..first + 3).collect()),
                Column::Float64(vec![0.5, f64::NAN, f64::INFINITY]),
                Column::Bool(vec![true, false, first == 0]),
            ];
            w.batch(&c).expect("batch");
        }
        w.finish().expect("footer")
    }

    #[test]
    fn the_file_opens_and_closes_with_the_magic_and_its_footer_length_points_at_the_footer() {
        let f = file();
        assert_eq!(&f[..8], b"ARROW1\0\0");
        assert_eq!(&f[f.len() - 6..], MAGIC);
        let n = f.len();
        let footer_len = u32::from_le_bytes(f[n - 10..n - 6].try_into().expect("4 bytes")) as usize;
        let footer = n - 10 - footer_len;
        assert_eq!(&f[footer - 8..footer], &[0xFF, 0xFF, 0xFF, 0xFF, 0, 0, 0, 0], "end of stream before it");
        // The first message, the schema, right after the magic: continuation, a length of a
        // multiple of 8, and its root offset inside it.
        assert_eq!(&f[8..12], &[0xFF; 4]);
        let len = u32::from_le_bytes(f[12..16].try_into().expect("4 bytes")) as usize;
        assert!(len.is_multiple_of(8) && len > 0);
        let root = u32::from_le_bytes(f[16..20].try_into().expect("4 bytes")) as usize;
        assert!(root < len);
    }

    #[test]
    fn bools_pack_least_significant_bit_first() {
        assert_eq!(
            Column::Bool(vec![true, false, true, true, false, false, false, false, true]).values(),
            [0b1101, 1]
        );
    }

    #[test]
    fn a_batch_that_does_not_match_the_schema_is_refused() {
        let mut w = ArrowWriter::new(Vec::new(), vec![("a".into(), ColumnType::Float64)]).expect("schema");
        assert!(w.batch(&[Column::Bool(vec![true])]).is_err(), "wrong type");
        assert!(w.batch(&[]).is_err(), "missing column");
        assert!(w.batch(&[Column::Float64(vec![1.0])]).is_ok());
    }

    /// Reads a table's field through its vtable, as a flatbuffer reader does.
    fn field(buf: &[u8], table: usize, slot: usize) -> Option<usize> {
        let soff = i32::from_le_bytes(buf[table..table + 4].try_into().expect("4")) as isize;
        let vt = (table as isize - soff) as usize;
        let vlen = u16::from_le_bytes(buf[vt..vt + 2].try_into().expect("2")) as usize;
        if 4 + 2 * slot >= vlen {
            return None;
        }
        let o = u16::from_le_bytes(buf[vt + 4 + 2 * slot..vt + 6 + 2 * slot].try_into().expect("2")) as usize;
        (o != 0).then_some(table + o)
    }

    fn deref(buf: &[u8], at: usize) -> usize {
        at + u32::from_le_bytes(buf[at..at + 4].try_into().expect("4")) as usize
    }

    #[test]
    fn the_footer_names_the_fields_and_finds_both_batches() {
        let f = file();
        let n = f.len();
        let footer_len = u32::from_le_bytes(f[n - 10..n - 6].try_into().expect("4")) as usize;
        let fb = &f[n - 10 - footer_len..n - 10];
        let root = deref(fb, 0);
        let schema = deref(fb, field(fb, root, 1).expect("schema"));
        let fields = deref(fb, field(fb, schema, 1).expect("fields"));
        let count = u32::from_le_bytes(fb[fields..fields + 4].try_into().expect("4")) as usize;
        let names: Vec<String> = (0..count)
            .map(|i| {
                let field_table = deref(fb, fields + 4 + 4 * i);
                let s = deref(fb, field(fb, field_table, 0).expect("name"));
                let len = u32::from_le_bytes(fb[s..s + 4].try_into().expect("4")) as usize;
                String::from_utf8(fb[s + 4..s + 4 + len].to_vec()).expect("utf-8")
            })
            .collect();
        assert_eq!(names, ["sample", "x", "ok"]);
        let blocks = deref(fb, field(fb, root, 3).expect("record batches"));
        assert_eq!(u32::from_le_bytes(fb[blocks..blocks + 4].try_into().expect("4")), 2);
        assert!((blocks + 4).is_multiple_of(8), "structs 8-aligned");
        for b in 0..2 {
            let at = blocks + 4 + 24 * b;
            let offset = u64::from_le_bytes(fb[at..at + 8].try_into().expect("8")) as usize;
            assert_eq!(&f[offset..offset + 4], &[0xFF; 4], "batch {b} starts with a message");
        }
    }
}
