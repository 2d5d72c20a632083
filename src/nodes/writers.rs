//! Who else writes a robot's `cmd_vel`: the plant warns, once per topic,
//! when discovery shows more than one writer on a robot's command topic,
//! naming each writer's node where the ROS graph (`ros_discovery_info`)
//! gives it. Without DDS Security any participant on the domain can command
//! a robot; this is how an operator hears of it.

use convoy_ros::names;
use ros2_client::builtin_topics::ros_discovery;
use ros2_client::dds::rustdds::no_key::DataReader;
use ros2_client::dds::rustdds::policy::{Durability, History, Reliability};
use ros2_client::dds::rustdds::{CDRDeserializerAdapter, QosPolicyBuilder, TopicKind};
use ros2_client::entities_info::ParticipantEntitiesInfo;
use ros2_client::{Context, Gid};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use tracing::warn;

/// A reader of `ros_discovery_info` that gets each participant's last word.
fn graph_reader(
    context: &Context,
) -> Result<DataReader<ParticipantEntitiesInfo, CDRDeserializerAdapter<ParticipantEntitiesInfo>>, String> {
    let dp = context.domain_participant();
    let qos = QosPolicyBuilder::new()
        .durability(Durability::TransientLocal)
        .reliability(Reliability::Reliable { max_blocking_time: ros2_client::dds::rustdds::Duration::ZERO })
        .history(History::KeepLast { depth: 64 })
        .build();
    let topic = dp
        .create_topic(ros_discovery::TOPIC_NAME.into(), ros_discovery::TYPE_NAME.into(), &qos, TopicKind::NoKey)
        .map_err(|e| format!("{e:?}"))?;
    let subscriber = dp.create_subscriber(&qos).map_err(|e| format!("{e:?}"))?;
    subscriber.create_datareader_no_key(&topic, Some(qos)).map_err(|e| format!("{e:?}"))
}

/// A participant's GUID prefix: the first 12 bytes of any of its entities' GUIDs.
type Prefix = [u8; 12];

fn prefix(gid: &Gid) -> Prefix {
    std::array::from_fn(|i| gid.as_bytes()[i])
}

/// The plant's watch over its robots' command topics.
pub struct SecondWriters {
    /// (robot, DDS topic name).
    topics: Vec<(usize, String)>,
    warned: BTreeSet<usize>,
    /// Checks a crowded topic has waited for its writers' names, by robot.
    waited: BTreeMap<usize, u32>,
    /// Node names by participant, from the graph.
    nodes: HashMap<Prefix, String>,
    /// The graph topic, read with history: every participant's last
    /// `ros_discovery_info` comes at match (ros2-client's own reader is
    /// volatile and misses what was said before it matched).
    graph: Option<DataReader<ParticipantEntitiesInfo, CDRDeserializerAdapter<ParticipantEntitiesInfo>>>,
}

impl std::fmt::Debug for SecondWriters {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SecondWriters")
            .field("topics", &self.topics)
            .field("warned", &self.warned)
            .finish_non_exhaustive()
    }
}

impl SecondWriters {
    /// Watches the command topics of `robots` on `context`'s participant.
    pub fn new(context: &Context, robots: &[usize]) -> Self {
        let graph = graph_reader(context)
            .inspect_err(|e| {
                warn!("cannot read the ROS graph ({e}); a second cmd_vel writer is named by its participant")
            })
            .ok();
        let topics = robots.iter().map(|&i| (i, names::dds_topic(&names::cmd_vel_topic(i)))).collect();
        Self { topics, warned: BTreeSet::new(), waited: BTreeMap::new(), nodes: HashMap::new(), graph }
    }

    /// Looks at discovery now; warns of each topic that has a second writer
    /// for the first time, once every writer's node is named or after
    /// [`NAME_WAIT_CHECKS`] checks (a writer is discovered before its
    /// node's graph information arrives).
    pub fn check(&mut self, context: &Context) {
        let writers: Vec<(String, Prefix)> = context
            .domain_participant()
            .discovered_writers()
            .iter()
            .map(|w| {
                (w.publication_topic_data.topic_name.clone(), prefix(&Gid::from(w.writer_proxy.remote_writer_guid)))
            })
            .collect();
        if let Some(reader) = &mut self.graph {
            while let Ok(Some(sample)) = reader.take_next_sample() {
                let info = sample.value();
                let names: Vec<String> = info.nodes().iter().map(|n| n.fully_qualified_name()).collect();
                if !names.is_empty() {
                    self.nodes.insert(prefix(&info.gid()), names.join(", "));
                }
            }
        }
        for (robot, who) in crowded(&self.topics, &writers, &self.nodes) {
            let waited = self.waited.entry(robot).or_insert(0);
            *waited += 1;
            let unnamed = who.iter().any(|w| w.starts_with(UNNAMED));
            if (!unnamed || *waited > NAME_WAIT_CHECKS) && self.warned.insert(robot) {
                warn!(
                    "{} has {} writers: {}; any of them can command robot {robot} (DDS Security, \
                     ROS_SECURITY_ENABLE=true with a keystore from convoy keystore create, admits only the follower)",
                    names::cmd_vel_topic(robot),
                    who.len(),
                    who.join("; ")
                );
            }
        }
    }
}

/// How many checks a crowded topic waits for its writers' node names.
pub const NAME_WAIT_CHECKS: u32 = 3;

const UNNAMED: &str = "an unnamed participant";

/// The robots whose topic has more than one writer, with the writers'
/// names: a node's name where the graph gives it (writers of one node
/// count once: a restarted node's old writer lingers until its lease ends),
/// else the participant's prefix.
fn crowded(
    topics: &[(usize, String)],
    writers: &[(String, Prefix)],
    nodes: &HashMap<Prefix, String>,
) -> Vec<(usize, Vec<String>)> {
    let mut out = Vec::new();
    for (robot, topic) in topics {
        let who: BTreeMap<String, ()> = writers
            .iter()
            .filter(|(t, _)| t == topic)
            .map(|(_, p)| {
                let name = nodes.get(p).cloned().unwrap_or_else(|| {
                    format!("{UNNAMED} {}", p.iter().map(|b| format!("{b:02x}")).collect::<String>())
                });
                (name, ())
            })
            .collect();
        if who.len() > 1 {
            out.push((*robot, who.into_keys().collect()));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_topic_with_two_nodes_writing_is_crowded_one_node_twice_is_not() {
        let topics = vec![(1, "rt/robot1/cmd_vel".to_string()), (2, "rt/robot2/cmd_vel".to_string())];
        let (a, b, c) = ([1u8; 12], [2u8; 12], [3u8; 12]);
        let nodes: HashMap<Prefix, String> =
            [(a, "/follower_1".to_string()), (b, "/follower_2".into()), (c, "/follower_2".into())].into();
        let writers = vec![
            ("rt/robot1/cmd_vel".to_string(), a),
            ("rt/robot2/cmd_vel".to_string(), b),
            ("rt/robot2/cmd_vel".to_string(), c),
            ("rt/robot1/cmd_vel".to_string(), [9u8; 12]),
        ];
        let got = crowded(&topics, &writers, &nodes);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].0, 1);
        assert_eq!(got[0].1[0], "/follower_1");
        assert!(got[0].1[1].starts_with("an unnamed participant 0909"), "{:?}", got[0].1);
    }
}
