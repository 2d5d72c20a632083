//! Reading bags: a linear scan of each MCAP file that keeps every complete message before any
//! damage ([`scan_file`]), a bag directory opened through its `metadata.yaml` ([`Bag`]), and
//! [`reindex`], which rebuilds `metadata.yaml` and the summary of damaged files from what is on
//! disk, as `ros2 bag reindex` does.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::Record;

use crate::error::{Error, Result};
use crate::metadata::{BagMetadata, FileInformation, TopicInformation, TopicMetadata};
use crate::qos;
use crate::writer::{self, McapFileWriter, TopicId, WriterOptions};

/// One message read from a bag.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    /// The topic it was recorded on.
    pub topic: Arc<TopicMetadata>,
    /// Receive time, ns since the epoch.
    pub log_time_ns: u64,
    /// Publish (source) time, ns since the epoch.
    pub publish_time_ns: u64,
    /// CDR bytes with the encapsulation header.
    pub data: Vec<u8>,
}

/// Everything a scan found in one MCAP file.
#[derive(Debug, Default)]
pub struct FileContents {
    /// The channels, in file order.
    pub topics: Vec<Arc<TopicMetadata>>,
    /// Every complete message, in file order.
    pub messages: Vec<BagMessage>,
    /// MCAP metadata records by name.
    pub metadata_records: BTreeMap<String, BTreeMap<String, String>>,
    /// Where and why the scan stopped early, if it did.
    pub damage: Option<String>,
    /// Whether the file ends with a footer and magic (it was finished).
    pub finished: bool,
}

/// Reads every record of an MCAP file in order, keeping what precedes any damage.
pub fn scan_file(path: &Path) -> Result<FileContents> {
    let bytes = std::fs::read(path).map_err(Error::io(path))?;
    scan_bytes(&bytes, path)
}

/// [`scan_file`] on bytes in memory; `path` names them in errors.
pub fn scan_bytes(bytes: &[u8], path: &Path) -> Result<FileContents> {
    let mut messages = Vec::new();
    let mut out = visit(bytes, path, &mut |m| {
        messages.push(m.to_owned());
        Ok(())
    })?;
    out.messages = messages;
    Ok(out)
}

/// A message as a scan meets it, borrowing the file's bytes.
#[derive(Debug, Clone, Copy)]
pub struct MessageRef<'a> {
    /// The topic it was recorded on.
    pub topic: &'a Arc<TopicMetadata>,
    /// Receive time, ns since the epoch.
    pub log_time_ns: u64,
    /// Publish (source) time, ns since the epoch.
    pub publish_time_ns: u64,
    /// CDR bytes with the encapsulation header.
    pub data: &'a [u8],
}

impl MessageRef<'_> {
    /// An owned copy.
    pub fn to_owned(&self) -> BagMessage {
        BagMessage {
            topic: Arc::clone(self.topic),
            log_time_ns: self.log_time_ns,
            publish_time_ns: self.publish_time_ns,
            data: self.data.to_vec(),
        }
    }
}

/// Walks an MCAP file's records in order, handing each complete message to
/// `on_message` as it is met (so a file is never held twice), and returns what
/// else it found (`messages` left empty).
fn visit(bytes: &[u8], path: &Path, on_message: &mut dyn FnMut(MessageRef<'_>) -> Result<()>) -> Result<FileContents> {
    let options = enumset::enum_set!(mcap::read::Options::IgnoreEndMagic);
    let reader = mcap::read::ChunkFlattener::new_with_options(bytes, options)
        .map_err(|source| Error::Mcap { path: path.to_owned(), source })?;
    let mut out = FileContents::default();
    let mut schemas: BTreeMap<u16, String> = BTreeMap::new();
    let mut channels: BTreeMap<u16, Arc<TopicMetadata>> = BTreeMap::new();
    let mut seen_header = false;
    for record in reader {
        let record = match record {
            Ok(r) => r,
            Err(source) if !seen_header => return Err(Error::Mcap { path: path.to_owned(), source }),
            Err(e) => {
                out.damage = Some(e.to_string());
                break;
            }
        };
        match record {
            Record::Header(_) => seen_header = true,
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name.clone());
            }
            Record::Channel(c) => {
                let Some(type_name) = schemas.get(&c.schema_id) else {
                    out.damage = Some(format!("channel {} names unknown schema {}", c.topic, c.schema_id));
                    break;
                };
                let topic = Arc::new(TopicMetadata {
                    name: c.topic.clone(),
                    type_name: type_name.clone(),
                    serialization_format: c.message_encoding.clone(),
                    offered_qos_profiles: c
                        .metadata
                        .get("offered_qos_profiles")
                        .map(|s| qos::parse_profiles(s))
                        .unwrap_or_default(),
                    type_description_hash: c.metadata.get("topic_type_hash").cloned().unwrap_or_default(),
                });
                if !channels.contains_key(&c.id) {
                    out.topics.push(Arc::clone(&topic));
                }
                channels.insert(c.id, topic);
            }
            Record::Message { header, data } => {
                let Some(topic) = channels.get(&header.channel_id) else {
                    out.damage = Some(format!("message on unknown channel {}", header.channel_id));
                    break;
                };
                on_message(MessageRef {
                    topic,
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    data: &data,
                })?;
            }
            Record::Metadata(m) => {
                out.metadata_records.insert(m.name, m.metadata);
            }
            Record::Footer(_) => out.finished = true,
            _ => {}
        }
    }
    if out.finished && !bytes.ends_with(mcap::MAGIC) {
        out.finished = false;
        out.damage.get_or_insert_with(|| "no closing magic".to_owned());
    }
    Ok(out)
}

/// A bag directory opened for reading.
#[derive(Debug)]
pub struct Bag {
    dir: PathBuf,
    metadata: BagMetadata,
}

impl Bag {
    /// Opens a bag directory through its `metadata.yaml`.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref().to_owned();
        if !dir.is_dir() {
            return Err(Error::NoSuchBag { path: dir });
        }
        let path = dir.join("metadata.yaml");
        if !path.exists() {
            return Err(Error::NoMetadata { path });
        }
        let text = std::fs::read_to_string(&path).map_err(Error::io(&path))?;
        let metadata = BagMetadata::from_yaml(&text, &path)?;
        if metadata.storage_identifier != "mcap" {
            return Err(Error::UnsupportedStorage { path, found: metadata.storage_identifier });
        }
        for f in &metadata.relative_file_paths {
            let file = dir.join(f);
            if !file.is_file() {
                return Err(Error::Io {
                    path: file,
                    source: std::io::Error::new(std::io::ErrorKind::NotFound, "listed in metadata.yaml but missing"),
                });
            }
        }
        Ok(Bag { dir, metadata })
    }

    /// The bag's metadata.
    pub fn metadata(&self) -> &BagMetadata {
        &self.metadata
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The storage files, in order.
    pub fn files(&self) -> Vec<PathBuf> {
        self.metadata.relative_file_paths.iter().map(|f| self.dir.join(f)).collect()
    }

    /// Bytes on disk of all storage files.
    pub fn size_bytes(&self) -> u64 {
        self.files().iter().filter_map(|f| std::fs::metadata(f).ok()).map(|m| m.len()).sum()
    }

    /// Every message of every file, in log-time order (see [`Bag::for_each_message`],
    /// which does not hold them all).
    pub fn read_messages(&self, progress: impl FnMut(u64, u64)) -> Result<Vec<BagMessage>> {
        let mut out = Vec::new();
        self.for_each_message(progress, |m| {
            out.push(m.to_owned());
            Ok(())
        })?;
        out.sort_by_key(|m| m.log_time_ns);
        Ok(out)
    }

    /// Hands every message of every file to `f`, file by file in the order
    /// each was written (log time), holding one file in memory at a time; calls
    /// `progress` with the messages done and the bag's count. A damaged file is
    /// an error that says to reindex (after `f` has seen what precedes the damage).
    pub fn for_each_message(
        &self,
        mut progress: impl FnMut(u64, u64),
        mut f: impl FnMut(MessageRef<'_>) -> Result<()>,
    ) -> Result<()> {
        let total = self.metadata.message_count;
        let mut done = 0;
        for path in self.files() {
            let bytes = std::fs::read(&path).map_err(Error::io(&path))?;
            let mut in_file = 0;
            let contents = visit(&bytes, &path, &mut |m| {
                in_file += 1;
                done += 1;
                if done % 4096 == 0 {
                    progress(done, total);
                }
                f(m)
            })?;
            if let Some(reason) = contents.damage {
                return Err(Error::Truncated { path, messages: in_file, reason });
            }
        }
        progress(done, total);
        Ok(())
    }

    /// The bag's MCAP metadata record of the given name, from the first file that has it.
    pub fn metadata_record(&self, name: &str) -> Result<Option<BTreeMap<String, String>>> {
        for path in self.files() {
            // The records only: the messages are walked past, not copied.
            let bytes = std::fs::read(&path).map_err(Error::io(&path))?;
            let mut contents = visit(&bytes, &path, &mut |_| Ok(()))?;
            if let Some(found) = contents.metadata_records.remove(name) {
                return Ok(Some(found));
            }
        }
        Ok(None)
    }

    /// The bag's last MCAP metadata record of the given name: the last one of the last file
    /// that has it (a record that a recorder updated as it went,
    /// [`crate::BagWriter::update_metadata`]).
    pub fn last_metadata_record(&self, name: &str) -> Result<Option<BTreeMap<String, String>>> {
        for path in self.files().iter().rev() {
            let bytes = std::fs::read(path).map_err(Error::io(path))?;
            // A later record of one name replaces an earlier one as the file is visited.
            let mut contents = visit(&bytes, path, &mut |_| Ok(()))?;
            if let Some(found) = contents.metadata_records.remove(name) {
                return Ok(Some(found));
            }
        }
        Ok(None)
    }
}

/// What [`reindex`] did to one file.
#[derive(Debug, Clone, PartialEq)]
pub struct ReindexedFile {
    /// The file, relative to the bag directory.
    pub path: String,
    /// Messages recovered.
    pub messages: u64,
    /// The damage found, if the file was rewritten.
    pub repaired: Option<String>,
}

/// Rebuilds a bag's `metadata.yaml` from its MCAP files, and rewrites any damaged file (a
/// recording killed before it finished) with the messages it holds and a full summary.
pub fn reindex(dir: impl AsRef<Path>) -> Result<(BagMetadata, Vec<ReindexedFile>)> {
    let dir = dir.as_ref();
    if !dir.is_dir() {
        return Err(Error::NoSuchBag { path: dir.to_owned() });
    }
    let mut names: Vec<(u64, String)> = std::fs::read_dir(dir)
        .map_err(Error::io(dir))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".mcap"))
        .map(|n| (split_index(&n), n))
        .collect();
    names.sort();
    if names.is_empty() {
        return Err(Error::Io {
            path: dir.to_owned(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no .mcap files in the bag directory"),
        });
    }
    let mut topics: Vec<TopicMetadata> = Vec::new();
    let mut counts: Vec<u64> = Vec::new();
    let mut files = Vec::new();
    let mut report = Vec::new();
    let mut ros_distro = String::new();
    let mut custom_data = BTreeMap::new();
    let mut damaged = Vec::new();
    for (_, name) in names {
        let path = dir.join(&name);
        let contents = scan_file(&path)?;
        if let Some(serialized) = contents.metadata_records.get("rosbag2").and_then(|m| m.get("serialized_metadata")) {
            let wrapped = format!(
                "rosbag2_bagfile_information:\n{}",
                serialized.lines().map(|l| format!("  {l}\n")).collect::<String>()
            );
            if let Ok(m) = BagMetadata::from_yaml(&wrapped, &path) {
                ros_distro = m.ros_distro;
                custom_data = m.custom_data;
            }
        }
        for t in &contents.topics {
            if !topics.iter().any(|k| k.name == t.name) {
                topics.push((**t).clone());
                counts.push(0);
            }
        }
        for m in &contents.messages {
            if let Some(i) = topics.iter().position(|k| k.name == m.topic.name) {
                counts[i] += 1;
            }
        }
        let start = contents.messages.iter().map(|m| m.log_time_ns).min().unwrap_or(0);
        let end = contents.messages.iter().map(|m| m.log_time_ns).max().unwrap_or(0);
        files.push(FileInformation {
            path: name.clone(),
            starting_time_ns: start,
            duration_ns: end - start,
            message_count: contents.messages.len() as u64,
        });
        let repaired = if contents.finished && contents.damage.is_none() {
            None
        } else {
            Some(contents.damage.clone().unwrap_or_else(|| "no summary".to_owned()))
        };
        report.push(ReindexedFile { path: name, messages: contents.messages.len() as u64, repaired: repaired.clone() });
        if repaired.is_some() {
            damaged.push((path, contents));
        }
    }
    let topics = topics
        .into_iter()
        .zip(counts)
        .map(|(topic_metadata, message_count)| TopicInformation { topic_metadata, message_count })
        .collect();
    let bag = writer::assemble_metadata(topics, files, &ros_distro, custom_data);
    for (path, contents) in &damaged {
        rewrite(path, contents, &bag)?;
    }
    writer::write_metadata_yaml(dir, &bag)?;
    Ok((bag, report))
}

/// The N of `NAME_N.mcap`, for ordering split files.
fn split_index(name: &str) -> u64 {
    name.trim_end_matches(".mcap").rsplit('_').next().and_then(|n| n.parse().ok()).unwrap_or(u64::MAX)
}

/// Writes a damaged file anew from what a scan recovered (through a temporary file).
fn rewrite(path: &Path, contents: &FileContents, bag: &BagMetadata) -> Result<()> {
    let options = WriterOptions {
        extra_metadata: contents
            .metadata_records
            .iter()
            .filter(|(name, _)| name.as_str() != "rosbag2")
            .map(|(n, m)| (n.clone(), m.clone()))
            .collect(),
        ..WriterOptions::default()
    };
    let mut file = McapFileWriter::new(Cursor::new(Vec::new()), path, &options)?;
    let mut ids = BTreeMap::new();
    for t in &contents.topics {
        ids.insert(t.name.clone(), file.add_topic(t)?);
    }
    for m in &contents.messages {
        let id: TopicId = *ids.get(&m.topic.name).ok_or_else(|| Error::UnknownTopic { topic: m.topic.name.clone() })?;
        file.write(id, m.log_time_ns, m.publish_time_ns, &m.data)?;
    }
    let bytes = file.finish(bag)?.into_inner();
    let tmp = path.with_extension("mcap.reindex");
    std::fs::write(&tmp, bytes).map_err(Error::io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(Error::io(path))
}
