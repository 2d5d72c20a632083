//! `convoy keystore`: make and check SROS2 keystores for a convoy (the
//! work is in `convoy-keystore`; this is its command line).

use anyhow::{Context, Result};
use clap::Subcommand;
use convoy_config::LaunchConfig;
use convoy_keystore::Plan;
use std::path::PathBuf;

/// `convoy keystore …`.
#[derive(Debug, Subcommand)]
pub enum KeystoreCommand {
    /// Make an SROS2 keystore for the convoy a launch file describes: a CA, the governance, and one enclave per node with least-privilege permissions.
    Create {
        /// The keystore directory to make.
        dir: PathBuf,
        /// The launch file whose robots the enclaves are for.
        #[arg(long)]
        config: PathBuf,
        /// The DDS domain the permissions allow [default: ROS_DOMAIN_ID, or 0].
        #[arg(long)]
        domain: Option<u16>,
        /// How long the CA and identities are valid, days.
        #[arg(long, default_value_t = 3650)]
        valid_days: u32,
        /// Whether whole RTPS messages are signed, on top of every topic's encrypted submessages
        /// (SROS2's default, sign; none saves CPU, see BENCHMARKS.md).
        #[arg(long, value_parser = ["sign", "none"], default_value = "sign")]
        rtps_protection: String,
        /// The topics `convoy play` may publish, comma-separated: names (/robot1/odom), the kinds
        /// odom, cmd_vel, cmd_vel_stamped for every robot, or tf, clock, diagnostics
        /// [default: every recorded topic but the robots' cmd_vel: the player's key drives nothing].
        #[arg(long, value_delimiter = ',', conflicts_with = "from_bag")]
        play_topics: Option<Vec<String>>,
        /// The topics of this bag are what `convoy play` may publish (instead of --play-topics).
        #[arg(long)]
        from_bag: Option<PathBuf>,
        /// The topics `convoy record` may subscribe to, as --play-topics [default: every topic of the convoy].
        #[arg(long, value_delimiter = ',')]
        record_topics: Option<Vec<String>>,
    },
    /// Validate a keystore: the CA, and every enclave's certificate, key and signed documents.
    Check {
        /// The keystore directory.
        dir: PathBuf,
    },
}

/// The followers beyond R₁ that read the convoy leader's odometry: those
/// under the leader–predecessor topology.
fn hear_convoy_leader(cfg: &LaunchConfig) -> Vec<usize> {
    (2..cfg.robots()).filter(|&i| cfg.followers[i - 1].law.topology.hears_leader()).collect()
}

/// Runs `command`.
pub fn run(command: &KeystoreCommand) -> Result<()> {
    match command {
        KeystoreCommand::Create {
            dir,
            config,
            domain,
            valid_days,
            rtps_protection,
            play_topics,
            from_bag,
            record_topics,
        } => {
            let cfg = LaunchConfig::load(config)?;
            let domain_id = match domain {
                Some(d) => *d,
                None => convoy_ros::RosEnv::from_env()?.domain_id,
            };
            anyhow::ensure!(
                domain_id <= convoy_ros::env::MAX_DOMAIN_ID,
                "--domain {domain_id}: allowed 0 to {}",
                convoy_ros::env::MAX_DOMAIN_ID
            );
            anyhow::ensure!(*valid_days >= 1, "--valid-days {valid_days}: allowed 1 or more");
            let robots = cfg.robots();
            let topics = |flag: &str, words: &Option<Vec<String>>| {
                words
                    .as_deref()
                    .map(|w| {
                        convoy_keystore::policy::expand_topics(robots, w).map_err(|e| anyhow::anyhow!("{flag} {e}"))
                    })
                    .transpose()
            };
            let play = match from_bag {
                Some(bag) => {
                    let bag = convoy_bag::Bag::open(bag)?;
                    let names = bag.metadata().topics_with_message_count.iter();
                    Some(names.map(|t| t.topic_metadata.name.clone()).collect())
                }
                None => topics("--play-topics", play_topics)?,
            };
            let bags = convoy_keystore::policy::BagAccess { play, record: topics("--record-topics", record_topics)? };
            let plan = Plan {
                robots,
                domain_id,
                valid_days: *valid_days,
                rtps_sign: rtps_protection == "sign",
                hear_convoy_leader: hear_convoy_leader(&cfg),
                bags,
            };
            let made =
                convoy_keystore::create(dir, &plan).with_context(|| format!("creating keystore {}", dir.display()))?;
            println!(
                "convoy keystore: {} enclaves for {} robots on domain {domain_id} in {} (valid {valid_days} days); \
                 use it with ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce ROS_SECURITY_KEYSTORE={}",
                made.len(),
                cfg.robots(),
                dir.display(),
                dir.display()
            );
            Ok(())
        }
        KeystoreCommand::Check { dir } => {
            let enclaves = convoy_keystore::check(dir)?;
            println!("convoy keystore: {} valid, {} enclaves: {}", dir.display(), enclaves.len(), enclaves.join(", "));
            Ok(())
        }
    }
}
