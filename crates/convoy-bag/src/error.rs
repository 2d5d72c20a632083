//! The one error type of the bag crate.

use std::path::PathBuf;

/// Everything that can go wrong reading or writing a bag.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file or directory could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// The bag directory does not exist.
    #[error("{path}: no such bag directory")]
    NoSuchBag {
        /// The path given.
        path: PathBuf,
    },
    /// The output directory exists already; a recording never overwrites one.
    #[error("{path}: the output directory exists already; choose another or remove it")]
    OutputExists {
        /// The path given.
        path: PathBuf,
    },
    /// The bag directory holds no `metadata.yaml`.
    #[error("{path}: no metadata.yaml (a recording that did not finish?); run `convoy bag reindex {dir}`", dir = .path.parent().map(|p| p.display().to_string()).unwrap_or_default())]
    NoMetadata {
        /// Where metadata.yaml was expected.
        path: PathBuf,
    },
    /// `metadata.yaml` is not rosbag2 metadata.
    #[error("{path}: not rosbag2 metadata: {reason}")]
    BadMetadata {
        /// The metadata file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The storage of the bag is not MCAP.
    #[error("{path}: storage identifier {found:?} is not supported (convoy reads and writes `mcap`)")]
    UnsupportedStorage {
        /// The metadata file.
        path: PathBuf,
        /// The storage identifier it names.
        found: String,
    },
    /// An MCAP file is damaged beyond what the reader accepts.
    #[error("{path}: not a readable MCAP file: {source}")]
    Mcap {
        /// The MCAP file.
        path: PathBuf,
        /// What the MCAP library said.
        #[source]
        source: mcap::McapError,
    },
    /// An MCAP file ends early (a recording that was killed); `reindex` recovers what it holds.
    #[error("{path}: truncated after {messages} messages ({reason}); run `convoy bag reindex` to recover them")]
    Truncated {
        /// The MCAP file.
        path: PathBuf,
        /// How many complete messages precede the damage.
        messages: u64,
        /// What the MCAP library said at the damage.
        reason: String,
    },
    /// A message type whose definition convoy does not carry.
    #[error("message type {type_name:?} is unknown to convoy (known: {known})")]
    UnknownType {
        /// The type asked for.
        type_name: String,
        /// The types convoy knows, comma separated.
        known: String,
    },
    /// A message definition in msgs/ that does not parse.
    #[error("definition of {type_name}: line {line:?} is not a field")]
    BadDefinition {
        /// The type whose definition is wrong.
        type_name: String,
        /// The offending line.
        line: String,
    },
    /// A message that does not decode as its topic's type.
    #[error("{bag}: a message on {topic} does not decode: {reason}")]
    BadMessage {
        /// The bag.
        bag: String,
        /// The topic.
        topic: String,
        /// What the decoder said.
        reason: String,
    },
    /// A topic written to before it was added.
    #[error("topic {topic:?} was not added to the bag")]
    UnknownTopic {
        /// The topic name.
        topic: String,
    },
    /// A writer option, or a storage configuration file, is wrong.
    #[error("{option}: {reason}")]
    BadOption {
        /// The option (and its file).
        option: String,
        /// What is wrong, with what is allowed.
        reason: String,
    },
    /// Writing an MCAP record failed.
    #[error("writing {path}: {source}")]
    Write {
        /// The MCAP file.
        path: PathBuf,
        /// What the MCAP library said.
        #[source]
        source: mcap::McapError,
    },
}

/// The bag crate's result.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Error {
        let path = path.into();
        move |source| Error::Io { path, source }
    }
}
