//! `convoy bag info DIR`, `convoy bag reindex DIR` and `convoy bag convert`,
//! as `ros2 bag info`, `ros2 bag reindex` and `ros2 bag convert` do; `convoy
//! bag snapshot|pause|…` call the recorder's and the player's services
//! ([`crate::bag_control`]).

use crate::bag_topics::{CONFIG_RECORD, WRITERS_RECORD};
use crate::storage_args::StorageArgs;
use crate::topic_filter::FilterFlags;
use anyhow::{Context as _, Result};
use convoy_bag::{Bag, BagMessage, BagWriter, TopicId, TopicSpec, WriterOptions};
use std::collections::BTreeMap;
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
    /// Merge bags into one, keeping the topics and the stretch of time asked for, in the
    /// storage layout asked for (recompressing them).
    Convert(Box<ConvertArgs>),
    /// The recorder's and the player's services.
    #[command(flatten)]
    Control(crate::bag_control::ControlCommand),
}

/// `convoy bag convert`.
#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    /// A bag to read (repeatable: their messages are merged in log-time order).
    #[arg(short = 'i', long = "input", required = true, value_name = "BAG")]
    pub inputs: Vec<PathBuf>,
    /// The bag directory to write (must not exist).
    #[arg(short = 'o', long, value_name = "DIR")]
    pub output: PathBuf,
    /// Keep only these topics [default: every topic, unless --regex or --topic-types choose].
    #[arg(long, num_args = 1.., value_name = "TOPIC")]
    pub topics: Vec<String>,
    /// Choose topics by name or type, or leave some out (as `convoy record`'s).
    #[command(flatten)]
    pub filter: FilterFlags,
    /// Keep messages from this far after the earliest message of the inputs, seconds.
    #[arg(long, default_value_t = 0.0, value_name = "SECS")]
    pub start_offset: f64,
    /// Keep this much time from the start offset, seconds [default: to the end].
    #[arg(long, value_name = "SECS")]
    pub duration: Option<f64>,
    /// The output's MCAP layout: chunks, compression, CRCs.
    #[command(flatten)]
    pub storage: StorageArgs,
}

/// Checks that each topic has one type across the input bags.
fn check_types(bags: &[Bag]) -> Result<()> {
    let mut types: BTreeMap<&str, (&str, &Bag)> = BTreeMap::new();
    for bag in bags {
        for t in &bag.metadata().topics_with_message_count {
            let m = &t.topic_metadata;
            match types.get(m.name.as_str()) {
                Some((ty, other)) if *ty != m.type_name => anyhow::bail!(
                    "{}: topic {} has type {}, but {} in {}",
                    bag.dir().display(),
                    m.name,
                    m.type_name,
                    ty,
                    other.dir().display()
                ),
                _ => {
                    types.insert(&m.name, (&m.type_name, bag));
                }
            }
        }
    }
    Ok(())
}

/// Each kept topic's writers (`ids` holds the kept topics), from every
/// input, in order and once.
fn merged_writers(bags: &[Bag], ids: &BTreeMap<String, TopicId>) -> Result<BTreeMap<String, String>> {
    let mut writers: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for bag in bags {
        for (topic, list) in bag.last_metadata_record(WRITERS_RECORD)?.unwrap_or_default() {
            if ids.contains_key(&topic) {
                let kept = writers.entry(topic).or_default();
                for w in list.split(',').filter(|w| !w.is_empty()) {
                    if !kept.iter().any(|k| k == w) {
                        kept.push(w.to_owned());
                    }
                }
            }
        }
    }
    Ok(writers.into_iter().map(|(t, w)| (t, w.join(","))).collect())
}

/// The output's options: the first input's distribution, the storage asked
/// for, and the launch file of the first input that has one (for convoy analyze).
fn output_options(bags: &[Bag], args: &ConvertArgs) -> Result<WriterOptions> {
    let mut options = WriterOptions {
        ros_distro: bags[0].metadata().ros_distro.clone(),
        storage: args.storage.config()?,
        ..WriterOptions::default()
    };
    for bag in bags {
        if let Some(config) = bag.metadata_record(CONFIG_RECORD)? {
            options.extra_metadata.push((CONFIG_RECORD.to_owned(), config));
            break;
        }
    }
    Ok(options)
}

/// Merges, filters and rewrites `args.inputs` into `args.output`.
fn convert(args: &ConvertArgs) -> Result<()> {
    crate::topic_filter::check_cut(args.start_offset, "--duration", args.duration)?;
    // Every topic, unless the topics are named or chosen by regex or type.
    let all = args.topics.is_empty() && !args.filter.choose();
    let filter = args.filter.filter(all, &args.topics)?;
    let bags = args.inputs.iter().map(Bag::open).collect::<convoy_bag::Result<Vec<_>>>()?;
    check_types(&bags)?;
    let mut messages: Vec<BagMessage> = Vec::new();
    for bag in &bags {
        messages.extend(bag.read_messages(|_, _| {})?);
    }
    // Stable: messages of one instant keep the inputs' order.
    messages.sort_by_key(|m| m.log_time_ns);
    let start_ns = messages.first().map_or(0, |m| m.log_time_ns).saturating_add((args.start_offset * 1e9) as u64);
    let end_ns = args.duration.map_or(u64::MAX, |d| start_ns.saturating_add((d * 1e9) as u64));
    messages.retain(|m| (start_ns..end_ns).contains(&m.log_time_ns) && filter.takes(&m.topic.name, &m.topic.type_name));

    let mut out = BagWriter::create(&args.output, output_options(&bags, args)?)?;
    let mut ids = BTreeMap::new();
    for m in &messages {
        if !ids.contains_key(&m.topic.name) {
            let spec = TopicSpec {
                name: m.topic.name.clone(),
                type_name: m.topic.type_name.clone(),
                offered_qos_profiles: m.topic.offered_qos_profiles.clone(),
            };
            ids.insert(m.topic.name.clone(), out.add_topic(&spec)?);
        }
    }
    let writers = merged_writers(&bags, &ids)?;
    if !writers.is_empty() {
        out.update_metadata(WRITERS_RECORD, writers)?;
    }
    for m in &messages {
        out.write(ids[&m.topic.name], m.log_time_ns, m.publish_time_ns, &m.data)?;
    }
    let metadata = out.finish().with_context(|| format!("finishing {}", args.output.display()))?;
    println!(
        "wrote {}: {} messages on {} topics from {} bags",
        args.output.display(),
        metadata.message_count,
        metadata.topics_with_message_count.len(),
        bags.len()
    );
    Ok(())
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
        BagCommand::Convert(args) => convert(args)?,
        // A ROS node, run by main as one.
        BagCommand::Control(_) => anyhow::bail!("the bag's services are called from a node of their own"),
    }
    Ok(())
}
