//! The MCAP writer's layout on the command line, shared by the commands that
//! write bags (`convoy record`, `convoy sim --bag`, `convoy launch
//! --record`), as `ros2 bag record` takes it.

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
    /// The flags that ask for this layout again (for a recorder started by
    /// `convoy launch --record`); none for the default.
    pub fn to_args(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.storage_preset_profile != "none" {
            out.extend(["--storage-preset-profile".to_string(), self.storage_preset_profile.clone()]);
        }
        if let Some(file) = &self.storage_config_file {
            out.extend(["--storage-config-file".to_string(), file.display().to_string()]);
        }
        out
    }

    /// The layout these options ask for.
    pub fn config(&self) -> Result<StorageConfig> {
        let preset = StorageConfig::preset(&self.storage_preset_profile)?;
        Ok(match &self.storage_config_file {
            Some(file) => StorageConfig::from_yaml_file(file, preset)?,
            None => preset,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_asked_for_is_asked_for_again() {
        assert!(StorageArgs { storage_preset_profile: "none".into(), storage_config_file: None }.to_args().is_empty());
        let asked = StorageArgs {
            storage_preset_profile: "zstd_fast".into(),
            storage_config_file: Some(PathBuf::from("mcap.yaml")),
        };
        assert_eq!(asked.to_args(), ["--storage-preset-profile", "zstd_fast", "--storage-config-file", "mcap.yaml"]);
    }
}
