//! ROS 1 bags (format 2.0): a reader for uncompressed, bz2 and lz4 chunks and a writer, with no ROS
//! installation. The format: the magic line, a bag-header record padded to 4096 bytes that points at the
//! index, chunks (each a run of connection and message records, possibly compressed) each followed by
//! its index records, then at the index position the connection records and one chunk-info record per
//! chunk. Every record is `u32 header length, header fields (u32 length, name=value), u32 data length,
//! data`, little endian.
//!
//! The reader walks the records in file order rather than trusting the index, so that it can say where a
//! damaged file stops making sense; a bag whose index was never written (the recorder was killed) is
//! reported as such.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use super::ros_message::RosMessage;
pub use super::ros_message::Time;

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const OP_MSG_DATA: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_INDEX_DATA: u8 = 0x04;
const OP_CHUNK: u8 = 0x05;
const OP_CHUNK_INFO: u8 = 0x06;
const OP_CONNECTION: u8 = 0x07;
/// The bag-header record is padded to this many bytes so that it can be rewritten in place.
const BAG_HEADER_LEN: usize = 4096;

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{file}: cannot read: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    #[error("{file}: not a ROS 1 bag of format 2.0 (it does not start with `#ROSBAG V2.0`); convert ROS 2 bags or record again with ROS 1")]
    NotABag { file: PathBuf },
    #[error(
        "{file}: truncated at byte {offset} of {len} ({what}); the last complete message is {last}; the recording was cut short: \
         record again, or run `rosbag reindex` on a copy and use the part before the cut"
    )]
    Truncated { file: PathBuf, offset: u64, len: u64, what: String, last: String },
    #[error(
        "{file}: the index was never written (the recorder was stopped before closing the bag); run `rosbag reindex` on it \
         and try again"
    )]
    Unindexed { file: PathBuf },
    #[error("{file}: byte {offset}: {what}")]
    Format { file: PathBuf, offset: u64, what: String },
}

/// Chunk compression of a written bag.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Bz2,
    Lz4,
}

impl Compression {
    fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Bz2 => "bz2",
            Compression::Lz4 => "lz4",
        }
    }
}

/// A topic's connection record.
#[derive(Clone, Debug, PartialEq)]
pub struct Connection {
    pub id: u32,
    pub topic: String,
    pub msg_type: String,
    pub md5sum: String,
    pub definition: String,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    pub conn: u32,
    /// When the recorder received it (not the header stamp).
    pub time: Time,
    /// The ROS 1 serialisation of the message, without a length prefix.
    pub data: Vec<u8>,
}

/// A whole bag in memory: connections and every message in time order.
#[derive(Clone, Debug)]
pub struct Bag {
    pub path: PathBuf,
    pub connections: Vec<Connection>,
    pub messages: Vec<Message>,
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().unwrap())
}

/// A record's header fields by name.
type Fields = BTreeMap<String, Vec<u8>>;

fn parse_fields(h: &[u8]) -> Result<Fields, String> {
    let mut out = Fields::new();
    let mut at = 0;
    while at < h.len() {
        if at + 4 > h.len() {
            return Err("a header field length runs past the header".into());
        }
        let n = u32_at(h, at) as usize;
        at += 4;
        let f = h.get(at..at + n).ok_or("a header field runs past the header")?;
        let eq = f.iter().position(|&c| c == b'=').ok_or("a header field has no `=`")?;
        out.insert(String::from_utf8_lossy(&f[..eq]).into_owned(), f[eq + 1..].to_vec());
        at += n;
    }
    Ok(out)
}

fn field<'a>(f: &'a Fields, name: &str) -> Result<&'a [u8], String> {
    f.get(name).map(|v| v.as_slice()).ok_or_else(|| format!("a record lacks its `{name}` field"))
}

fn field_u32(f: &Fields, name: &str) -> Result<u32, String> {
    let v = field(f, name)?;
    (v.len() == 4).then(|| u32_at(v, 0)).ok_or_else(|| format!("field `{name}` is {} bytes, not 4", v.len()))
}

fn field_str(f: &Fields, name: &str) -> Result<String, String> {
    Ok(String::from_utf8_lossy(field(f, name)?).into_owned())
}

/// One record: where it starts, its header fields and its data.
struct Record<'a> {
    start: usize,
    fields: Fields,
    data: &'a [u8],
}

/// Splits records off `buf` starting at `at`; a record that does not fit is reported with what was cut.
fn next_record(buf: &[u8], at: usize) -> Result<Option<(Record<'_>, usize)>, (usize, String)> {
    if at == buf.len() {
        return Ok(None);
    }
    let cut = |what: &str| Err((at, what.to_string()));
    if at + 4 > buf.len() {
        return cut("inside a record's header length");
    }
    let hl = u32_at(buf, at) as usize;
    if at + 4 + hl + 4 > buf.len() {
        return cut("inside a record's header");
    }
    let fields = parse_fields(&buf[at + 4..at + 4 + hl]).map_err(|e| (at, e))?;
    let dl = u32_at(buf, at + 4 + hl) as usize;
    let d0 = at + 8 + hl;
    if d0 + dl > buf.len() {
        return cut("inside a record's data");
    }
    Ok(Some((Record { start: at, fields, data: &buf[d0..d0 + dl] }, d0 + dl)))
}

impl Bag {
    pub fn read(path: &Path) -> Result<Bag, BagError> {
        let bytes = std::fs::read(path).map_err(|source| BagError::Io { file: path.into(), source })?;
        Bag::parse(path, &bytes)
    }

    /// Parses a bag held in memory (`path` only names it in errors).
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Bag, BagError> {
        let file = path.to_path_buf();
        if !bytes.starts_with(MAGIC) {
            return Err(BagError::NotABag { file });
        }
        let len = bytes.len() as u64;
        let mut connections: BTreeMap<u32, Connection> = BTreeMap::new();
        let mut messages: Vec<Message> = Vec::new();
        let format = |offset: usize, what: String| BagError::Format { file: path.into(), offset: offset as u64, what };
        let last = |messages: &[Message], connections: &BTreeMap<u32, Connection>| match messages.last() {
            None => "none (no message was read)".to_string(),
            Some(m) => format!(
                "on {} at t = {:.3} s",
                connections.get(&m.conn).map(|c| c.topic.as_str()).unwrap_or("?"),
                m.time.as_secs()
            ),
        };
        let mut at = MAGIC.len();
        let mut index_pos = None;
        let mut saw_chunk_info = false;
        loop {
            let (rec, next) = match next_record(bytes, at) {
                Ok(Some(r)) => r,
                Ok(None) => break,
                Err((offset, what)) => {
                    salvage_cut_chunk(bytes, at, &mut connections, &mut messages);
                    return Err(BagError::Truncated {
                        file,
                        offset: offset as u64,
                        len,
                        what,
                        last: last(&messages, &connections),
                    });
                }
            };
            let op = field(&rec.fields, "op").map_err(|e| format(rec.start, e))?;
            match op.first().copied() {
                Some(OP_BAG_HEADER) => {
                    let pos = field(&rec.fields, "index_pos").map_err(|e| format(rec.start, e))?;
                    index_pos = Some(u64::from_le_bytes(
                        pos.try_into().map_err(|_| format(rec.start, "index_pos is not 8 bytes".into()))?,
                    ));
                }
                Some(OP_CHUNK) => {
                    let compression = field_str(&rec.fields, "compression").map_err(|e| format(rec.start, e))?;
                    let size = field_u32(&rec.fields, "size").map_err(|e| format(rec.start, e))? as usize;
                    let inner = decompress(&compression, rec.data, size).map_err(|e| format(rec.start, e))?;
                    let mut k = 0;
                    loop {
                        match next_record(&inner, k) {
                            Ok(Some((r, n))) => {
                                read_inner(&r, &mut connections, &mut messages)
                                    .map_err(|e| format(rec.start, format!("in the chunk: {e}")))?;
                                k = n;
                            }
                            Ok(None) => break,
                            Err((o, what)) => return Err(format(rec.start, format!("chunk content cut at byte {o}: {what}"))),
                        }
                    }
                }
                Some(OP_CONNECTION) => {
                    read_inner(&rec, &mut connections, &mut messages).map_err(|e| format(rec.start, e))?;
                }
                Some(OP_MSG_DATA) => {
                    read_inner(&rec, &mut connections, &mut messages).map_err(|e| format(rec.start, e))?;
                }
                Some(OP_CHUNK_INFO) => saw_chunk_info = true,
                Some(OP_INDEX_DATA) => {}
                other => return Err(format(rec.start, format!("unknown record op {other:?}"))),
            }
            at = next;
        }
        match index_pos {
            None => return Err(format(MAGIC.len(), "no bag-header record".into())),
            Some(0) => return Err(BagError::Unindexed { file }),
            Some(p) if p > len => {
                return Err(BagError::Truncated {
                    file,
                    offset: len,
                    len,
                    what: format!("the index should start at byte {p}"),
                    last: last(&messages, &connections),
                })
            }
            _ => {}
        }
        if !saw_chunk_info && !messages.is_empty() {
            return Err(BagError::Truncated {
                file,
                offset: len,
                len,
                what: "the chunk index at the end is missing".into(),
                last: last(&messages, &connections),
            });
        }
        if let Some(m) = messages.iter().find(|m| !connections.contains_key(&m.conn)) {
            return Err(BagError::Format {
                file,
                offset: 0,
                what: format!(
                    "a message at t = {:.3} s names connection {} that the bag never defines",
                    m.time.as_secs(),
                    m.conn
                ),
            });
        }
        // File order is the recorder's receive order; it is kept (header stamps are checked by the
        // reader of each topic).
        Ok(Bag { path: path.into(), connections: connections.into_values().collect(), messages })
    }

    pub fn connection(&self, topic: &str) -> Option<&Connection> {
        self.connections.iter().find(|c| c.topic == topic)
    }

    /// The messages of `topic` in time order (any of its connections).
    pub fn on_topic<'a>(&'a self, topic: &'a str) -> impl Iterator<Item = &'a Message> + 'a {
        let ids: Vec<u32> = self.connections.iter().filter(|c| c.topic == topic).map(|c| c.id).collect();
        self.messages.iter().filter(move |m| ids.contains(&m.conn))
    }

    pub fn topics(&self) -> Vec<String> {
        let mut t: Vec<String> = self.connections.iter().map(|c| format!("{} ({})", c.topic, c.msg_type)).collect();
        t.dedup();
        t
    }
}

/// The complete messages at the start of an uncompressed chunk that the file cuts, so that a truncation
/// error can say where the data stops.
fn salvage_cut_chunk(bytes: &[u8], at: usize, connections: &mut BTreeMap<u32, Connection>, messages: &mut Vec<Message>) {
    if at + 4 > bytes.len() {
        return;
    }
    let hl = u32_at(bytes, at) as usize;
    let Some(h) = bytes.get(at + 4..at + 4 + hl) else { return };
    let Ok(fields) = parse_fields(h) else { return };
    if field(&fields, "op").ok() != Some(&[OP_CHUNK][..]) || field(&fields, "compression").ok() != Some(&b"none"[..]) {
        return;
    }
    let Some(inner) = bytes.get(at + 8 + hl..) else { return };
    let mut k = 0;
    while let Ok(Some((r, n))) = next_record(inner, k) {
        if read_inner(&r, connections, messages).is_err() {
            return;
        }
        k = n;
    }
}

fn read_inner(r: &Record<'_>, connections: &mut BTreeMap<u32, Connection>, messages: &mut Vec<Message>) -> Result<(), String> {
    let op = field(&r.fields, "op")?;
    match op.first().copied() {
        Some(OP_CONNECTION) => {
            let id = field_u32(&r.fields, "conn")?;
            let topic = field_str(&r.fields, "topic")?;
            let inner = parse_fields(r.data)?;
            let c = Connection {
                id,
                topic,
                msg_type: field_str(&inner, "type")?,
                md5sum: field_str(&inner, "md5sum")?,
                definition: field_str(&inner, "message_definition").unwrap_or_default(),
            };
            connections.insert(id, c);
        }
        Some(OP_MSG_DATA) => {
            let conn = field_u32(&r.fields, "conn")?;
            let time = Time::from_bytes(field(&r.fields, "time")?).ok_or("a message's time is not 8 bytes")?;
            messages.push(Message { conn, time, data: r.data.to_vec() });
        }
        other => return Err(format!("unexpected record op {other:?} inside a chunk")),
    }
    Ok(())
}

fn decompress(compression: &str, data: &[u8], size: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(size);
    match compression {
        "none" => out.extend_from_slice(data),
        "bz2" => {
            bzip2::read::BzDecoder::new(data).read_to_end(&mut out).map_err(|e| format!("bz2 chunk: {e}"))?;
        }
        "lz4" => {
            lz4_flex::frame::FrameDecoder::new(data).read_to_end(&mut out).map_err(|e| format!("lz4 chunk: {e}"))?;
        }
        other => return Err(format!("chunk compression `{other}` is not one of none, bz2, lz4")),
    }
    if out.len() != size {
        return Err(format!("a {compression} chunk unpacks to {} bytes, its header says {size}", out.len()));
    }
    Ok(out)
}

fn compress(c: Compression, data: &[u8]) -> std::io::Result<Vec<u8>> {
    use std::io::Write;
    Ok(match c {
        Compression::None => data.to_vec(),
        Compression::Bz2 => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
            e.write_all(data)?;
            e.finish()?
        }
        Compression::Lz4 => {
            let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
            e.write_all(data)?;
            e.finish().map_err(std::io::Error::other)?
        }
    })
}

fn put_record(out: &mut Vec<u8>, fields: &[(&str, &[u8])], data: &[u8]) {
    let mut h = Vec::new();
    for (k, v) in fields {
        h.extend_from_slice(&((k.len() + 1 + v.len()) as u32).to_le_bytes());
        h.extend_from_slice(k.as_bytes());
        h.push(b'=');
        h.extend_from_slice(v);
    }
    out.extend_from_slice(&(h.len() as u32).to_le_bytes());
    out.extend_from_slice(&h);
    out.extend_from_slice(&(data.len() as u32).to_le_bytes());
    out.extend_from_slice(data);
}

fn connection_record(out: &mut Vec<u8>, c: &Connection) {
    let mut d = Vec::new();
    put_record_fields(
        &mut d,
        &[
            ("topic", c.topic.as_bytes()),
            ("type", c.msg_type.as_bytes()),
            ("md5sum", c.md5sum.as_bytes()),
            ("message_definition", c.definition.as_bytes()),
        ],
    );
    put_record(out, &[("op", &[OP_CONNECTION]), ("conn", &c.id.to_le_bytes()), ("topic", c.topic.as_bytes())], &d);
}

fn put_record_fields(out: &mut Vec<u8>, fields: &[(&str, &[u8])]) {
    for (k, v) in fields {
        out.extend_from_slice(&((k.len() + 1 + v.len()) as u32).to_le_bytes());
        out.extend_from_slice(k.as_bytes());
        out.push(b'=');
        out.extend_from_slice(v);
    }
}

/// Collects connections and messages, then writes the whole bag atomically on [`BagWriter::finish`].
pub struct BagWriter {
    path: PathBuf,
    compression: Compression,
    /// Uncompressed bytes per chunk before a new one starts (rosbag's default is 768 KiB).
    chunk_bytes: usize,
    connections: Vec<Connection>,
    messages: Vec<Message>,
}

impl BagWriter {
    pub fn new(path: &Path, compression: Compression) -> BagWriter {
        BagWriter { path: path.into(), compression, chunk_bytes: 768 * 1024, connections: Vec::new(), messages: Vec::new() }
    }

    pub fn with_chunk_bytes(mut self, n: usize) -> BagWriter {
        self.chunk_bytes = n.max(1);
        self
    }

    /// Registers a topic; returns its connection id.
    pub fn add_connection(&mut self, topic: &str, msg_type: &str, md5sum: &str, definition: &str) -> u32 {
        let id = self.connections.len() as u32;
        self.connections.push(Connection {
            id,
            topic: topic.into(),
            msg_type: msg_type.into(),
            md5sum: md5sum.into(),
            definition: definition.into(),
        });
        id
    }

    /// A connection for messages of type `M` on `topic`, with the type's sum and full definition.
    pub fn add_topic<M: RosMessage>(&mut self, topic: &str) -> u32 {
        self.add_connection(topic, M::TYPE, &M::md5sum(), &M::definition())
    }

    pub fn write(&mut self, conn: u32, time: Time, data: Vec<u8>) {
        self.messages.push(Message { conn, time, data });
    }

    /// The file's bytes: chunks in receive-time order with their indexes, then the index section.
    pub fn to_bytes(&self) -> std::io::Result<Vec<u8>> {
        // Stable: messages with the same receive time keep the order they were written in.
        let mut msgs: Vec<&Message> = self.messages.iter().collect();
        msgs.sort_by_key(|m| m.time);
        let mut out = MAGIC.to_vec();
        let header_at = out.len();
        out.resize(header_at + BAG_HEADER_LEN, b' ');
        struct ChunkInfo {
            pos: u64,
            start: Time,
            end: Time,
            counts: BTreeMap<u32, u32>,
        }
        let mut infos = Vec::new();
        let mut i = 0;
        while i < msgs.len() {
            let pos = out.len() as u64;
            let mut inner = Vec::new();
            let mut seen = std::collections::BTreeSet::new();
            let mut index: BTreeMap<u32, Vec<(Time, u32)>> = BTreeMap::new();
            let (start, mut end) = (msgs[i].time, msgs[i].time);
            while i < msgs.len() && (inner.len() < self.chunk_bytes || inner.is_empty()) {
                let m = msgs[i];
                if seen.insert(m.conn) {
                    connection_record(&mut inner, &self.connections[m.conn as usize]);
                }
                index.entry(m.conn).or_default().push((m.time, inner.len() as u32));
                put_record(
                    &mut inner,
                    &[("op", &[OP_MSG_DATA]), ("conn", &m.conn.to_le_bytes()), ("time", &m.time.to_bytes())],
                    &m.data,
                );
                end = end.max(m.time);
                i += 1;
            }
            let packed = compress(self.compression, &inner)?;
            put_record(
                &mut out,
                &[
                    ("op", &[OP_CHUNK]),
                    ("compression", self.compression.name().as_bytes()),
                    ("size", &(inner.len() as u32).to_le_bytes()),
                ],
                &packed,
            );
            let mut counts = BTreeMap::new();
            for (conn, entries) in &index {
                let mut d = Vec::new();
                for (t, off) in entries {
                    d.extend_from_slice(&t.to_bytes());
                    d.extend_from_slice(&off.to_le_bytes());
                }
                put_record(
                    &mut out,
                    &[
                        ("op", &[OP_INDEX_DATA]),
                        ("ver", &1u32.to_le_bytes()),
                        ("conn", &conn.to_le_bytes()),
                        ("count", &(entries.len() as u32).to_le_bytes()),
                    ],
                    &d,
                );
                counts.insert(*conn, entries.len() as u32);
            }
            infos.push(ChunkInfo { pos, start, end, counts });
        }
        let index_pos = out.len() as u64;
        for c in &self.connections {
            connection_record(&mut out, c);
        }
        for ci in &infos {
            let mut d = Vec::new();
            for (conn, n) in &ci.counts {
                d.extend_from_slice(&conn.to_le_bytes());
                d.extend_from_slice(&n.to_le_bytes());
            }
            put_record(
                &mut out,
                &[
                    ("op", &[OP_CHUNK_INFO]),
                    ("ver", &1u32.to_le_bytes()),
                    ("chunk_pos", &ci.pos.to_le_bytes()),
                    ("start_time", &ci.start.to_bytes()),
                    ("end_time", &ci.end.to_bytes()),
                    ("count", &(ci.counts.len() as u32).to_le_bytes()),
                ],
                &d,
            );
        }
        // The bag header, padded with spaces in its data to exactly BAG_HEADER_LEN bytes.
        let mut h = Vec::new();
        let fields: [(&str, &[u8]); 4] = [
            ("op", &[OP_BAG_HEADER]),
            ("index_pos", &index_pos.to_le_bytes()),
            ("conn_count", &(self.connections.len() as u32).to_le_bytes()),
            ("chunk_count", &(infos.len() as u32).to_le_bytes()),
        ];
        put_record(&mut h, &fields, &[]);
        let pad = BAG_HEADER_LEN - h.len();
        h.clear();
        put_record(&mut h, &fields, &vec![b' '; pad]);
        out[header_at..header_at + BAG_HEADER_LEN].copy_from_slice(&h);
        Ok(out)
    }

    pub fn finish(self) -> anyhow::Result<()> {
        let bytes = self.to_bytes().map_err(|e| anyhow::anyhow!("{}: compressing a chunk: {e}", self.path.display()))?;
        super::write_atomic(&self.path, &bytes)
    }
}
