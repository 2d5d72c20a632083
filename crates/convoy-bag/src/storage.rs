//! How the MCAP writer lays out a bag's files: chunking, chunk compression
//! and CRCs, as rosbag2_storage_mcap's storage preset profiles name them
//! (`--storage-preset-profile`) or a storage configuration file sets them
//! (`--storage-config-file`, the fields of `mcap::McapWriterOptions`).

use crate::error::{Error, Result};
use std::path::Path;

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// None.
    #[default]
    None,
    /// LZ4 frames.
    Lz4,
    /// Zstandard.
    Zstd,
}

/// How hard to compress, as mcap's C++ writer names the levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CompressionLevel {
    /// The least effort.
    Fastest,
    /// Less than the default.
    Fast,
    /// The compressor's default.
    #[default]
    Default,
    /// More than the default.
    Slow,
    /// The most effort (and the smallest chunks).
    Slowest,
}

impl CompressionLevel {
    /// The level handed to the compressor. The mcap crate takes no negative
    /// zstd level, so Fastest and Fast are zstd's 1 and 2 (the C++ writer
    /// goes below 1); Default is the compressor's own; Slowest is zstd's 19
    /// and LZ4's highest (12).
    fn value(self, compression: Compression) -> u32 {
        match (compression, self) {
            (_, CompressionLevel::Default) => 0,
            (Compression::Lz4, CompressionLevel::Fastest | CompressionLevel::Fast) => 1,
            (Compression::Lz4, CompressionLevel::Slow) => 9,
            (Compression::Lz4, CompressionLevel::Slowest) => 12,
            (_, CompressionLevel::Fastest) => 1,
            (_, CompressionLevel::Fast) => 2,
            (_, CompressionLevel::Slow) => 9,
            (_, CompressionLevel::Slowest) => 19,
        }
    }
}

/// The writer's layout: the fields of a storage configuration file that
/// convoy's writer honours, with rosbag2's names and convoy's defaults (no
/// compression, no chunk CRCs, a CRC of the data and of the summary
/// sections, 1 MiB chunks, every index and the summary).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StorageConfig {
    /// Write messages straight into the data section, not in chunks.
    pub no_chunking: bool,
    /// No CRC of each chunk.
    pub no_chunk_crc: bool,
    /// No CRC of the summary section.
    pub no_summary_crc: bool,
    /// A CRC of the whole data section.
    pub enable_data_crc: bool,
    /// No message index records.
    pub no_message_index: bool,
    /// No summary section (and so no statistics or indexes at the end).
    pub no_summary: bool,
    /// A chunk is closed once its uncompressed content reaches this, bytes.
    pub chunk_size: u64,
    /// Chunk compression.
    pub compression: Compression,
    /// Its level.
    pub compression_level: CompressionLevel,
}

impl Default for StorageConfig {
    fn default() -> Self {
        Self {
            no_chunking: false,
            no_chunk_crc: true,
            no_summary_crc: false,
            enable_data_crc: true,
            no_message_index: false,
            no_summary: false,
            chunk_size: 1024 * 1024,
            compression: Compression::None,
            compression_level: CompressionLevel::Default,
        }
    }
}

/// The fields a storage configuration file may set.
pub const FIELDS: [&str; 9] = [
    "noChunking",
    "noChunkCRC",
    "noSummaryCRC",
    "enableDataCRC",
    "noMessageIndex",
    "noSummary",
    "chunkSize",
    "compression",
    "compressionLevel",
];

/// The presets of `--storage-preset-profile`.
pub const PRESETS: [&str; 4] = ["none", "fastwrite", "zstd_fast", "zstd_small"];

impl StorageConfig {
    /// rosbag2_storage_mcap's preset profile `name`, on convoy's defaults:
    /// `fastwrite` writes no chunks (so no index of messages) and no summary
    /// CRC; `zstd_fast` compresses chunks with zstd at its fastest, without
    /// CRCs; `zstd_small` writes 4 MiB chunks compressed with zstd at its
    /// slowest, with chunk CRCs; `none` is the default.
    pub fn preset(name: &str) -> Result<Self> {
        let base = Self::default();
        Ok(match name {
            "none" => base,
            "fastwrite" => Self { no_chunking: true, no_summary_crc: true, ..base },
            "zstd_fast" => Self {
                compression: Compression::Zstd,
                compression_level: CompressionLevel::Fastest,
                no_chunk_crc: true,
                ..base
            },
            "zstd_small" => Self {
                compression: Compression::Zstd,
                compression_level: CompressionLevel::Slowest,
                chunk_size: 4 * 1024 * 1024,
                no_chunk_crc: false,
                ..base
            },
            other => {
                return Err(Error::BadOption {
                    option: "--storage-preset-profile".into(),
                    reason: format!("`{other}`: allowed {}", PRESETS.join(", ")),
                })
            }
        })
    }

    /// A storage configuration file: YAML with the fields above (camelCase,
    /// as rosbag2 reads them), each optional, on top of `base` (a preset, or
    /// the default). An unknown field or a bad value names the file, the
    /// field and what it allows.
    pub fn from_yaml_file(path: &Path, base: Self) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io { path: path.to_path_buf(), source })?;
        let doc: serde_yaml::Value = serde_yaml::from_str(&text).map_err(|e| bad(path, e.to_string()))?;
        let fields = match doc {
            serde_yaml::Value::Null => return Ok(base),
            serde_yaml::Value::Mapping(m) => m,
            _ => return Err(bad(path, "not a mapping of the writer's fields".into())),
        };
        let mut c = base;
        for (key, value) in fields {
            let key = key.as_str().map(str::to_string).unwrap_or_else(|| format!("{key:?}"));
            let shown = serde_yaml::to_string(&value).unwrap_or_default().trim().to_string();
            let wrong = |allowed: &str| bad(path, format!("{key}: `{shown}`, allowed {allowed}"));
            let flag = || value.as_bool().ok_or_else(|| wrong("true or false"));
            let word = |allowed: &[&str]| {
                value.as_str().filter(|w| allowed.contains(w)).ok_or_else(|| wrong(&allowed.join(", ")))
            };
            match key.as_str() {
                "noChunking" => c.no_chunking = flag()?,
                "noChunkCRC" => c.no_chunk_crc = flag()?,
                "noSummaryCRC" => c.no_summary_crc = flag()?,
                "enableDataCRC" => c.enable_data_crc = flag()?,
                "noMessageIndex" => c.no_message_index = flag()?,
                "noSummary" => c.no_summary = flag()?,
                "chunkSize" => {
                    c.chunk_size = value
                        .as_u64()
                        .filter(|n| (1..=1 << 32).contains(n))
                        .ok_or_else(|| wrong("1 to 4294967296 bytes"))?
                }
                "compression" => {
                    c.compression = match word(&["None", "Lz4", "Zstd"])? {
                        "Lz4" => Compression::Lz4,
                        "Zstd" => Compression::Zstd,
                        _ => Compression::None,
                    }
                }
                "compressionLevel" => {
                    c.compression_level = match word(&["Fastest", "Fast", "Default", "Slow", "Slowest"])? {
                        "Fastest" => CompressionLevel::Fastest,
                        "Fast" => CompressionLevel::Fast,
                        "Slow" => CompressionLevel::Slow,
                        "Slowest" => CompressionLevel::Slowest,
                        _ => CompressionLevel::Default,
                    }
                }
                _ => return Err(bad(path, format!("unknown field `{key}`: allowed {}", FIELDS.join(", ")))),
            }
        }
        Ok(c)
    }

    /// The mcap writer's options for this layout.
    pub fn apply(&self, options: mcap::WriteOptions) -> mcap::WriteOptions {
        let compression = match self.compression {
            Compression::None => None,
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::Zstd => Some(mcap::Compression::Zstd),
        };
        options
            .use_chunks(!self.no_chunking)
            .chunk_size(Some(self.chunk_size))
            .compression(compression)
            .compression_level(self.compression_level.value(self.compression))
            // In the recorder's thread: a host that runs the convoy has no core to spare.
            .compression_threads(0)
            .calculate_chunk_crcs(!self.no_chunk_crc)
            .calculate_summary_section_crc(!self.no_summary_crc)
            .calculate_data_section_crc(self.enable_data_crc)
            .emit_message_indexes(!self.no_message_index)
            .emit_summary_records(!self.no_summary)
            .emit_summary_offsets(!self.no_summary)
    }
}

fn bad(path: &Path, reason: String) -> Error {
    Error::BadOption { option: format!("--storage-config-file {}", path.display()), reason }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_rosbag2s_on_convoys_defaults_and_files_override_them() {
        assert_eq!(StorageConfig::preset("none").expect("preset"), StorageConfig::default());
        let fast = StorageConfig::preset("fastwrite").expect("preset");
        assert!(fast.no_chunking && fast.no_summary_crc && fast.compression == Compression::None);
        let small = StorageConfig::preset("zstd_small").expect("preset");
        assert_eq!((small.compression, small.chunk_size, small.no_chunk_crc), (Compression::Zstd, 4 << 20, false));
        let e = StorageConfig::preset("zstd").expect_err("unknown").to_string();
        assert!(e.contains("--storage-preset-profile") && e.contains("none, fastwrite, zstd_fast, zstd_small"), "{e}");

        let dir = tempfile::tempdir().expect("tmp");
        let file = dir.path().join("writer.yaml");
        std::fs::write(&file, "compression: Lz4\ncompressionLevel: Fast\nchunkSize: 65536\n").expect("w");
        let c = StorageConfig::from_yaml_file(&file, small.clone()).expect("valid");
        // What the file names changes; the preset's CRCs stay.
        assert_eq!(
            (c.compression, c.compression_level, c.chunk_size),
            (Compression::Lz4, CompressionLevel::Fast, 65536)
        );
        assert!(!c.no_chunk_crc);
        std::fs::write(&file, "").expect("w");
        assert_eq!(StorageConfig::from_yaml_file(&file, small.clone()).expect("empty"), small);
        for (text, says) in [
            ("compresion: Zstd\n", "unknown field `compresion`: allowed noChunking"),
            ("compression: Brotli\n", "compression: `Brotli`, allowed None, Lz4, Zstd"),
            ("chunkSize: 0\n", "chunkSize: `0`, allowed 1 to 4294967296 bytes"),
            ("noChunking: maybe\n", "noChunking: `maybe`, allowed true or false"),
            ("- a list\n", "not a mapping"),
        ] {
            std::fs::write(&file, text).expect("w");
            let e = StorageConfig::from_yaml_file(&file, StorageConfig::default()).expect_err(text).to_string();
            assert!(
                e.contains("--storage-config-file") && e.contains("writer.yaml") && e.contains(says),
                "{text}: {e}"
            );
        }
        let e = StorageConfig::from_yaml_file(&dir.path().join("absent.yaml"), small).expect_err("absent").to_string();
        assert!(e.contains("absent.yaml"), "{e}");
    }
}
