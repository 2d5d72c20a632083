//! The recorder's and the player's services, rosbag2's: `~/pause`,
//! `~/resume`, `~/is_paused`, `~/split_bagfile`, `~/snapshot` on the
//! recorder and `~/pause`, `~/resume`, `~/toggle_paused`, `~/is_paused`,
//! `~/play_next` on the player, with rosbag2_interfaces' types (`msgs/`);
//! and `convoy bag snapshot|pause|resume|…`, their client, for there is no
//! `ros2 service call` without a ROS install (and rclpy cannot have these
//! types from PyPI).

use crate::nodes::{start_node, RosNode};
use anyhow::{Context as _, Result};
use convoy_ros::msg::{EmptyRequest, EmptyResponse, IsPausedResponse, SuccessResponse};
use convoy_ros::names;
use futures::{Stream, StreamExt};
use ros2_client::service::{RmwRequestId, Server};
use ros2_client::{Name, NodeOptions, ServiceMapping, ServiceTypeName};
use std::time::Duration;

/// One of the services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    /// Stop recording (or playing) until resumed.
    Pause,
    /// Record (or play) again.
    Resume,
    /// Pause if playing, play if paused (the player's).
    TogglePaused,
    /// Whether it is paused.
    IsPaused,
    /// Close the bag's file and go on in a new one (the recorder's).
    SplitBagfile,
    /// Write the snapshot buffer to the bag (a recorder in snapshot mode).
    Snapshot,
    /// Publish the next message while paused (the player's).
    PlayNext,
}

/// What a service answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// Nothing (`Pause`, `Resume`, `TogglePaused`, `SplitBagfile`).
    Done,
    /// `IsPaused`'s `paused`.
    Paused(bool),
    /// `Snapshot`'s and `PlayNext`'s `success`.
    Success(bool),
}

impl Control {
    /// The recorder's services, as `ros2 bag record` offers them (`~/snapshot` in snapshot mode only).
    pub const RECORDER: [Control; 5] =
        [Control::Pause, Control::Resume, Control::IsPaused, Control::SplitBagfile, Control::Snapshot];
    /// The player's services that convoy offers.
    pub const PLAYER: [Control; 5] =
        [Control::Pause, Control::Resume, Control::TogglePaused, Control::IsPaused, Control::PlayNext];

    /// The service's name under its node, `snapshot` for `~/snapshot`.
    pub fn service(self) -> &'static str {
        match self {
            Control::Pause => "pause",
            Control::Resume => "resume",
            Control::TogglePaused => "toggle_paused",
            Control::IsPaused => "is_paused",
            Control::SplitBagfile => "split_bagfile",
            Control::Snapshot => "snapshot",
            Control::PlayNext => "play_next",
        }
    }

    /// Its type, rosbag2_interfaces/srv/`…`.
    pub fn type_name(self) -> &'static str {
        match self {
            Control::Pause => "Pause",
            Control::Resume => "Resume",
            Control::TogglePaused => "TogglePaused",
            Control::IsPaused => "IsPaused",
            Control::SplitBagfile => "SplitBagfile",
            Control::Snapshot => "Snapshot",
            Control::PlayNext => "PlayNext",
        }
    }

    /// The node that has it unless another is named: the player for play-next, the recorder else.
    pub fn default_node(self) -> &'static str {
        match self {
            Control::PlayNext | Control::TogglePaused => names::PLAYER_NODE,
            _ => names::RECORDER_NODE,
        }
    }

    fn answer_kind(self, answer: Answer) -> Answer {
        match (self, answer) {
            (Control::IsPaused, Answer::Paused(p)) => Answer::Paused(p),
            (Control::IsPaused, _) => Answer::Paused(false),
            (Control::Snapshot | Control::PlayNext, Answer::Success(s)) => Answer::Success(s),
            (Control::Snapshot | Control::PlayNext, _) => Answer::Success(false),
            _ => Answer::Done,
        }
    }
}

fn service_name(node_name: &str, control: Control) -> Result<Name> {
    let ns = format!("/{}", node_name.trim_start_matches('/'));
    Name::new(&ns, control.service()).map_err(|e| anyhow::anyhow!("service name {ns}/{}: {e:?}", control.service()))
}

fn type_name(control: Control) -> ServiceTypeName {
    ServiceTypeName::new("rosbag2_interfaces", control.type_name())
}

enum AnyServer {
    Empty(Server<EmptyRequest, EmptyResponse>),
    Paused(Server<EmptyRequest, IsPausedResponse>),
    Success(Server<EmptyRequest, SuccessResponse>),
}

/// A node's servers for `controls`.
pub struct ControlServers {
    servers: Vec<(Control, AnyServer)>,
}

impl ControlServers {
    /// Serves `controls` under `node_name` (`/convoy_record/pause`, …).
    pub fn create(ros: &mut RosNode, node_name: &str, controls: &[Control]) -> Result<Self> {
        let mut servers = Vec::with_capacity(controls.len());
        for &c in controls {
            let (name, ty, qos) = (service_name(node_name, c)?, type_name(c), convoy_ros::qos::service());
            let node = &mut ros.node;
            let created = |e| anyhow::anyhow!("~/{} service: {e:?}", c.service());
            let server = match c.answer_kind(Answer::Done) {
                Answer::Done => AnyServer::Empty(
                    node.create_server(ServiceMapping::Enhanced, &name, &ty, qos.clone(), qos).map_err(created)?,
                ),
                Answer::Paused(_) => AnyServer::Paused(
                    node.create_server(ServiceMapping::Enhanced, &name, &ty, qos.clone(), qos).map_err(created)?,
                ),
                Answer::Success(_) => AnyServer::Success(
                    node.create_server(ServiceMapping::Enhanced, &name, &ty, qos.clone(), qos).map_err(created)?,
                ),
            };
            servers.push((c, server));
        }
        Ok(ControlServers { servers })
    }

    /// Every request, as it arrives (requests that do not decode are skipped, with a warning).
    pub fn requests(&self) -> impl Stream<Item = (Control, RmwRequestId)> + '_ {
        futures::stream::select_all(self.servers.iter().map(|(c, s)| {
            let c = *c;
            let stream = match s {
                AnyServer::Empty(s) => s.receive_request_stream().map(|r| r.map(|(id, _)| id)).boxed_local(),
                AnyServer::Paused(s) => s.receive_request_stream().map(|r| r.map(|(id, _)| id)).boxed_local(),
                AnyServer::Success(s) => s.receive_request_stream().map(|r| r.map(|(id, _)| id)).boxed_local(),
            };
            stream
                .filter_map(move |r| {
                    futures::future::ready(match r {
                        Ok(id) => Some((c, id)),
                        Err(e) => {
                            tracing::warn!("~/{} request error: {e:?}", c.service());
                            None
                        }
                    })
                })
                .boxed_local()
        }))
    }

    /// Answers a request.
    pub async fn answer(&self, control: Control, id: RmwRequestId, answer: Answer) {
        let Some((_, server)) = self.servers.iter().find(|(c, _)| *c == control) else { return };
        let sent = match (server, control.answer_kind(answer)) {
            (AnyServer::Empty(s), _) => s.async_send_response(id, EmptyResponse::default()).await,
            (AnyServer::Paused(s), Answer::Paused(paused)) => {
                s.async_send_response(id, IsPausedResponse { paused }).await
            }
            (AnyServer::Success(s), Answer::Success(success)) => {
                s.async_send_response(id, SuccessResponse { success }).await
            }
            _ => return,
        };
        if let Err(e) = sent {
            tracing::warn!("~/{} response not sent: {e:?}", control.service());
        }
    }
}

/// `convoy bag snapshot|pause|resume|toggle-paused|is-paused|split-bagfile|play-next [NODE]`.
#[derive(Debug, clap::Args)]
pub struct ControlArgs {
    /// The node whose service to call, `convoy_record` or `convoy_play` [default:
    /// the player for play-next and toggle-paused, the recorder else].
    pub node: Option<String>,
    /// Give up after this long without the service or its answer, seconds.
    #[arg(long, default_value_t = 10.0, value_name = "SECS")]
    pub timeout: f64,
}

/// `convoy bag …` of the services.
#[derive(Debug, clap::Subcommand)]
pub enum ControlCommand {
    /// Write a recorder's snapshot buffer to its bag (its `~/snapshot`; needs --snapshot-mode).
    Snapshot(ControlArgs),
    /// Pause a recorder [default] or a player (`~/pause`).
    Pause(ControlArgs),
    /// Resume a recorder [default] or a player (`~/resume`).
    Resume(ControlArgs),
    /// Pause a player [default] that plays, or play one that is paused (`~/toggle_paused`).
    TogglePaused(ControlArgs),
    /// Ask a recorder [default] or a player whether it is paused (`~/is_paused`).
    IsPaused(ControlArgs),
    /// Make a recorder go on in a new file of its bag (`~/split_bagfile`).
    #[command(visible_alias = "split")]
    SplitBagfile(ControlArgs),
    /// Make a paused player publish its next message (`~/play_next`).
    PlayNext(ControlArgs),
}

impl ControlCommand {
    /// The service and the call's arguments.
    pub fn parts(self) -> (Control, ControlArgs) {
        match self {
            ControlCommand::Snapshot(a) => (Control::Snapshot, a),
            ControlCommand::Pause(a) => (Control::Pause, a),
            ControlCommand::Resume(a) => (Control::Resume, a),
            ControlCommand::TogglePaused(a) => (Control::TogglePaused, a),
            ControlCommand::IsPaused(a) => (Control::IsPaused, a),
            ControlCommand::SplitBagfile(a) => (Control::SplitBagfile, a),
            ControlCommand::PlayNext(a) => (Control::PlayNext, a),
        }
    }
}

/// Calls `control` on `args.node` once, prints the answer, and fails if it says it was not done.
pub async fn call(control: Control, args: ControlArgs) -> Result<()> {
    anyhow::ensure!(
        args.timeout.is_finite() && args.timeout > 0.0 && args.timeout <= 3600.0,
        "--timeout = {} is out of range: allowed (0, 3600] s",
        args.timeout
    );
    let node_name = args.node.clone().unwrap_or_else(|| control.default_node().to_owned());
    let valid = !node_name.is_empty()
        && node_name.trim_start_matches('/').chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    anyhow::ensure!(valid, "NODE {node_name:?} is not a node name (convoy_record, convoy_play)");
    let name = service_name(&node_name, control)?;
    let timeout = Duration::from_secs_f64(args.timeout);
    let mut ros = start_node(names::BAG_CONTROL_NODE, NodeOptions::new().start_parameter_services(false))?;
    let answer = match control.answer_kind(Answer::Done) {
        Answer::Done => call_one::<EmptyResponse>(&mut ros, &name, control, timeout).await.map(|_| Answer::Done),
        Answer::Paused(_) => {
            call_one::<IsPausedResponse>(&mut ros, &name, control, timeout).await.map(|r| Answer::Paused(r.paused))
        }
        Answer::Success(_) => {
            call_one::<SuccessResponse>(&mut ros, &name, control, timeout).await.map(|r| Answer::Success(r.success))
        }
    };
    ros.stop().await;
    let shown = format!("/{}/{}", node_name.trim_start_matches('/'), control.service());
    match answer? {
        Answer::Done => println!("{shown}: done"),
        Answer::Paused(p) => println!("{shown}: paused = {p}"),
        Answer::Success(true) => println!("{shown}: success = true"),
        Answer::Success(false) => anyhow::bail!(
            "{shown} answered success = false ({})",
            match control {
                Control::Snapshot => "the recorder is not in --snapshot-mode",
                _ => "the player is not paused, or has nothing left to play",
            }
        ),
    }
    Ok(())
}

async fn call_one<Resp>(ros: &mut RosNode, name: &Name, control: Control, timeout: Duration) -> Result<Resp>
where
    Resp: ros2_client::Message + 'static,
{
    let qos = convoy_ros::qos::service();
    let client = ros
        .node
        .create_client::<EmptyRequest, Resp>(ServiceMapping::Enhanced, name, &type_name(control), qos.clone(), qos)
        .map_err(|e| anyhow::anyhow!("client of {name:?}: {e:?}"))?;
    tokio::time::timeout(timeout, client.wait_for_service(&ros.node)).await.with_context(|| {
        format!(
            "no {} service after {} s: is the node running, on this domain?",
            control.service(),
            timeout.as_secs_f64()
        )
    })?;
    // The server matches this client's reply reader on its own schedule,
    // shortly after this side matched; an answer sent before that is lost.
    tokio::time::sleep(Duration::from_millis(300)).await;
    tokio::time::timeout(timeout, client.async_call_service(EmptyRequest::default()))
        .await
        .with_context(|| format!("no answer from {} within {} s", control.service(), timeout.as_secs_f64()))?
        .map_err(|e| anyhow::anyhow!("calling {}: {e:?}", control.service()))
}
