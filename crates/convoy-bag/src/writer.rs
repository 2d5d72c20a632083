//! Writing bags: one MCAP file over any `Write + Seek` ([`McapFileWriter`]), and a rosbag2
//! bag directory of such files with splitting and `metadata.yaml` ([`BagWriter`]).
//!
//! The MCAP layout follows rosbag2's storage plugin: profile `ros2`, one schema per type
//! (`ros2msg`, full definition text), channels with encoding `cdr` and the metadata
//! `offered_qos_profiles` and `topic_type_hash`, by default no chunk compression and no chunk
//! CRCs (a [`StorageConfig`] sets them), and a `rosbag2` metadata record holding the
//! serialized bag metadata.
//!
//! Crash safety: a chunk is closed and handed to the operating system whenever the log time
//! has moved on by `flush_interval_ns` since the last one ([`McapFileWriter::tick`] lets a
//! caller do the same on a timer), so a killed recorder loses at most that much.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crate::error::{Error, Result};
use crate::metadata::{BagMetadata, FileInformation, TopicInformation, TopicMetadata};
use crate::msgdef;
use crate::qos::QosProfile;
use crate::storage::StorageConfig;

/// The library string convoy writes into the MCAP header.
pub const LIBRARY: &str = concat!("convoy-bag ", env!("CARGO_PKG_VERSION"));

/// What a topic is, as the caller knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSpec {
    /// Topic name, e.g. `/robot1/odom`.
    pub name: String,
    /// Type, `pkg/msg/Type`; convoy must carry its definition.
    pub type_name: String,
    /// The QoS its publishers offer.
    pub offered_qos_profiles: Vec<QosProfile>,
}

impl TopicSpec {
    /// The topic as the bag will describe it (canonical type name, type hash, `cdr`).
    pub fn to_metadata(&self) -> Result<TopicMetadata> {
        let type_name = msgdef::canonical_type_name(&self.type_name);
        Ok(TopicMetadata {
            name: self.name.clone(),
            type_description_hash: msgdef::type_hash(&type_name)?,
            type_name,
            serialization_format: "cdr".to_owned(),
            offered_qos_profiles: self.offered_qos_profiles.clone(),
        })
    }
}

/// A topic's handle in a writer: the order in which it was added.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct TopicId(pub usize);

/// Options of a bag recording.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// Split to a new file once the current one holds this many bytes.
    pub max_bag_size_bytes: Option<u64>,
    /// Split to a new file once the current one spans this much log time, ns.
    pub max_bag_duration_ns: Option<u64>,
    /// Close the open chunk once the log time has moved on this far, ns (default 1 s).
    pub flush_interval_ns: u64,
    /// The ROS distribution recorded in the metadata.
    pub ros_distro: String,
    /// Key-value data recorded in the metadata.
    pub custom_data: BTreeMap<String, String>,
    /// Further MCAP metadata records (name, map), written at the start of every file.
    pub extra_metadata: Vec<(String, BTreeMap<String, String>)>,
    /// How the MCAP files are laid out: chunks, compression, CRCs.
    pub storage: StorageConfig,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            max_bag_size_bytes: None,
            max_bag_duration_ns: None,
            flush_interval_ns: 1_000_000_000,
            ros_distro: String::new(),
            custom_data: BTreeMap::new(),
            extra_metadata: Vec::new(),
            storage: StorageConfig::default(),
        }
    }
}

/// Counts the bytes that reach the underlying writer.
#[derive(Debug)]
struct Counting<W> {
    inner: W,
    pos: u64,
    end: Arc<AtomicU64>,
}

impl<W: Write + Seek> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.end.fetch_max(self.pos, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counting<W> {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(pos)?;
        Ok(self.pos)
    }
}

/// One MCAP file of a bag.
pub struct McapFileWriter<W: Write + Seek> {
    inner: Option<mcap::Writer<Counting<W>>>,
    label: PathBuf,
    written_bytes: Arc<AtomicU64>,
    schemas: BTreeMap<String, u16>,
    channels: Vec<u16>,
    counts: Vec<u64>,
    first_log_ns: Option<u64>,
    last_log_ns: u64,
    message_count: u64,
    pending_bytes: u64,
    last_flush_ns: Option<u64>,
    flush_interval_ns: u64,
}

impl<W: Write + Seek> std::fmt::Debug for McapFileWriter<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("McapFileWriter").field("file", &self.label).field("messages", &self.message_count).finish()
    }
}

impl<W: Write + Seek> McapFileWriter<W> {
    /// Starts an MCAP file on `w`; `label` names it in errors.
    pub fn new(w: W, label: impl Into<PathBuf>, options: &WriterOptions) -> Result<Self> {
        let label = label.into();
        let written_bytes = Arc::new(AtomicU64::new(0));
        let inner = options
            .storage
            .apply(mcap::WriteOptions::new().profile("ros2").library(LIBRARY))
            .create(Counting { inner: w, pos: 0, end: Arc::clone(&written_bytes) })
            .map_err(|source| Error::Write { path: label.clone(), source })?;
        let mut file = McapFileWriter {
            inner: Some(inner),
            label,
            written_bytes,
            schemas: BTreeMap::new(),
            channels: Vec::new(),
            counts: Vec::new(),
            first_log_ns: None,
            last_log_ns: 0,
            message_count: 0,
            pending_bytes: 0,
            last_flush_ns: None,
            flush_interval_ns: options.flush_interval_ns,
        };
        for (name, map) in &options.extra_metadata {
            file.write_metadata(name, map.clone())?;
        }
        // The header reaches the file at once, so even a recording killed in its first
        // second leaves a file that reindex recognises.
        file.writer()?.flush().map_err(file.mcap_err())?;
        Ok(file)
    }

    /// The MCAP writer; an error once the file is finished.
    fn writer(&mut self) -> Result<&mut mcap::Writer<Counting<W>>> {
        let label = &self.label;
        self.inner.as_mut().ok_or_else(|| Error::Write { path: label.clone(), source: mcap::McapError::UnexpectedEof })
    }

    fn mcap_err(&self) -> impl FnOnce(mcap::McapError) -> Error + '_ {
        |source| Error::Write { path: self.label.clone(), source }
    }

    /// Adds a topic: its schema (once per type) and its channel.
    pub fn add_topic(&mut self, topic: &TopicMetadata) -> Result<TopicId> {
        let schema_id = match self.schemas.get(&topic.type_name) {
            Some(id) => *id,
            None => {
                let text = msgdef::full_text(&topic.type_name)?;
                let id = self.writer()?.add_schema(&topic.type_name, "ros2msg", text.as_bytes());
                let id = id.map_err(self.mcap_err())?;
                self.schemas.insert(topic.type_name.clone(), id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_owned(), crate::qos::serialize_profiles(&topic.offered_qos_profiles));
        meta.insert("topic_type_hash".to_owned(), topic.type_description_hash.clone());
        let channel = self.writer()?.add_channel(schema_id, &topic.name, &topic.serialization_format, &meta);
        let channel = channel.map_err(self.mcap_err())?;
        self.channels.push(channel);
        self.counts.push(0);
        Ok(TopicId(self.channels.len() - 1))
    }

    /// Writes one message: `log_time_ns` is when it was received, `publish_time_ns` when the
    /// publisher sent it, `data` its CDR bytes with the encapsulation header.
    pub fn write(&mut self, topic: TopicId, log_time_ns: u64, publish_time_ns: u64, data: &[u8]) -> Result<()> {
        let channel_id =
            *self.channels.get(topic.0).ok_or_else(|| Error::UnknownTopic { topic: format!("#{}", topic.0) })?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: 0,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer()?.write_to_known_channel(&header, data).map_err(self.mcap_err())?;
        self.counts[topic.0] += 1;
        self.message_count += 1;
        self.pending_bytes += data.len() as u64 + 31;
        self.first_log_ns = Some(self.first_log_ns.map_or(log_time_ns, |f| f.min(log_time_ns)));
        self.last_log_ns = self.last_log_ns.max(log_time_ns);
        self.tick(log_time_ns)
    }

    /// Closes the open chunk if `now_ns` is `flush_interval_ns` past the last flush.
    pub fn tick(&mut self, now_ns: u64) -> Result<()> {
        match self.last_flush_ns {
            None => self.last_flush_ns = Some(now_ns),
            Some(last) if now_ns.saturating_sub(last) >= self.flush_interval_ns => self.flush(now_ns)?,
            Some(_) => {}
        }
        Ok(())
    }

    /// Closes the open chunk and flushes it to the underlying writer.
    pub fn flush(&mut self, now_ns: u64) -> Result<()> {
        self.writer()?.flush().map_err(self.mcap_err())?;
        self.pending_bytes = 0;
        self.last_flush_ns = Some(now_ns);
        Ok(())
    }

    /// Writes an MCAP metadata record.
    pub fn write_metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<()> {
        let record = mcap::records::Metadata { name: name.to_owned(), metadata };
        self.writer()?.write_metadata(&record).map_err(self.mcap_err())
    }

    /// Bytes written so far, counting the open chunk.
    pub fn size_bytes(&self) -> u64 {
        self.written_bytes.load(Ordering::Relaxed) + self.pending_bytes
    }

    /// Messages written so far, per topic id.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }

    /// What `metadata.yaml` says of this file.
    pub fn information(&self, path: &str) -> FileInformation {
        let start = self.first_log_ns.unwrap_or(0);
        FileInformation {
            path: path.to_owned(),
            starting_time_ns: start,
            duration_ns: self.last_log_ns.saturating_sub(start),
            message_count: self.message_count,
        }
    }

    /// Writes the `rosbag2` metadata record and the summary, and hands back the writer.
    pub fn finish(mut self, bag: &BagMetadata) -> Result<W> {
        let mut map = BTreeMap::new();
        map.insert("serialized_metadata".to_owned(), bag.to_serialized());
        map.insert("ROS_DISTRO".to_owned(), bag.ros_distro.clone());
        self.write_metadata("rosbag2", map)?;
        let path = self.label.clone();
        let mut inner =
            self.inner.take().ok_or(Error::Write { path: path.clone(), source: mcap::McapError::UnexpectedEof })?;
        inner.finish().map_err(|source| Error::Write { path, source })?;
        let mut counting = inner.into_inner();
        counting.flush().map_err(Error::io(&self.label))?;
        Ok(counting.inner)
    }
}

/// Puts the bag's metadata together from its topics and files.
pub fn assemble_metadata(
    topics: Vec<TopicInformation>,
    files: Vec<FileInformation>,
    ros_distro: &str,
    custom_data: BTreeMap<String, String>,
) -> BagMetadata {
    let with_data: Vec<&FileInformation> = files.iter().filter(|f| f.message_count > 0).collect();
    let start = with_data.iter().map(|f| f.starting_time_ns).min().unwrap_or(0);
    let end = with_data.iter().map(|f| f.starting_time_ns + f.duration_ns).max().unwrap_or(0);
    BagMetadata {
        duration_ns: end.saturating_sub(start),
        starting_time_ns: start,
        message_count: files.iter().map(|f| f.message_count).sum(),
        topics_with_message_count: topics,
        relative_file_paths: files.iter().map(|f| f.path.clone()).collect(),
        files,
        custom_data,
        ros_distro: ros_distro.to_owned(),
        ..BagMetadata::default()
    }
}

/// A rosbag2 bag directory being recorded: `metadata.yaml` and `NAME_0.mcap`, `NAME_1.mcap`, …
#[derive(Debug)]
pub struct BagWriter {
    dir: PathBuf,
    base: String,
    options: WriterOptions,
    topics: Vec<TopicMetadata>,
    counts: Vec<u64>,
    done_files: Vec<FileInformation>,
    current: Option<(String, McapFileWriter<BufWriter<File>>)>,
    /// Records of [`BagWriter::update_metadata`], written again at the start of every file.
    updated: BTreeMap<String, BTreeMap<String, String>>,
}

impl BagWriter {
    /// Creates the bag directory (which must not exist) and its first file.
    pub fn create(dir: impl AsRef<Path>, options: WriterOptions) -> Result<Self> {
        let dir = dir.as_ref().to_owned();
        if dir.exists() {
            return Err(Error::OutputExists { path: dir });
        }
        std::fs::create_dir_all(&dir).map_err(Error::io(&dir))?;
        let base = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| "bag".to_owned());
        let mut bag = BagWriter {
            dir,
            base,
            options,
            topics: Vec::new(),
            counts: Vec::new(),
            done_files: Vec::new(),
            current: None,
            updated: BTreeMap::new(),
        };
        bag.open_next()?;
        Ok(bag)
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn open_next(&mut self) -> Result<()> {
        let name = format!("{}_{}.mcap", self.base, self.done_files.len());
        let path = self.dir.join(&name);
        let file = File::create(&path).map_err(Error::io(&path))?;
        let mut writer = McapFileWriter::new(BufWriter::new(file), &path, &self.options)?;
        for t in &self.topics {
            writer.add_topic(t)?;
        }
        for (record, map) in &self.updated {
            writer.write_metadata(record, map.clone())?;
        }
        self.current = Some((name, writer));
        Ok(())
    }

    /// Writes the MCAP metadata record `name` into the open file now, and again at the start
    /// of every file the bag splits to, until it is updated once more: for what a recorder
    /// learns as it goes (which participants write each topic). Each file then says what was
    /// known while it was written, and the last such record of the last file says it all
    /// ([`crate::Bag::last_metadata_record`]); a recording killed mid-file keeps what its last
    /// complete chunk came after.
    pub fn update_metadata(&mut self, name: &str, map: BTreeMap<String, String>) -> Result<()> {
        if let Some((_, w)) = self.current.as_mut() {
            w.write_metadata(name, map.clone())?;
        }
        self.updated.insert(name.to_owned(), map);
        Ok(())
    }

    /// Writes the MCAP metadata record `name` into the open file only (what
    /// holds for this file alone: when its snapshot was taken).
    pub fn write_file_metadata(&mut self, name: &str, map: BTreeMap<String, String>) -> Result<()> {
        match self.current.as_mut() {
            Some((_, w)) => w.write_metadata(name, map),
            None => Ok(()),
        }
    }

    /// Adds a topic to the bag.
    pub fn add_topic(&mut self, spec: &TopicSpec) -> Result<TopicId> {
        if let Some(i) = self.topics.iter().position(|t| t.name == spec.name) {
            return Ok(TopicId(i));
        }
        let meta = spec.to_metadata()?;
        if let Some((_, w)) = self.current.as_mut() {
            w.add_topic(&meta)?;
        }
        self.topics.push(meta);
        self.counts.push(0);
        Ok(TopicId(self.topics.len() - 1))
    }

    /// The name of a topic added to the bag.
    pub fn topic_name(&self, topic: TopicId) -> Result<&str> {
        self.topics
            .get(topic.0)
            .map(|t| t.name.as_str())
            .ok_or_else(|| Error::UnknownTopic { topic: format!("#{}", topic.0) })
    }

    fn should_split(&self, log_time_ns: u64) -> bool {
        let Some((_, w)) = &self.current else { return false };
        let info = w.information("");
        if info.message_count == 0 {
            return false;
        }
        let by_size = self.options.max_bag_size_bytes.is_some_and(|max| w.size_bytes() >= max);
        let by_time = self
            .options
            .max_bag_duration_ns
            .is_some_and(|max| log_time_ns.saturating_sub(info.starting_time_ns) >= max);
        by_size || by_time
    }

    /// Writes one message (see [`McapFileWriter::write`]), splitting first if a limit is reached.
    pub fn write(&mut self, topic: TopicId, log_time_ns: u64, publish_time_ns: u64, data: &[u8]) -> Result<()> {
        if topic.0 >= self.topics.len() {
            return Err(Error::UnknownTopic { topic: format!("#{}", topic.0) });
        }
        if self.should_split(log_time_ns) {
            self.finish_current()?;
            self.open_next()?;
        }
        if let Some((_, w)) = self.current.as_mut() {
            w.write(topic, log_time_ns, publish_time_ns, data)?;
        }
        self.counts[topic.0] += 1;
        Ok(())
    }

    /// Finishes the open file and opens the next one now (rosbag2's
    /// `~/split_bagfile`), unless the open file holds no message yet: a split
    /// never leaves an empty file behind. True if it split.
    pub fn split(&mut self) -> Result<bool> {
        let has_messages = self.current.as_ref().is_some_and(|(_, w)| w.information("").message_count > 0);
        if has_messages {
            self.finish_current()?;
            self.open_next()?;
        }
        Ok(has_messages)
    }

    /// The files finished so far and the open one, as `metadata.yaml` lists them.
    pub fn files(&self) -> Vec<FileInformation> {
        self.metadata().files
    }

    /// Flushes the open chunk if it is older than the flush interval.
    pub fn tick(&mut self, now_ns: u64) -> Result<()> {
        match self.current.as_mut() {
            Some((_, w)) => w.tick(now_ns),
            None => Ok(()),
        }
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.counts.iter().sum()
    }

    fn metadata(&self) -> BagMetadata {
        let mut files = self.done_files.clone();
        if let Some((name, w)) = &self.current {
            files.push(w.information(name));
        }
        let topics = self
            .topics
            .iter()
            .zip(&self.counts)
            .map(|(t, &message_count)| TopicInformation { topic_metadata: t.clone(), message_count })
            .collect();
        assemble_metadata(topics, files, &self.options.ros_distro, self.options.custom_data.clone())
    }

    fn finish_current(&mut self) -> Result<()> {
        let bag = self.metadata();
        if let Some((name, w)) = self.current.take() {
            let info = w.information(&name);
            let path = self.dir.join(&name);
            let mut file = w.finish(&bag)?;
            file.flush().map_err(Error::io(&path))?;
            self.done_files.push(info);
        }
        Ok(())
    }

    /// Finishes the open file and writes `metadata.yaml`. An open file that
    /// holds nothing after a split (the bag ended just after it) is removed
    /// rather than listed.
    pub fn finish(mut self) -> Result<BagMetadata> {
        let empty_after_split = !self.done_files.is_empty()
            && self.current.as_ref().is_some_and(|(_, w)| w.information("").message_count == 0);
        if empty_after_split {
            if let Some((name, w)) = self.current.take() {
                drop(w);
                let path = self.dir.join(&name);
                std::fs::remove_file(&path).map_err(Error::io(&path))?;
            }
        }
        self.finish_current()?;
        let bag = self.metadata();
        write_metadata_yaml(&self.dir, &bag)?;
        Ok(bag)
    }
}

/// Writes `metadata.yaml` into a bag directory (through a temporary file, then a rename).
pub fn write_metadata_yaml(dir: &Path, bag: &BagMetadata) -> Result<()> {
    let tmp = dir.join(".metadata.yaml.tmp");
    std::fs::write(&tmp, bag.to_yaml()).map_err(Error::io(&tmp))?;
    let path = dir.join("metadata.yaml");
    std::fs::rename(&tmp, &path).map_err(Error::io(&path))
}
