//! The ROS environment: which domain, and which networks DDS may use.
//!
//! | variable | meaning |
//! | --- | --- |
//! | `ROS_DOMAIN_ID` | DDS domain, 0 to 232; default 0 |
//! | `ROS_AUTOMATIC_DISCOVERY_RANGE` | `LOCALHOST` (loopback only), `SUBNET` (default), `OFF`, `SYSTEM_DEFAULT` |
//! | `ROS_LOCALHOST_ONLY` | the older switch: `1` means `LOCALHOST` |
//! | `CONVOY_NETWORK_INTERFACE` | with `SUBNET`: the one network interface to use (`eth0`), on a host with several |
//! | `CONVOY_NETWORK_ADDRESS` | with `SUBNET`: the one local IP address to use, instead of an interface |
//! | `ROS_SECURITY_ENABLE`, `_STRATEGY`, `_KEYSTORE`, `_ENCLAVE_OVERRIDE` | DDS Security; see [`crate::security`] |
//!
//! `OFF` means no automatic discovery. RustDDS cannot turn discovery off or
//! take static peers (`ROS_STATIC_PEERS`), so convoy keeps such a node on
//! this host's loopback, the nearest it can honour: it reaches no other
//! machine. `ROS_STATIC_PEERS` is refused rather than ignored.
//!
//! ros2-client's `Context::new()` always joins domain 0, so the context is
//! built from a RustDDS participant made here.

use crate::security::{Secured, SecurityEnv};
use crate::{Result, RosError};
use ros2_client::Context;
use rustdds::DomainParticipantBuilder;
use rustdds::DomainParticipantSecurityConfigFiles;
use std::net::{IpAddr, Ipv4Addr};

/// How far discovery reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// This host only: DDS is confined to the loopback interface.
    Localhost,
    /// The local networks (optionally one chosen address).
    Subnet,
    /// No automatic discovery: confined to loopback (see the module notes).
    Off,
    /// Whatever the middleware does by default (all interfaces).
    SystemDefault,
}

/// The environment a node runs in.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RosEnv {
    /// The DDS domain.
    pub domain_id: u16,
    /// How far discovery reaches.
    pub range: DiscoveryRange,
    /// The one address to use, if given.
    pub address: Option<IpAddr>,
    /// The `ROS_SECURITY_*` variables.
    pub security: SecurityEnv,
}

/// On loopback, how many participant ids a RustDDS participant announces
/// itself to. Linux's `lo` carries no multicast, so RustDDS 0.15 (its
/// `SPDP_LOCALHOST_PEER_COUNT`) sends its participant announcements by
/// unicast to the well-known discovery ports of participant ids 0 to 11 only,
/// and each participant takes the lowest id whose port is free. Two
/// participants on one host therefore find each other only if one of them
/// holds one of these ids.
pub const LOOPBACK_ANNOUNCED_IDS: u16 = 12;

/// How many participant ids RustDDS 0.15 numbers per domain on one host:
/// 0 to 119, the ids whose well-known discovery ports RTPS's default port
/// plan gives (2.5, 9.6.2.3). It takes the lowest whose port is free, and a
/// participant built when all of them are taken fails: one host holds at most
/// this many participants of one domain, convoy's and everyone else's.
pub const PARTICIPANT_IDS: u16 = 120;

/// Whether every participant id of `domain_id` is taken on this host: none
/// of their well-known discovery ports can be bound.
fn every_participant_id_taken(domain_id: u16) -> bool {
    (0..PARTICIPANT_IDS)
        .all(|id| std::net::UdpSocket::bind((Ipv4Addr::UNSPECIFIED, spdp_unicast_port(domain_id, id))).is_err())
}

/// Which participant id a node's DDS participant takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdPlacement {
    /// The lowest free one (what DDS does): for a node every other node must
    /// reach, such as a plant, a recorder or a monitor.
    Lowest,
    /// On loopback, the lowest free one from [`LOOPBACK_ANNOUNCED_IDS`] up,
    /// for a node that talks only to nodes holding announced ids (a follower
    /// talks to its plant, which holds one). It announces itself to every
    /// announced id, so the plant finds it and answers; it never meets the
    /// other unannounced nodes, which it has nothing to say to. So its
    /// discovery traffic grows with the number of such hubs rather than with
    /// the convoy, and the announced ids stay free for a plant that restarts
    /// late and for a user's tools. When no id above them is free, it takes
    /// the lowest free one. Off loopback (where discovery uses multicast),
    /// and under DDS Security (see [`RosEnv::context_placed`]), it is
    /// [`Lowest`].
    ///
    /// [`Lowest`]: IdPlacement::Lowest
    AfterAnnounced,
}

/// The well-known discovery (SPDP) unicast port of `participant_id` in
/// `domain_id`: 7400 + 250·domain + 10 + 2·participant (RTPS 2.5, 9.6.2.3).
pub fn spdp_unicast_port(domain_id: u16, participant_id: u16) -> u16 {
    7400 + 250 * domain_id + 10 + 2 * participant_id
}

/// Binds the free well-known discovery ports of the announced ids, as a
/// participant would, so that a participant built while they are held takes
/// an id above them. A port another participant holds is skipped.
fn hold_free_announced_ports(domain_id: u16) -> Vec<std::net::UdpSocket> {
    (0..LOOPBACK_ANNOUNCED_IDS)
        .filter_map(|id| std::net::UdpSocket::bind((Ipv4Addr::UNSPECIFIED, spdp_unicast_port(domain_id, id))).ok())
        .collect()
}

/// An advisory lock (`flock`) on `/tmp/convoy-dds-ids-<domain>.lock`, held
/// by one of convoy's processes on this host while its participant picks an
/// id on loopback, so that a node which must take a low id never picks while
/// a follower holds those ports. Best effort: when the file cannot be opened,
/// or the lock is not free within [`IdChoiceLock::WAIT`], the process goes on
/// without it (and a node that ends up without an announced id says so).
struct IdChoiceLock(std::fs::File);

impl IdChoiceLock {
    /// How long to wait for the others' choices: a participant is built in
    /// milliseconds, but a hundred processes started at once on two cores
    /// queue for seconds (a choice made without the lock is checked; see
    /// [`RosEnv::context_placed`]).
    const WAIT: std::time::Duration = std::time::Duration::from_secs(15);
    /// The longest pause between two tries: short against a choice, and a
    /// queue of waiting processes does not keep the cores busy.
    const POLL_MAX: std::time::Duration = std::time::Duration::from_millis(20);

    fn take(domain_id: u16) -> Option<Self> {
        use std::os::unix::fs::OpenOptionsExt;
        let path = std::path::Path::new("/tmp").join(format!("convoy-dds-ids-{domain_id}.lock"));
        let file = std::fs::OpenOptions::new().create(true).truncate(false).write(true).mode(0o666).open(&path).ok()?;
        // Another user's process may share the domain: let it lock the file too.
        use std::os::unix::fs::PermissionsExt;
        let _ = file.set_permissions(std::fs::Permissions::from_mode(0o666));
        let deadline = std::time::Instant::now() + Self::WAIT;
        let mut pause = std::time::Duration::from_millis(1);
        loop {
            match file.try_lock() {
                Ok(()) => return Some(Self(file)),
                Err(std::fs::TryLockError::WouldBlock) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(pause);
                    pause = (pause * 2).min(Self::POLL_MAX);
                }
                Err(_) => return None,
            }
        }
    }
}

impl Drop for IdChoiceLock {
    fn drop(&mut self) {
        let _ = self.0.unlock();
    }
}

/// The largest domain id that maps to valid UDP ports on Linux.
pub const MAX_DOMAIN_ID: u16 = 232;

impl RosEnv {
    /// Reads the process environment.
    pub fn from_env() -> Result<Self> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// Reads variables through `lookup` (for tests).
    pub fn from_lookup(lookup: impl Fn(&str) -> Option<String>) -> Result<Self> {
        let get = |k: &str| lookup(k).map(|v| v.trim().to_string()).filter(|v| !v.is_empty());
        let domain_id = match get("ROS_DOMAIN_ID") {
            None => 0,
            Some(v) => v.parse::<u16>().ok().filter(|d| *d <= MAX_DOMAIN_ID).ok_or(RosError::Env {
                var: "ROS_DOMAIN_ID",
                value: v,
                allowed: "an integer from 0 to 232".into(),
            })?,
        };
        let range = match get("ROS_AUTOMATIC_DISCOVERY_RANGE") {
            Some(v) => match v.to_ascii_uppercase().as_str() {
                "LOCALHOST" => DiscoveryRange::Localhost,
                "SUBNET" => DiscoveryRange::Subnet,
                "OFF" => DiscoveryRange::Off,
                "SYSTEM_DEFAULT" => DiscoveryRange::SystemDefault,
                _ => {
                    return Err(RosError::Env {
                        var: "ROS_AUTOMATIC_DISCOVERY_RANGE",
                        value: v,
                        allowed: "LOCALHOST, SUBNET, OFF or SYSTEM_DEFAULT".into(),
                    })
                }
            },
            None if get("ROS_LOCALHOST_ONLY").as_deref() == Some("1") => DiscoveryRange::Localhost,
            None => DiscoveryRange::Subnet,
        };
        if let Some(v) = get("ROS_STATIC_PEERS") {
            return Err(RosError::Env {
                var: "ROS_STATIC_PEERS",
                value: v,
                allowed: "unset: RustDDS has no static peers; use SUBNET (with CONVOY_NETWORK_INTERFACE) instead"
                    .into(),
            });
        }
        let address = match (get("CONVOY_NETWORK_ADDRESS"), get("CONVOY_NETWORK_INTERFACE")) {
            (Some(_), Some(_)) => {
                return Err(RosError::Env {
                    var: "CONVOY_NETWORK_INTERFACE",
                    value: get("CONVOY_NETWORK_INTERFACE").unwrap_or_default(),
                    allowed: "unset when CONVOY_NETWORK_ADDRESS is set (give one or the other)".into(),
                })
            }
            (Some(v), None) => Some(v.parse::<IpAddr>().map_err(|_| RosError::Env {
                var: "CONVOY_NETWORK_ADDRESS",
                value: v,
                allowed: "an IP address of this host".into(),
            })?),
            (None, Some(name)) => Some(interface_address(&name)?),
            (None, None) => None,
        };
        let security = SecurityEnv::from_lookup(&lookup)?;
        Ok(Self { domain_id, range, address, security })
    }

    /// The addresses DDS is confined to, or `None` for every interface.
    ///
    /// `LOCALHOST` and `OFF` ignore a chosen address: they never leave the host.
    pub fn only_networks(&self) -> Option<Vec<IpAddr>> {
        match self.range {
            DiscoveryRange::Localhost | DiscoveryRange::Off => Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]),
            DiscoveryRange::Subnet | DiscoveryRange::SystemDefault => self.address.map(|a| vec![a]),
        }
    }

    /// Whether DDS is confined to this host's loopback (`LOCALHOST`, `OFF`,
    /// or a chosen address that is a loopback one): where RustDDS announces
    /// participants only to ids 0-11 (see [`LOOPBACK_ANNOUNCED_IDS`]).
    pub fn loopback_only(&self) -> bool {
        self.only_networks().is_some_and(|n| n.iter().all(IpAddr::is_loopback))
    }

    /// A ros2-client context on this domain, confined as the variables say,
    /// secured as `secured` says: what [`SecurityEnv::decide`] made of
    /// this environment for the node (the caller may check the enclave's
    /// files first).
    pub fn context(&self, secured: &Secured) -> Result<Context> {
        self.context_placed(secured, IdPlacement::Lowest)
    }

    /// How many times an [`IdPlacement::AfterAnnounced`] participant is
    /// built before it keeps an announced id that a race gave it.
    pub const PLACEMENT_ATTEMPTS: u32 = 4;

    /// As [`RosEnv::context`], with its participant id placed as `placement`
    /// says. A secured participant takes the lowest free id whatever the
    /// placement: RustDDS 0.15 answers a participant it is still
    /// authenticating only at the announced ids, so a secured follower above
    /// them never completed its handshake with its plant (a secured N = 3
    /// benchmark run never started). An [`IdPlacement::AfterAnnounced`]
    /// participant that still got an announced id (another process held
    /// that port while this one held the others, and let it go) is built
    /// again, up to [`RosEnv::PLACEMENT_ATTEMPTS`] times in all.
    pub fn context_placed(&self, secured: &Secured, placement: IdPlacement) -> Result<Context> {
        let on_loopback = self.loopback_only();
        // While one of convoy's processes picks its id, the others wait: a
        // plant must not pick while a follower holds the announced ports.
        let _choosing = on_loopback.then(|| IdChoiceLock::take(self.domain_id)).flatten();
        // Under DDS Security RustDDS 0.15 answers a participant it is still
        // authenticating only at the announced ids (it matches the remote's
        // readers once authenticated), so a secured node above them never
        // completes its handshake: a secured node takes the lowest free id.
        let secured_node = matches!(secured, Secured::Enclave { .. });
        let participant = if placement == IdPlacement::AfterAnnounced && on_loopback && !secured_node {
            let mut attempts = 1;
            loop {
                // Held only while RustDDS picks its id, then closed: the
                // announced ids stay free for whoever comes next.
                let held = hold_free_announced_ports(self.domain_id);
                match self.participant(secured) {
                    // No id above them free: take one of them after all.
                    Err(_) if !held.is_empty() => {
                        drop(held);
                        break self.participant(secured);
                    }
                    // An announced port another process held (choosing
                    // without the lock) was let go before RustDDS picked:
                    // it took that id. Let it go and choose again.
                    Ok(p)
                        if !held.is_empty()
                            && p.participant_id() < LOOPBACK_ANNOUNCED_IDS
                            && attempts < Self::PLACEMENT_ATTEMPTS =>
                    {
                        attempts += 1;
                        drop(p);
                    }
                    built => break built,
                }
            }
        } else {
            self.participant(secured)
        }?;
        // A secured participant above the announced ids never authenticates
        // with anyone on loopback (its peers answer its handshake at ids
        // 0-11 only): every robot stood still when a secured leader got id 12
        // behind four other participants of the domain. Say so and stop,
        // rather than run a node that can never talk.
        let id = participant.participant_id();
        if secured_node && on_loopback && id >= LOOPBACK_ANNOUNCED_IDS {
            return Err(RosError::Security(format!(
                "DDS participant id {id} on ROS_DOMAIN_ID {}: on loopback RustDDS completes a DDS Security \
                 handshake only with participants at ids 0-{}, which other participants of this domain hold, so \
                 this node would never authenticate with the nodes it needs. A secured convoy on one host, with \
                 every other participant on its domain (tools, recorders, rclpy nodes), must fit in {} \
                 participants: stop some of them, or use another ROS_DOMAIN_ID",
                self.domain_id,
                LOOPBACK_ANNOUNCED_IDS - 1,
                LOOPBACK_ANNOUNCED_IDS
            )));
        }
        Context::from_domain_participant(participant)
            .map_err(|e| RosError::Create { what: "ROS 2 context".into(), reason: format!("{e:?}") })
    }

    /// A RustDDS participant on this domain, confined and secured.
    fn participant(&self, secured: &Secured) -> Result<rustdds::DomainParticipant> {
        let mut builder = DomainParticipantBuilder::new(self.domain_id);
        if let Some(addrs) = self.only_networks() {
            builder = builder.with_only_networks(addrs);
        }
        if let Secured::Enclave { dir, .. } = secured {
            builder = builder
                .builtin_security(DomainParticipantSecurityConfigFiles::with_ros_default_names(dir, String::new()));
        }
        builder.build().map_err(|e| match secured {
            // Not a fault of the enclave or of RustDDS: the host is full.
            _ if matches!(e, rustdds::dds::CreateError::OutOfResources { .. })
                && every_participant_id_taken(self.domain_id) =>
            {
                RosError::NoParticipantId { domain_id: self.domain_id, limit: PARTICIPANT_IDS }
            }
            Secured::Enclave { name, dir } => {
                RosError::Security(format!("DDS Security refused the enclave {name} ({}): {e:?}", dir.display()))
            }
            _ => RosError::Create {
                what: format!("DDS participant on domain {}", self.domain_id),
                reason: format!("{e:?}"),
            },
        })
    }
}

impl RosEnv {
    /// The environment again, for a participant rebuilt after the network
    /// changed: as [`RosEnv::from_env`], except that when the interface
    /// `CONVOY_NETWORK_INTERFACE` names is gone but another interface now
    /// holds the address this one used (a link that came back under another
    /// name), that address is kept. Returns the environment and, when it
    /// kept the address that way, the interface that now holds it.
    pub fn again(&self) -> Result<(Self, Option<String>)> {
        match Self::from_env() {
            Ok(env) => Ok((env, None)),
            Err(e) => {
                let Some(address) = self.address else { return Err(e) };
                let holder = if_addrs::get_if_addrs()
                    .ok()
                    .and_then(|all| all.into_iter().find(|i| i.ip() == address).map(|i| i.name));
                match holder {
                    Some(name) => Ok((self.clone(), Some(name))),
                    None => Err(e),
                }
            }
        }
    }

    /// The interfaces this environment's DDS traffic depends on, as they are
    /// now: every interface with an address when DDS may use all of them, the
    /// ones holding the chosen address when it is confined to one, none on
    /// loopback (which does not change).
    pub fn interfaces(&self) -> NetworkSnapshot {
        let watched = |ip: &IpAddr| match (self.range, self.address) {
            (DiscoveryRange::Localhost | DiscoveryRange::Off, _) => false,
            (_, Some(a)) => *ip == a,
            (_, None) => !ip.is_loopback(),
        };
        let mut seen: Vec<(String, Option<u32>, IpAddr, bool)> = if_addrs::get_if_addrs()
            .map(|all| {
                all.into_iter()
                    .filter(|i| watched(&i.ip()))
                    .map(|i| (i.name.clone(), i.index, i.ip(), i.is_oper_up()))
                    .collect()
            })
            .unwrap_or_default();
        seen.sort();
        NetworkSnapshot(seen)
    }
}

/// Interfaces (name, index, address, up) at one moment; see [`RosEnv::interfaces`].
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct NetworkSnapshot(Vec<(String, Option<u32>, IpAddr, bool)>);

impl NetworkSnapshot {
    /// Whether a participant can be built on these interfaces: there are
    /// some, and every one is up.
    pub fn usable(&self) -> bool {
        !self.0.is_empty() && self.0.iter().all(|i| i.3)
    }

    /// Whether an interface of `before` is gone from these, or down: the
    /// same name, index and address no longer up. A participant built on
    /// `before` then has multicast memberships and sockets on an interface
    /// that no longer exists, whatever it still hears (a node beside it on
    /// the same host may still reach it).
    pub fn lost_from(&self, before: &NetworkSnapshot) -> bool {
        before.0.iter().any(|(name, index, addr, _)| {
            !self.0.iter().any(|(n, i, a, up)| n == name && i == index && a == addr && *up)
        })
    }
}

impl std::fmt::Display for NetworkSnapshot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.is_empty() {
            return write!(f, "none");
        }
        let parts: Vec<String> = self
            .0
            .iter()
            .map(|(n, i, a, up)| format!("{n} (#{}{}) {a}", i.unwrap_or(0), if *up { "" } else { ", down" }))
            .collect();
        write!(f, "{}", parts.join(", "))
    }
}

/// The IPv4 address of the network interface `name`.
fn interface_address(name: &str) -> Result<IpAddr> {
    let bad = |allowed: String| RosError::Env {
        var: "CONVOY_NETWORK_INTERFACE",
        value: name.to_owned(),
        allowed: allowed.into(),
    };
    let interfaces = if_addrs::get_if_addrs().map_err(|e| bad(format!("an interface of this host ({e})")))?;
    interfaces.iter().find(|i| i.name == name && i.ip().is_ipv4()).map(|i| i.ip()).ok_or_else(|| {
        let mut names: Vec<&str> = interfaces.iter().filter(|i| i.ip().is_ipv4()).map(|i| i.name.as_str()).collect();
        names.dedup();
        bad(format!("an interface of this host with an IPv4 address: {}", names.join(", ")))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_follower_takes_an_id_above_the_announced_ones_and_leaves_them_free_for_its_plant() {
        // The RTPS well-known ports: 7410 for participant 0 of domain 0.
        assert_eq!((spdp_unicast_port(0, 0), spdp_unicast_port(0, 1), spdp_unicast_port(1, 0)), (7410, 7412, 7660));
        let vars = |k: &str| match k {
            "ROS_DOMAIN_ID" => Some("199".to_string()),
            "ROS_AUTOMATIC_DISCOVERY_RANGE" => Some("LOCALHOST".to_string()),
            _ => None,
        };
        let env = RosEnv::from_lookup(vars).expect("env");
        assert!(env.loopback_only());
        let subnet = RosEnv { range: DiscoveryRange::Subnet, ..env.clone() };
        assert!(!subnet.loopback_only());
        assert!(RosEnv { address: Some(Ipv4Addr::LOCALHOST.into()), ..subnet }.loopback_only());
        let follower = env.context_placed(&Secured::Off, IdPlacement::AfterAnnounced).expect("follower");
        let plant = env.context(&Secured::Off).expect("plant");
        assert_eq!(follower.domain_participant().participant_id(), LOOPBACK_ANNOUNCED_IDS);
        // The held ports were closed: the plant took the lowest.
        assert_eq!(plant.domain_participant().participant_id(), 0);
        let second = env.context_placed(&Secured::Off, IdPlacement::AfterAnnounced).expect("second follower");
        assert_eq!(second.domain_participant().participant_id(), LOOPBACK_ANNOUNCED_IDS + 1);
    }

    #[test]
    fn an_interface_back_under_another_index_is_lost_from_the_old_snapshot() {
        let ip: IpAddr = "172.28.54.12".parse().expect("ip");
        let before = NetworkSnapshot(vec![("eth0".into(), Some(68), ip, true)]);
        let back = NetworkSnapshot(vec![("eth1".into(), Some(70), ip, true)]);
        assert!(back.lost_from(&before));
        assert!(NetworkSnapshot::default().lost_from(&before));
        // Down is lost too; the same interface, or one more beside it, is not.
        assert!(NetworkSnapshot(vec![("eth0".into(), Some(68), ip, false)]).lost_from(&before));
        assert!(!before.lost_from(&before));
        let more = NetworkSnapshot(vec![("eth0".into(), Some(68), ip, true), ("eth2".into(), Some(71), ip, true)]);
        assert!(!more.lost_from(&before));
    }
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> Result<RosEnv> {
        let m: HashMap<String, String> = pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        RosEnv::from_lookup(|k| m.get(k).cloned())
    }

    #[test]
    fn defaults_are_domain_0_on_the_subnet() {
        let e = env(&[]).expect("ok");
        assert_eq!((e.domain_id, e.range), (0, DiscoveryRange::Subnet));
        assert_eq!(e.only_networks(), None);
    }

    #[test]
    fn localhost_confines_to_loopback() {
        for pairs in [&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")][..], &[("ROS_LOCALHOST_ONLY", "1")][..]] {
            let e = env(pairs).expect("ok");
            assert_eq!(e.only_networks(), Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]));
        }
        // The newer variable wins over the older one.
        let e = env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"), ("ROS_LOCALHOST_ONLY", "1")]).expect("ok");
        assert_eq!(e.range, DiscoveryRange::Subnet);
    }

    #[test]
    fn bad_values_name_the_variable() {
        let err = env(&[("ROS_DOMAIN_ID", "300")]).expect_err("too big").to_string();
        assert!(err.contains("ROS_DOMAIN_ID") && err.contains("232"), "{err}");
        let err = env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LAN")]).expect_err("bad").to_string();
        assert!(err.contains("ROS_AUTOMATIC_DISCOVERY_RANGE"), "{err}");
        let err = env(&[("CONVOY_NETWORK_ADDRESS", "eth0")]).expect_err("bad").to_string();
        assert!(err.contains("CONVOY_NETWORK_ADDRESS"), "{err}");
    }

    #[test]
    fn an_interface_names_its_address() {
        let e = env(&[("CONVOY_NETWORK_INTERFACE", "lo")]).expect("lo exists");
        assert_eq!(e.only_networks(), Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]));
        let err = env(&[("CONVOY_NETWORK_INTERFACE", "nosuch0")]).expect_err("missing").to_string();
        assert!(err.contains("CONVOY_NETWORK_INTERFACE") && err.contains("lo"), "{err}");
        let both = env(&[("CONVOY_NETWORK_INTERFACE", "lo"), ("CONVOY_NETWORK_ADDRESS", "127.0.0.1")]);
        assert!(both.is_err());
        assert!(env(&[("ROS_STATIC_PEERS", "10.0.0.2")])
            .expect_err("refused")
            .to_string()
            .contains("ROS_STATIC_PEERS"));
    }

    #[test]
    fn on_loopback_no_interface_is_watched_and_a_chosen_address_watches_its_own() {
        let local = env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")]).expect("ok");
        assert_eq!(local.interfaces(), NetworkSnapshot::default());
        let lo = env(&[("CONVOY_NETWORK_ADDRESS", "127.0.0.1")]).expect("ok");
        let seen = lo.interfaces();
        assert_eq!(seen.0.len(), 1, "{seen}");
        assert!(seen.to_string().contains("lo (#"), "{seen}");
    }

    #[test]
    fn a_chosen_address_confines_the_subnet() {
        let e = env(&[("ROS_DOMAIN_ID", "7"), ("CONVOY_NETWORK_ADDRESS", "10.0.0.2")]).expect("ok");
        assert_eq!(e.domain_id, 7);
        assert_eq!(e.only_networks(), Some(vec!["10.0.0.2".parse().expect("ip")]));
    }
}
