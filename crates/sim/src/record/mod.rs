//! MCAP logs with ROS 2 messages: demonstrations, executed plans and planner traces that
//! Foxglove and ROS 2 tools (rosbag2's MCAP storage) open.
//!
//! Every file has the `ros2` profile; every channel has message encoding `cdr`, schema
//! encoding `ros2msg` (the full `.msg` text with its dependencies, as rosbag2 writes it)
//! and the channel metadata rosbag2 needs (`offered_qos_profiles`; transient-local for
//! latched topics such as `/tf_static`, `/robot_description` and `/needle/level`).
//! Chunks are zstd-compressed and small ([`CHUNK_SIZE`]), so that a file cut short loses
//! little.
//!
//! - [`LogWriter`] wraps [`mcap::Writer`] over any `Write + Seek`: topics are added with
//!   their message type, messages are written with their log time.
//! - [`Log::read`] reads a whole file, checks the schema of every topic a reader needs
//!   ([`Log::require`]) and, when the file is damaged (cut short, a chunk whose CRC fails),
//!   keeps what precedes the damage and says in [`Log::damage`] how much was lost.
//! - [`needle`]: trials and plans of Needle Master; [`ros`]: arm demonstrations and trials
//!   as ROS 2 records them (`/joint_states`, `/tf`), read into a task spec's recordings.
//!   `needle` comes with the crate's `needle` feature, `ros` with its `arm` feature.
//! - [`cdr`], [`msgs`]: the CDR encoding and the message types.

pub mod cdr;
pub mod msgs;
#[cfg(feature = "needle")]
pub mod needle;
#[cfg(feature = "arm")]
pub mod ros;

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

use msgs::RosMessage;

use crate::error::{Error, Result};

/// Target size of a chunk before compression (bytes).
pub const CHUNK_SIZE: u64 = 64 * 1024;

/// The MCAP profile of our files.
pub const PROFILE: &str = "ros2";

/// Whether `path` names an MCAP file (extension `.mcap`, any case).
pub fn is_mcap(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// How a topic is published: `Volatile` for streams, `TransientLocal` for latched topics
/// (a late subscriber still gets the last message).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Durability {
    /// A stream.
    Volatile,
    /// Latched.
    TransientLocal,
}

/// The `offered_qos_profiles` channel metadata, in rosbag2's YAML (reliable, keep-last,
/// `durability` as given; infinite deadline, lifespan and lease).
pub fn offered_qos_profiles(durability: Durability) -> String {
    let d = match durability {
        Durability::TransientLocal => 1,
        Durability::Volatile => 2,
    };
    let inf = "\n    sec: 2147483647\n    nsec: 4294967295";
    format!(
        "- history: 1\n  depth: {}\n  reliability: 1\n  durability: {d}\n  deadline:{inf}\n  lifespan:{inf}\n  liveliness: 1\n  liveliness_lease_duration:{inf}\n  avoid_ros_namespace_conventions: false",
        if durability == Durability::TransientLocal {
            1
        } else {
            10
        }
    )
}

/// Writes an MCAP log of ROS 2 messages.
pub struct LogWriter<W: Write + Seek> {
    inner: mcap::Writer<W>,
    path: PathBuf,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, u16>,
    sequence: u32,
    buf: cdr::CdrWriter,
    messages: u64,
    bytes: u64,
}

impl<W: Write + Seek> fmt::Debug for LogWriter<W> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LogWriter")
            .field("path", &self.path)
            .field("channels", &self.channels)
            .field("messages", &self.messages)
            .finish_non_exhaustive()
    }
}

impl LogWriter<std::io::BufWriter<std::fs::File>> {
    /// Creates the file `path`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let f = std::fs::File::create(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::new(std::io::BufWriter::new(f), path)
    }
}

impl<W: Write + Seek> LogWriter<W> {
    /// A log written to `w`; `path` names it in errors.
    pub fn new(w: W, path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let inner = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(concat!("skillplan/", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(CHUNK_SIZE))
            .create(w)
            .map_err(|e| Error::mcap(&path, e.to_string()))?;
        Ok(Self {
            inner,
            path,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            sequence: 0,
            buf: cdr::CdrWriter::new(),
            messages: 0,
            bytes: 0,
        })
    }

    fn err(&self, e: mcap::McapError) -> Error {
        Error::mcap(&self.path, e.to_string())
    }

    /// Adds the topic `topic` of message type `M` (again: the same channel), with extra
    /// channel metadata `extra` beside `offered_qos_profiles`.
    pub fn add_topic<M: RosMessage>(
        &mut self,
        topic: &str,
        durability: Durability,
        extra: &[(&str, String)],
    ) -> Result<u16> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema = match self.schemas.get(M::TYPE) {
            Some(&id) => id,
            None => {
                let id = self
                    .inner
                    .add_schema(M::TYPE, "ros2msg", M::definition().as_bytes())
                    .map_err(|e| self.err(e))?;
                self.schemas.insert(M::TYPE, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert(
            "offered_qos_profiles".to_string(),
            offered_qos_profiles(durability),
        );
        for (k, v) in extra {
            meta.insert(k.to_string(), v.clone());
        }
        let id = self
            .inner
            .add_channel(schema, topic, "cdr", &meta)
            .map_err(|e| self.err(e))?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }

    /// Writes `msg` on `topic` at `log_time_ns` (nanoseconds); a topic not yet added is
    /// added as a volatile stream.
    pub fn write<M: RosMessage>(&mut self, topic: &str, log_time_ns: u64, msg: &M) -> Result<()> {
        let channel_id = match self.channels.get(topic) {
            Some(&id) => id,
            None => self.add_topic::<M>(topic, Durability::Volatile, &[])?,
        };
        self.buf.clear();
        msg.enc(&mut self.buf);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.messages += 1;
        self.bytes += self.buf.bytes().len() as u64;
        let r = self.inner.write_to_known_channel(&header, self.buf.bytes());
        r.map_err(|e| self.err(e))
    }

    /// Writes a metadata record (name and string map).
    pub fn metadata(&mut self, name: &str, entries: &[(&str, String)]) -> Result<()> {
        let m = mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries
                .iter()
                .map(|(k, v)| (k.to_string(), v.clone()))
                .collect(),
        };
        let r = self.inner.write_metadata(&m);
        r.map_err(|e| self.err(e))
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Bytes of message data (CDR) written so far, before compression.
    pub fn message_bytes(&self) -> u64 {
        self.bytes
    }

    /// Finishes the file (summary, footer) and hands back the sink.
    pub fn finish(mut self) -> Result<W> {
        let r = self.inner.finish();
        r.map_err(|e| self.err(e))?;
        Ok(self.inner.into_inner())
    }
}

/// A channel of a log.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelInfo {
    /// The channel id in the file.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Schema name (`pkg/msg/Type`; empty without a schema).
    pub schema_name: String,
    /// Schema encoding (`ros2msg`).
    pub schema_encoding: String,
    /// Message encoding (`cdr`).
    pub message_encoding: String,
    /// Channel metadata.
    pub metadata: BTreeMap<String, String>,
}

/// One message of a log.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawMessage {
    /// Index into [`Log::channels`].
    pub channel: usize,
    /// Log time, nanoseconds.
    pub log_time: u64,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// Where and how a log was damaged, and what was lost.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset of the first damaged record.
    pub offset: u64,
    /// Length of the file as read.
    pub file_len: u64,
    /// Bytes from the damage to the end of the file, not read.
    pub bytes_dropped: u64,
    /// Messages read intact (before the damage).
    pub messages_read: usize,
    /// Messages lost, when the file's summary says how many it had.
    pub messages_lost: Option<u64>,
    /// What was found wrong.
    pub cause: String,
}

impl fmt::Display for Damage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "damaged at byte {} of {} ({}): kept {} messages before it, dropped the last {} bytes",
            self.offset, self.file_len, self.cause, self.messages_read, self.bytes_dropped
        )?;
        match self.messages_lost {
            Some(n) => write!(f, "; {n} messages lost"),
            None => write!(
                f,
                "; the file has no summary to say how many messages were lost"
            ),
        }
    }
}

/// A whole MCAP log in memory.
#[derive(Clone, Debug)]
pub struct Log {
    /// The file.
    pub path: PathBuf,
    /// The header's profile.
    pub profile: String,
    /// Channels, in the order first seen.
    pub channels: Vec<ChannelInfo>,
    /// Messages in file order.
    pub messages: Vec<RawMessage>,
    /// Metadata records.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// Set when the file is damaged; everything before the damage was read.
    pub damage: Option<Damage>,
}

/// Schemas seen while reading: id to (name, encoding).
type Schemas = HashMap<u16, (String, String)>;

impl Log {
    /// Reads the file `path`.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(&bytes, path)
    }

    /// Reads a log held in memory; `path` names it in errors.
    pub fn from_bytes(buf: &[u8], path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if buf.len() < mcap::MAGIC.len() || &buf[..mcap::MAGIC.len()] != mcap::MAGIC {
            return Err(Error::mcap(
                &path,
                "not an MCAP file (the file does not start with the MCAP magic bytes)",
            ));
        }
        let mut log = Log {
            path: path.clone(),
            profile: String::new(),
            channels: Vec::new(),
            messages: Vec::new(),
            metadata: Vec::new(),
            damage: None,
        };
        let mut schemas = Schemas::new();
        let mut by_id: HashMap<u16, usize> = HashMap::new();
        let mut pos = mcap::MAGIC.len();
        let mut footer = false;
        let mut data_end = false;
        let mut damage: Option<(usize, String)> = None;
        while pos < buf.len() {
            if buf.len() - pos < 9 {
                damage = Some((
                    pos,
                    "the file ends inside a record's opcode and length".into(),
                ));
                break;
            }
            let op = buf[pos];
            let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap());
            let avail = (buf.len() - pos - 9) as u64;
            if len > avail {
                damage = Some((
                    pos,
                    format!(
                        "the file ends {avail} bytes into a {len}-byte {} record",
                        op_name(op)
                    ),
                ));
                break;
            }
            let body = &buf[pos + 9..pos + 9 + len as usize];
            let record = match parse_record(op, body) {
                Ok(Some(r)) => r,
                Ok(None) => {
                    pos += 9 + len as usize;
                    continue;
                }
                Err(cause) => {
                    damage = Some((pos, cause));
                    break;
                }
            };
            use mcap::records::Record;
            match record {
                Record::Header(h) => log.profile = h.profile,
                Record::Chunk { header, data } => {
                    let chunk = chunk_records(&header, &data);
                    let records = match &chunk {
                        Ok(c) => c.records(),
                        Err(cause) => Err(cause.clone()),
                    };
                    let records = match records {
                        Ok(r) => r,
                        Err(cause) => {
                            damage = Some((pos, format!("corrupted chunk: {cause}")));
                            break;
                        }
                    };
                    // A chunk is kept whole or not at all: its records came from one write.
                    let before = (log.channels.len(), log.messages.len(), log.metadata.len());
                    let mut bad = None;
                    for (op, body) in records {
                        let taken = match parse_record(op, body) {
                            Ok(Some(r)) => log.take(r, &mut schemas, &mut by_id),
                            Ok(None) => Ok(()),
                            Err(cause) => Err(format!("{cause} (in a chunk)")),
                        };
                        if let Err(cause) = taken {
                            bad = Some(cause);
                            break;
                        }
                    }
                    if let Some(cause) = bad {
                        log.channels.truncate(before.0);
                        by_id.retain(|_, i| *i < before.0);
                        log.messages.truncate(before.1);
                        log.metadata.truncate(before.2);
                        damage = Some((pos, cause));
                        break;
                    }
                }
                Record::Footer(_) => {
                    footer = true;
                    pos += 9 + len as usize;
                    break;
                }
                Record::DataEnd(_) => data_end = true,
                r => {
                    if let Err(cause) = log.take(r, &mut schemas, &mut by_id) {
                        damage = Some((pos, cause));
                        break;
                    }
                }
            }
            pos += 9 + len as usize;
        }
        if damage.is_none() && !footer {
            damage = Some((pos, "the file ends before its footer".into()));
        }
        if let Some((at, cause)) = damage {
            if log.messages.is_empty() && log.channels.is_empty() {
                return Err(Error::mcap(
                    &path,
                    format!("damaged at byte {at} before any channel or message: {cause}"),
                ));
            }
            let total = summary_message_count(buf);
            log.damage = Some(Damage {
                offset: at as u64,
                file_len: buf.len() as u64,
                bytes_dropped: (buf.len() - at) as u64,
                messages_read: log.messages.len(),
                messages_lost: if data_end {
                    Some(0)
                } else {
                    total.map(|t| t.saturating_sub(log.messages.len() as u64))
                },
                cause,
            });
        }
        Ok(log)
    }

    fn take(
        &mut self,
        r: mcap::records::Record<'_>,
        schemas: &mut Schemas,
        by_id: &mut HashMap<u16, usize>,
    ) -> std::result::Result<(), String> {
        use mcap::records::Record;
        match r {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                if by_id.contains_key(&c.id) {
                    return Ok(());
                }
                let (schema_name, schema_encoding) = if c.schema_id == 0 {
                    (String::new(), String::new())
                } else {
                    schemas.get(&c.schema_id).cloned().ok_or_else(|| {
                        format!(
                            "channel '{}' names schema {} before any schema record of that id",
                            c.topic, c.schema_id
                        )
                    })?
                };
                by_id.insert(c.id, self.channels.len());
                self.channels.push(ChannelInfo {
                    id: c.id,
                    topic: c.topic,
                    schema_name,
                    schema_encoding,
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                });
            }
            Record::Message { header, data } => {
                let channel = *by_id.get(&header.channel_id).ok_or_else(|| {
                    format!(
                        "message {} is on channel {}, which no channel record defines",
                        header.sequence, header.channel_id
                    )
                })?;
                self.messages.push(RawMessage {
                    channel,
                    log_time: header.log_time,
                    data: data.into_owned(),
                });
            }
            Record::Metadata(m) => self.metadata.push((m.name, m.metadata)),
            _ => {}
        }
        Ok(())
    }

    /// The channel of `topic`.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }

    /// Checks that `topic` exists with schema `M` in `ros2msg`/`cdr`: a missing channel or
    /// another schema is an error naming the file, the topic and the schema.
    pub fn require<M: RosMessage>(&self, topic: &str) -> Result<&ChannelInfo> {
        let c = self.channel(topic).ok_or_else(|| Error::MissingChannel {
            path: self.path.clone(),
            topic: topic.to_string(),
            schema: M::TYPE.to_string(),
            topics: self.channels.iter().map(|c| c.topic.clone()).collect(),
        })?;
        self.check::<M>(c)?;
        Ok(c)
    }

    fn check<M: RosMessage>(&self, c: &ChannelInfo) -> Result<()> {
        if c.schema_name != M::TYPE || c.schema_encoding != "ros2msg" || c.message_encoding != "cdr"
        {
            return Err(Error::UnknownSchema {
                path: self.path.clone(),
                topic: c.topic.clone(),
                found: format!(
                    "schema '{}' (schema encoding '{}', message encoding '{}')",
                    c.schema_name, c.schema_encoding, c.message_encoding
                ),
                expected: format!("{} in ros2msg with cdr messages", M::TYPE),
            });
        }
        Ok(())
    }

    /// Decodes every message on `topic` as `M` (an absent topic gives none; another
    /// schema is an error), with its log time.
    pub fn decode<M: RosMessage>(&self, topic: &str) -> Result<Vec<(u64, M)>> {
        let Some(ci) = self.channels.iter().position(|c| c.topic == topic) else {
            return Ok(Vec::new());
        };
        self.check::<M>(&self.channels[ci])?;
        self.messages
            .iter()
            .filter(|m| m.channel == ci)
            .enumerate()
            .map(|(i, m)| {
                M::from_cdr(&m.data)
                    .map(|v| (m.log_time, v))
                    .map_err(|e| Error::Decode {
                        path: self.path.clone(),
                        topic: topic.to_string(),
                        schema: M::TYPE.to_string(),
                        index: i,
                        message: e.to_string(),
                    })
            })
            .collect()
    }

    /// The first metadata record named `name`.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, m)| m)
    }
}

/// The record of opcode `op` whose body is `body`, when it is one [`Log`] keeps (header,
/// schema, channel, message, chunk, metadata, footer, data end; `None` for the indexes,
/// statistics, attachments and summary offsets, which it skips).
///
/// Every length a kept record declares inside its body (strings, maps, schema data, the
/// chunk's records) is checked against the body first: `mcap::parse_record` reserves a
/// string's declared length before reading it.
fn parse_record(
    op: u8,
    body: &[u8],
) -> std::result::Result<Option<mcap::records::Record<'_>>, String> {
    use mcap::records::op as o;
    let mut f = Fields { body, pos: 0 };
    let laid_out = match op {
        o::HEADER => f.string().and_then(|_| f.string()),
        o::FOOTER => f.skip(20),
        o::SCHEMA => f
            .skip(2)
            .and_then(|_| f.string())
            .and_then(|_| f.string())
            .and_then(|_| f.bytes32()),
        o::CHANNEL => f
            .skip(4)
            .and_then(|_| f.string())
            .and_then(|_| f.string())
            .and_then(|_| f.string_map()),
        o::MESSAGE => f.skip(22),
        o::CHUNK => f
            .skip(28)
            .and_then(|_| f.string())
            .and_then(|_| f.bytes64()),
        o::METADATA => f.string().and_then(|_| f.string_map()),
        o::DATA_END => f.skip(4),
        _ => return Ok(None),
    };
    laid_out.map_err(|what| format!("{} record: {what}", op_name(op)))?;
    mcap::parse_record(op, body)
        .map(Some)
        .map_err(|e| format!("unreadable {} record: {e}", op_name(op)))
}

/// Walks the fields of a record body, checking each declared length against the bytes left.
struct Fields<'a> {
    body: &'a [u8],
    pos: usize,
}

impl Fields<'_> {
    fn left(&self) -> usize {
        self.body.len() - self.pos
    }

    fn skip(&mut self, n: usize) -> std::result::Result<(), String> {
        if n > self.left() {
            return Err(format!(
                "{n} bytes needed at byte {} of its {}-byte body",
                self.pos,
                self.body.len()
            ));
        }
        self.pos += n;
        Ok(())
    }

    fn len32(&mut self) -> std::result::Result<usize, String> {
        let at = self.pos;
        self.skip(4)?;
        Ok(u32::from_le_bytes(self.body[at..at + 4].try_into().unwrap()) as usize)
    }

    /// A string, a `u32` length and the bytes.
    fn string(&mut self) -> std::result::Result<(), String> {
        let n = self.len32()?;
        self.skip(n).map_err(|_| {
            format!(
                "a {n}-byte string at byte {} of its {}-byte body",
                self.pos,
                self.body.len()
            )
        })
    }

    /// Bytes with a `u32` length.
    fn bytes32(&mut self) -> std::result::Result<(), String> {
        let n = self.len32()?;
        self.skip(n)
    }

    /// Bytes with a `u64` length.
    fn bytes64(&mut self) -> std::result::Result<(), String> {
        let at = self.pos;
        self.skip(8)?;
        let n = u64::from_le_bytes(self.body[at..at + 8].try_into().unwrap());
        self.skip(usize::try_from(n).unwrap_or(usize::MAX))
    }

    /// A `map<string, string>`: a `u32` byte length, then key and value strings filling it.
    fn string_map(&mut self) -> std::result::Result<(), String> {
        let n = self.len32()?;
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.body.len())
            .ok_or_else(|| {
                format!(
                    "a {n}-byte map at byte {} of its {}-byte body",
                    self.pos,
                    self.body.len()
                )
            })?;
        let mut inner = Fields {
            body: &self.body[..end],
            pos: self.pos,
        };
        while inner.pos < end {
            inner.string()?;
            inner.string()?;
        }
        self.pos = end;
        Ok(())
    }
}

/// The message count of the file's statistics record, read by walking the summary section
/// the footer points at (a damaged file's summary may be damaged too: then `None`).
fn summary_message_count(buf: &[u8]) -> Option<u64> {
    let magic = mcap::MAGIC.len();
    // Footer: opcode, length 20, summary start, summary offset start, CRC; then the magic.
    let footer = buf.len().checked_sub(magic + 9 + 20)?;
    if buf[footer] != mcap::records::op::FOOTER {
        return None;
    }
    let start = u64::from_le_bytes(buf[footer + 9..footer + 17].try_into().ok()?);
    let mut pos = usize::try_from(start)
        .ok()
        .filter(|&s| s > 0 && s < footer)?;
    // `pos` may jump past the footer on a damaged length, so compare by addition.
    while pos + 9 <= footer {
        let op = buf[pos];
        let len =
            usize::try_from(u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().ok()?)).ok()?;
        let end = (pos + 9).checked_add(len).filter(|&e| e <= footer)?;
        let body = &buf[pos + 9..end];
        if op == mcap::records::op::STATISTICS {
            return Some(u64::from_le_bytes(body.get(..8)?.try_into().ok()?));
        }
        pos = end;
    }
    None
}

/// The largest chunk we decompress (bytes): far above what writers make (ours:
/// [`CHUNK_SIZE`]; rosbag2: 768 KiB), low enough that a damaged size cannot exhaust memory.
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// The most a zstd frame can expand per compressed byte: a 4-byte RLE block makes at most
/// 128 KiB. A chunk declaring more than this times its compressed size is damaged.
const ZSTD_MAX_RATIO: u64 = 32 * 1024;

/// The records of a chunk, `(opcode, body)`, decompressed and CRC-checked. Every size the
/// chunk declares is checked against what its bytes can hold before anything is allocated,
/// so a damaged size is a damage, not an allocation failure.
fn chunk_records<'a>(
    header: &mcap::records::ChunkHeader,
    data: &'a [u8],
) -> std::result::Result<ChunkBytes<'a>, String> {
    let declared = header.uncompressed_size;
    let bytes: std::borrow::Cow<'a, [u8]> = match header.compression.as_str() {
        "" => {
            if declared != data.len() as u64 {
                return Err(format!(
                    "uncompressed chunk of {} bytes declares {declared}",
                    data.len()
                ));
            }
            data.into()
        }
        "zstd" => {
            let most = (data.len() as u64).saturating_mul(ZSTD_MAX_RATIO);
            if declared > most || declared > MAX_CHUNK_BYTES {
                return Err(format!(
                    "chunk declares {declared} bytes uncompressed, more than its {} zstd bytes \
                     can hold (or above the {MAX_CHUNK_BYTES}-byte limit)",
                    data.len()
                ));
            }
            let out = zstd::bulk::decompress(data, declared as usize)
                .map_err(|e| format!("chunk does not decompress: {e}"))?;
            if out.len() as u64 != declared {
                return Err(format!(
                    "chunk decompresses to {} bytes, not the {declared} it declares",
                    out.len()
                ));
            }
            out.into()
        }
        other => return Err(format!("chunk compression '{other}' is not supported")),
    };
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&bytes);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "chunk CRC is {crc:#010x}, the chunk says {:#010x}",
                header.uncompressed_crc
            ));
        }
    }
    Ok(ChunkBytes { bytes })
}

/// A chunk's records, decompressed.
struct ChunkBytes<'a> {
    bytes: std::borrow::Cow<'a, [u8]>,
}

impl ChunkBytes<'_> {
    /// The records `(opcode, body)`, each length checked against the bytes left.
    fn records(&self) -> std::result::Result<Vec<(u8, &[u8])>, String> {
        let b: &[u8] = &self.bytes;
        let mut out = Vec::new();
        let mut pos = 0;
        while pos < b.len() {
            if b.len() - pos < 9 {
                return Err(format!(
                    "a chunk ends inside a record's opcode and length (byte {pos} of {})",
                    b.len()
                ));
            }
            let op = b[pos];
            let len = u64::from_le_bytes(b[pos + 1..pos + 9].try_into().unwrap());
            let avail = (b.len() - pos - 9) as u64;
            if len > avail {
                return Err(format!(
                    "a {len}-byte {} record in a chunk has only {avail} bytes left",
                    op_name(op)
                ));
            }
            out.push((op, &b[pos + 9..pos + 9 + len as usize]));
            pos += 9 + len as usize;
        }
        Ok(out)
    }
}

fn op_name(op: u8) -> &'static str {
    use mcap::records::op;
    match op {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::METADATA => "metadata",
        op::DATA_END => "data end",
        op::STATISTICS => "statistics",
        _ => "unknown",
    }
}
