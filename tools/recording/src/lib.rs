//! # dgv-recording
//!
//! Recordings: one MCAP file per episode holding the same messages as the live shared-memory
//! traffic, byte for byte (the `repr(C)` layout of the contract), plus an `episode` metadata
//! record (task, seed, success, perturbations, …).
//!
//! Each topic is one channel (`joint_state`, `perception_priors`, …) with message encoding
//! [`MESSAGE_ENCODING`]; its schema is named by the iceoryx2 type name (`dgv.v1.JointState`)
//! and holds the type's layout as JSON (`dgv schema --json`), so a reader can check it.
//! `log_time` is when the recorder received the message (`CLOCK_MONOTONIC`, ns),
//! `publish_time` the message's own timestamp.
//!
//! **Crash safety.** The recorder closes a chunk at least every [`FLUSH_INTERVAL_NS`] of log
//! time and every [`CHUNK_SIZE_BYTES`], and hands each closed chunk to the disk (`fdatasync`),
//! so a recorder that is killed loses at most the chunk in progress. The `episode` metadata
//! known at the start is written first; the outcome, when there is one, in a second `episode`
//! record at the end (a reader merges them in order). A file without its end (no footer
//! magic) is read up to its last complete record: [`Recording::truncated`] says how much was
//! salvaged, and a torn record is never read. [`Recording::write_complete`] rewrites it whole.
//!
//! ```
//! use dgv_recording::{Recorder, Recording};
//! let path = std::env::temp_dir().join("dgv-doc-recording.mcap");
//! let task = [("task".to_string(), "TwoArmLift".to_string())].into();
//! let mut r = Recorder::create(&path, &task).unwrap();
//! let mut js = dgv_ipc::JointState::zeroed();
//! js.sequence = 7;
//! r.write(dgv_ipc::Topic::JointState, &js, 1_000).unwrap();
//! r.finish([("success".to_string(), "true".to_string())].into()).unwrap();
//! let rec = Recording::open(&path).unwrap();
//! assert_eq!(rec.metadata["task"], "TwoArmLift");
//! assert_eq!(rec.metadata["success"], "true");
//! assert!(rec.truncated.is_none());
//! let back: dgv_ipc::JointState = rec.messages[0].decode().unwrap();
//! assert_eq!(back.sequence, 7);
//! ```

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

use dgv_ipc::{
    ActionIncrements, ActionProposal, Diagnostics, JointState, PerceptionPriors, TaskCommand, Topic,
};

/// Message encoding of every channel: the contract's `repr(C)` bytes.
pub const MESSAGE_ENCODING: &str = "dgv-repr-c";
/// Name of the episode metadata record.
pub const EPISODE_METADATA: &str = "episode";
/// The recorder closes and syncs a chunk at least this often (log time, ns).
pub const FLUSH_INTERVAL_NS: u64 = 1_000_000_000;
/// ... and when its uncompressed size passes this (bytes).
pub const CHUNK_SIZE_BYTES: u64 = 1 << 20;

/// A contract type that can be stored as its raw bytes.
pub trait WireMessage: Copy + 'static {
    /// The iceoryx2 type name.
    fn type_name() -> &'static str;
    /// The topic(s) this type travels on must match this check.
    fn carried_by(topic: Topic) -> bool;
    /// The message's own timestamp (ns), 0 when it has none.
    fn timestamp_ns(&self) -> u64;
}

macro_rules! wire_message {
    ($ty:ty, $name:literal, [$($topic:ident),+], $stamp:expr) => {
        impl WireMessage for $ty {
            fn type_name() -> &'static str {
                $name
            }
            fn carried_by(topic: Topic) -> bool {
                matches!(topic, $(Topic::$topic)|+)
            }
            fn timestamp_ns(&self) -> u64 {
                let stamp: fn(&$ty) -> u64 = $stamp;
                stamp(self)
            }
        }
    };
}
wire_message!(JointState, "dgv.v1.JointState", [JointState], |m| m.timestamp_ns);
wire_message!(
    PerceptionPriors,
    "dgv.v1.PerceptionPriors",
    [PerceptionPriors],
    |m| m.timestamp_ns
);
wire_message!(TaskCommand, "dgv.v1.TaskCommand", [TaskCommand], |m| m
    .timestamp_ns);
wire_message!(
    ActionIncrements,
    "dgv.v1.ActionIncrements",
    [ActionIncrements, AppliedActions],
    |m| m.t0_ns
);
wire_message!(Diagnostics, "dgv.v1.Diagnostics", [Diagnostics], |m| m
    .actual_wakeup_ns);
wire_message!(ActionProposal, "dgv.v1.ActionProposal", [ActionProposal], |m| m
    .timestamp_ns);

/// Type carried by a topic.
pub fn type_name_of(topic: Topic) -> &'static str {
    match topic {
        Topic::JointState => JointState::type_name(),
        Topic::PerceptionPriors => PerceptionPriors::type_name(),
        Topic::TaskCommand => TaskCommand::type_name(),
        Topic::ActionIncrements | Topic::AppliedActions => ActionIncrements::type_name(),
        Topic::Diagnostics => Diagnostics::type_name(),
        Topic::ActionProposal => ActionProposal::type_name(),
    }
}

fn bytes_of<T: WireMessage>(message: &T) -> &[u8] {
    // SAFETY: the contract types are repr(C), contain only integers and floats and have no
    // padding (ipc's layout test), so every byte is initialized.
    unsafe { std::slice::from_raw_parts((message as *const T).cast::<u8>(), size_of::<T>()) }
}

/// A recording that cannot be written or read.
#[derive(Debug)]
pub enum RecordingError {
    /// File system.
    Io(std::io::Error),
    /// MCAP encoding.
    Mcap(String),
    /// A channel or message that does not belong to the contract.
    Contract(String),
}

impl fmt::Display for RecordingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RecordingError::Io(e) => write!(f, "recording: {e}"),
            RecordingError::Mcap(e) => write!(f, "recording is not valid MCAP: {e}"),
            RecordingError::Contract(e) => write!(f, "recording does not match the dgv.v1 contract: {e}"),
        }
    }
}

impl std::error::Error for RecordingError {}

impl From<std::io::Error> for RecordingError {
    fn from(e: std::io::Error) -> Self {
        RecordingError::Io(e)
    }
}

impl From<mcap::McapError> for RecordingError {
    fn from(e: mcap::McapError) -> Self {
        RecordingError::Mcap(e.to_string())
    }
}

/// The file under the MCAP writer: a flush (the writer's, after each closed chunk) also
/// hands the data to the disk, from a thread of its own. `fdatasync` can take tens of
/// milliseconds on a busy disk, longer than the subscribers' 4-sample buffers last the
/// recorder's drain loop at 100 Hz; in the loop it lost messages. Finishing the file syncs it
/// in the foreground.
struct SyncedFile {
    file: File,
    sync_requests: Option<std::sync::mpsc::SyncSender<()>>,
    syncer: Option<std::thread::JoinHandle<()>>,
}

impl SyncedFile {
    fn new(file: File) -> std::io::Result<Self> {
        let to_sync = file.try_clone()?;
        // One request queued at most: a sync that starts after a flush covers it.
        let (sync_requests, requests) = std::sync::mpsc::sync_channel::<()>(1);
        let syncer = std::thread::Builder::new()
            .name("dgv-record-sync".into())
            .spawn(move || {
                for () in requests {
                    let _ = to_sync.sync_data();
                }
            })?;
        Ok(Self {
            file,
            sync_requests: Some(sync_requests),
            syncer: Some(syncer),
        })
    }

    /// Stops the background syncs and syncs in the foreground, reporting its error.
    fn sync_now(&mut self) -> std::io::Result<()> {
        self.sync_requests.take();
        if let Some(syncer) = self.syncer.take() {
            let _ = syncer.join();
        }
        self.file.sync_data()
    }
}

impl Drop for SyncedFile {
    fn drop(&mut self) {
        self.sync_requests.take();
        if let Some(syncer) = self.syncer.take() {
            let _ = syncer.join();
        }
    }
}

impl Write for SyncedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.file.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        if let Some(requests) = &self.sync_requests {
            // Full: a sync is queued and will cover these writes too.
            let _ = requests.try_send(());
        }
        Ok(())
    }
}

impl Seek for SyncedFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.file.seek(pos)
    }
}

/// Writes one episode.
pub struct Recorder {
    writer: mcap::Writer<BufWriter<SyncedFile>>,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    last_flush_ns: Option<u64>,
}

fn layout_json(type_name: &str) -> Vec<u8> {
    let layout = dgv_ipc::layout::all()
        .into_iter()
        .find(|t| t.type_name == type_name)
        .expect("contract type");
    let fields: Vec<String> = layout
        .fields
        .iter()
        .map(|f| {
            format!(
                "{{\"name\":\"{}\",\"offset\":{},\"size\":{},\"element\":\"{}\",\"shape\":{:?}}}",
                f.name, f.offset, f.size, f.element, f.shape
            )
        })
        .collect();
    format!(
        "{{\"type_name\":\"{}\",\"size\":{},\"fields\":[{}]}}",
        layout.type_name,
        layout.size,
        fields.join(",")
    )
    .into_bytes()
}

impl Recorder {
    /// Creates `path` with one channel per topic and the episode metadata known at the start
    /// (written at once).
    pub fn create(path: &Path, metadata: &BTreeMap<String, String>) -> Result<Self, RecordingError> {
        let options = mcap::WriteOptions::new().chunk_size(Some(CHUNK_SIZE_BYTES));
        let mut writer = options.create(BufWriter::new(SyncedFile::new(File::create(path)?)?))?;
        let mut channels = BTreeMap::new();
        for topic in Topic::ALL {
            let type_name = type_name_of(topic);
            let schema = writer.add_schema(type_name, "dgv-layout-json", &layout_json(type_name))?;
            let metadata = BTreeMap::from([("type_name".to_string(), type_name.to_string())]);
            channels.insert(
                topic.suffix(),
                writer.add_channel(schema, topic.suffix(), MESSAGE_ENCODING, &metadata)?,
            );
        }
        if !metadata.is_empty() {
            writer.write_metadata(&mcap::records::Metadata {
                name: EPISODE_METADATA.into(),
                metadata: metadata.clone(),
            })?;
        }
        writer.flush()?;
        Ok(Self {
            writer,
            channels,
            sequence: 0,
            last_flush_ns: None,
        })
    }

    /// Appends `message` on `topic`, received at `log_time_ns`.
    pub fn write<T: WireMessage>(
        &mut self,
        topic: Topic,
        message: &T,
        log_time_ns: u64,
    ) -> Result<(), RecordingError> {
        if !T::carried_by(topic) {
            return Err(RecordingError::Contract(format!(
                "{} is not carried by `{topic}`",
                T::type_name()
            )));
        }
        self.write_bytes(topic, bytes_of(message), log_time_ns, message.timestamp_ns())
    }

    /// Appends a recorded message as it was.
    pub fn write_recorded(&mut self, message: &RecordedMessage) -> Result<(), RecordingError> {
        if message.data.len() != size_of_topic(message.topic) {
            return Err(RecordingError::Contract(format!(
                "a {}-byte message on `{}`",
                message.data.len(),
                message.topic
            )));
        }
        self.write_bytes(
            message.topic,
            &message.data,
            message.log_time_ns,
            message.publish_time_ns,
        )
    }

    fn write_bytes(
        &mut self,
        topic: Topic,
        data: &[u8],
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), RecordingError> {
        self.sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[topic.suffix()],
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer.write_to_known_channel(&header, data)?;
        let last = *self.last_flush_ns.get_or_insert(log_time_ns);
        if log_time_ns.saturating_sub(last) >= FLUSH_INTERVAL_NS {
            self.writer.flush()?;
            self.last_flush_ns = Some(log_time_ns);
        }
        Ok(())
    }

    /// Writes the episode's outcome metadata (when there is any) and closes the file.
    pub fn finish(mut self, metadata: BTreeMap<String, String>) -> Result<(), RecordingError> {
        if !metadata.is_empty() {
            self.writer.write_metadata(&mcap::records::Metadata {
                name: EPISODE_METADATA.into(),
                metadata,
            })?;
        }
        self.writer.finish()?;
        let mut file = self.writer.into_inner();
        file.flush()?;
        file.get_mut().sync_now()?;
        Ok(())
    }
}

fn size_of_topic(topic: Topic) -> usize {
    match topic {
        Topic::JointState => size_of::<JointState>(),
        Topic::PerceptionPriors => size_of::<PerceptionPriors>(),
        Topic::TaskCommand => size_of::<TaskCommand>(),
        Topic::ActionIncrements | Topic::AppliedActions => size_of::<ActionIncrements>(),
        Topic::Diagnostics => size_of::<Diagnostics>(),
        Topic::ActionProposal => size_of::<ActionProposal>(),
    }
}

/// One recorded message.
#[derive(Debug, Clone)]
pub struct RecordedMessage {
    /// Its topic.
    pub topic: Topic,
    /// When it was recorded (ns).
    pub log_time_ns: u64,
    /// Its own timestamp (ns).
    pub publish_time_ns: u64,
    /// The raw `repr(C)` bytes.
    pub data: Vec<u8>,
}

impl RecordedMessage {
    /// The message as `T`, when the topic and size match.
    pub fn decode<T: WireMessage>(&self) -> Option<T> {
        if !T::carried_by(self.topic) || self.data.len() != size_of::<T>() {
            return None;
        }
        // SAFETY: the size matches and every bit pattern is a valid value of the contract's
        // plain-number types; read_unaligned copes with the Vec's alignment.
        Some(unsafe { std::ptr::read_unaligned(self.data.as_ptr().cast::<T>()) })
    }
}

/// What was read of a file that lost its end (its recorder was killed, the disk filled).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Truncation {
    /// Size of the file (bytes).
    pub file_bytes: u64,
    /// Messages salvaged (every complete chunk's).
    pub salvaged_messages: usize,
    /// Log time span of the salvaged messages (ns).
    pub salvaged_span_ns: u64,
}

impl fmt::Display for Truncation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "the recording was truncated ({} bytes, no end): salvaged {} messages over {:.1} s, up to its last complete chunk",
            self.file_bytes,
            self.salvaged_messages,
            self.salvaged_span_ns as f64 * 1e-9
        )
    }
}

/// The largest chunk a reader decompresses (bytes, uncompressed).
pub const MAX_CHUNK_BYTES: u64 = 256 << 20;

/// What [`Recording::from_bytes`] has read so far.
#[derive(Default)]
struct Reader {
    schemas: BTreeMap<u16, String>,
    channels: BTreeMap<u16, Topic>,
    messages: Vec<RecordedMessage>,
    metadata: BTreeMap<String, String>,
}

impl Reader {
    /// One record outside or inside a chunk: a channel must belong to the contract.
    fn take(&mut self, record: mcap::records::Record<'_>) -> Result<(), RecordingError> {
        use mcap::records::Record;
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(channel) => {
                let topic = Topic::from_suffix(&channel.topic)
                    .ok_or_else(|| RecordingError::Contract(format!("unknown topic `{}`", channel.topic)))?;
                if channel.message_encoding != MESSAGE_ENCODING {
                    return Err(RecordingError::Contract(format!(
                        "topic `{topic}` has encoding `{}`",
                        channel.message_encoding
                    )));
                }
                let schema = self.schemas.get(&channel.schema_id).map_or("", String::as_str);
                if schema != type_name_of(topic) {
                    return Err(RecordingError::Contract(format!(
                        "topic `{topic}` has schema `{schema}`, this build reads `{}`",
                        type_name_of(topic)
                    )));
                }
                self.channels.insert(channel.id, topic);
            }
            Record::Message { header, data } => {
                let topic = *self.channels.get(&header.channel_id).ok_or_else(|| {
                    RecordingError::Contract(format!("a message on undeclared channel {}", header.channel_id))
                })?;
                self.messages.push(RecordedMessage {
                    topic,
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    data: data.into_owned(),
                });
            }
            Record::Metadata(m) if m.name == EPISODE_METADATA => self.metadata.extend(m.metadata),
            _ => {}
        }
        Ok(())
    }
}

/// The records of one chunk, decompressed here with the declared size as a bound (the mcap
/// crate's chunk reader reserves whatever length a damaged record inside declares).
fn chunk_records(
    header: &mcap::records::ChunkHeader,
    data: &[u8],
    reader: &mut Reader,
) -> Result<(), RecordingError> {
    // The chunk is decompressed into a buffer of its declared size.
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        return Err(RecordingError::Mcap(format!(
            "a chunk declares {} bytes, more than {MAX_CHUNK_BYTES}",
            header.uncompressed_size
        )));
    }
    let size = header.uncompressed_size as usize;
    let owned;
    let plain: &[u8] = match header.compression.as_str() {
        "" => data,
        "zstd" => {
            owned = zstd::bulk::decompress(data, size)
                .map_err(|e| RecordingError::Mcap(format!("chunk: {e}")))?;
            &owned
        }
        other => {
            return Err(RecordingError::Mcap(format!(
                "chunk compression `{other}` is not supported"
            )))
        }
    };
    if plain.len() != size {
        return Err(RecordingError::Mcap(format!(
            "a chunk declares {size} bytes and holds {}",
            plain.len()
        )));
    }
    let mut rest = plain;
    while let Some((op, body)) = next_record(&mut rest)? {
        if let Some(record) = parse_needed(op, body)? {
            reader.take(record)?;
        }
    }
    Ok(())
}

/// The next `(opcode, body)` of a record sequence, advancing `rest`; `None` at its end. A
/// record whose declared length runs past the data is an error.
fn next_record<'a>(rest: &mut &'a [u8]) -> Result<Option<(u8, &'a [u8])>, RecordingError> {
    if rest.is_empty() {
        return Ok(None);
    }
    let (op, length) = match *rest {
        [op, l0, l1, l2, l3, l4, l5, l6, l7, ..] => {
            (*op, u64::from_le_bytes([*l0, *l1, *l2, *l3, *l4, *l5, *l6, *l7]))
        }
        _ => {
            return Err(RecordingError::Mcap(
                "the data ends inside a record header".into(),
            ))
        }
    };
    let body = rest[9..]
        .get(..usize::try_from(length).unwrap_or(usize::MAX).min(rest.len()))
        .filter(|b| b.len() as u64 == length)
        .ok_or_else(|| RecordingError::Mcap(format!("a record declares {length} bytes past the data")))?;
    *rest = &rest[9 + body.len()..];
    Ok(Some((op, body)))
}

/// Opcodes of the records a recording is read from (MCAP spec).
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_METADATA: u8 = 0x0C;

/// The record, when it is one a recording is read from; every other kind (indexes,
/// attachments, statistics, …) is skipped unparsed: the mcap crate's parsers of some of them
/// panic on damaged lengths.
fn parse_needed(op: u8, body: &[u8]) -> Result<Option<mcap::records::Record<'_>>, RecordingError> {
    match op {
        OP_SCHEMA | OP_CHANNEL | OP_MESSAGE | OP_CHUNK | OP_METADATA => {
            Ok(Some(mcap::parse_record(op, body)?))
        }
        _ => Ok(None),
    }
}

/// A whole recording in memory.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Messages in log order.
    pub messages: Vec<RecordedMessage>,
    /// The `episode` metadata (the records merged in file order).
    pub metadata: BTreeMap<String, String>,
    /// `Some` when the file had lost its end and was read up to its last complete record.
    pub truncated: Option<Truncation>,
}

impl Recording {
    /// Reads and checks `path`; a file without its end is salvaged (see [`Recording::truncated`]).
    pub fn open(path: &Path) -> Result<Self, RecordingError> {
        Self::from_bytes(&std::fs::read(path)?)
    }

    /// [`open`](Self::open) that prints the truncation, if any, on stderr (the command-line tools).
    pub fn open_reporting(path: &Path) -> Result<Self, RecordingError> {
        let recording = Self::open(path)?;
        if let Some(t) = recording.truncated {
            eprintln!("{}: {t}", path.display());
        }
        Ok(recording)
    }

    /// Reads and checks a recording's bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, RecordingError> {
        // A complete file ends in the magic; any error in it is an error. One without its end
        // is read up to its first incomplete record; a chunk counts whole or not at all.
        let complete = bytes.len() >= 2 * mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC);
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(RecordingError::Mcap("no MCAP magic at the start".into()));
        }
        let mut reader = Reader::default();
        let mut rest = &bytes[mcap::MAGIC.len()..];
        loop {
            let (op, body) = match next_record(&mut rest) {
                Ok(Some(record)) => record,
                Ok(None) => break,
                Err(_) if !complete => break,
                Err(e) => return Err(e),
            };
            if op == OP_FOOTER {
                break;
            }
            let record = match parse_needed(op, body) {
                Ok(Some(r)) => r,
                Ok(None) => continue,
                Err(_) if !complete => break,
                Err(e) => return Err(e),
            };
            let mcap::records::Record::Chunk { header, data } = record else {
                reader.take(record)?;
                continue;
            };
            let before = reader.messages.len();
            match chunk_records(&header, &data, &mut reader) {
                Ok(()) => {}
                Err(_) if !complete => {
                    reader.messages.truncate(before);
                    break;
                }
                Err(e) => return Err(e),
            }
        }
        let Reader {
            mut messages,
            metadata,
            ..
        } = reader;
        messages.sort_by_key(|m| m.log_time_ns);
        let truncated = (!complete).then(|| Truncation {
            file_bytes: bytes.len() as u64,
            salvaged_messages: messages.len(),
            salvaged_span_ns: match (messages.first(), messages.last()) {
                (Some(a), Some(b)) => b.log_time_ns - a.log_time_ns,
                _ => 0,
            },
        });
        Ok(Self {
            messages,
            metadata,
            truncated,
        })
    }

    /// Writes this recording to `path` as a complete file (summary and index included), the
    /// messages and metadata as they are: `dgv record --recover`.
    pub fn write_complete(&self, path: &Path) -> Result<(), RecordingError> {
        let mut recorder = Recorder::create(path, &self.metadata)?;
        for m in &self.messages {
            recorder.write_recorded(m)?;
        }
        recorder.finish(BTreeMap::new())
    }

    /// Messages of one topic decoded as `T`.
    pub fn decoded<T: WireMessage>(&self, topic: Topic) -> Vec<(u64, T)> {
        self.messages
            .iter()
            .filter(|m| m.topic == topic)
            .filter_map(|m| m.decode::<T>().map(|t| (m.log_time_ns, t)))
            .collect()
    }
}
