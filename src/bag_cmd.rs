//! `convoy bag info DIR` and `convoy bag reindex DIR`, as `ros2 bag info` and
//! `ros2 bag reindex` do.

use anyhow::Result;
use convoy_bag::Bag;
use std::path::PathBuf;

/// `convoy bag …`.
#[derive(Debug, clap::Subcommand)]
pub enum BagCommand {
    /// Print what the bag holds: files, size, duration, start, end, topics and counts.
    Info {
        /// The bag directory.
        bag: PathBuf,
    },
    /// Rebuild metadata.yaml (and the summary of any damaged file) from the MCAP files on disk.
    Reindex {
        /// The bag directory.
        bag: PathBuf,
    },
}

pub fn run(command: &BagCommand) -> Result<()> {
    match command {
        BagCommand::Info { bag } => {
            let bag = Bag::open(bag)?;
            print!("{}", convoy_bag::info::info_text(bag.metadata(), bag.size_bytes()));
        }
        BagCommand::Reindex { bag } => {
            let (metadata, files) = convoy_bag::reindex(bag)?;
            for f in &files {
                match &f.repaired {
                    Some(why) => {
                        println!("{}: {} messages recovered; rewritten with a summary ({why})", f.path, f.messages)
                    }
                    None => println!("{}: {} messages, intact", f.path, f.messages),
                }
            }
            println!(
                "wrote {}/metadata.yaml: {} messages on {} topics",
                bag.display(),
                metadata.message_count,
                metadata.topics_with_message_count.len()
            );
        }
    }
    Ok(())
}
