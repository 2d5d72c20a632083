//! The MCAP writer's layout on the command line, shared by the commands that
//! write bags (`convoy record`, `convoy sim --bag`), as `ros2 bag record`
//! takes it.

use anyhow::Result;
use convoy_bag::StorageConfig;
use std::path::PathBuf;

/// `--storage-preset-profile` and `--storage-config-file`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct StorageArgs {
    /// rosbag2_storage_mcap's preset: none, fastwrite (no chunks, no index: fastest), zstd_fast
    /// (zstd chunks at its fastest), zstd_small (4 MiB zstd chunks at its slowest, with CRCs).
    #[arg(long, value_name = "PRESET", default_value = "none")]
    pub storage_preset_profile: String,
    /// A YAML file of MCAP writer options (noChunking, noChunkCRC, chunkSize, compression:
    /// None|Lz4|Zstd, compressionLevel: Fastest…Slowest, …), on top of the preset.
    #[arg(long, value_name = "FILE")]
    pub storage_config_file: Option<PathBuf>,
}

impl StorageArgs {
    /// The layout these options ask for.
    pub fn config(&self) -> Result<StorageConfig> {
        let preset = StorageConfig::preset(&self.storage_preset_profile)?;
        Ok(match &self.storage_config_file {
            Some(file) => StorageConfig::from_yaml_file(file, preset)?,
            None => preset,
        })
    }
}
