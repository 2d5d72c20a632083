//! The fault harness of the container tests: a convoy deployed with
//! docker/docker-compose.yml on a real Docker engine, from images built here
//! (docker/base-image.sh, then docker/Dockerfile's `prebuilt` stage with the
//! binary under test), and the faults a real network has: a container's link
//! cut and restored, a container killed and started again, random UDP loss
//! with nftables. An rclpy observer joins the convoy's network from a network
//! namespace the harness makes (a veth on the compose network's bridge).
//! Dropping a [`Deployment`] removes everything it made: containers, network,
//! the image it tagged, the namespace and its veth, even when a test fails.

use super::{root, venv_python, Proc};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn run(cmd: &mut Command) -> Output {
    cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"))
}

fn ok(cmd: &mut Command) -> String {
    let out = run(cmd);
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The tag of the locally made base image.
pub const BASE_IMAGE: &str = "convoy-base:bookworm";

/// A convoy deployed in containers.
pub struct Deployment {
    /// The compose project name (prefix of every container and the network).
    pub project: String,
    /// The image this run built and tagged.
    pub image: String,
    /// The first three octets of the convoy network (a /24).
    pub prefix: String,
    /// The host bridge of the convoy network.
    pub bridge: String,
    /// The DDS domain.
    pub domain: u16,
    /// Where the core container writes trajectory.csv and metrics.json.
    pub out: tempfile::TempDir,
    /// Further variables for docker-compose.yml (CONVOY_CONFIG, CONVOY_CONTROL_QOS).
    pub vars: Vec<(String, String)>,
    /// Override files in docker/ after docker-compose.yml (`plant-per-robot.yml`).
    pub overrides: Vec<String>,
    netns: Option<String>,
}

impl Deployment {
    /// Builds the image and prepares (but does not start) a deployment on
    /// network `172.28.<octet>.0/24`.
    pub fn new(name: &str, domain: u16, octet: u8) -> Self {
        assert!(
            run(Command::new("id").arg("-u")).stdout.starts_with(b"0"),
            "the container tests need root (network namespaces, nftables inside containers)"
        );
        ok(Command::new(root().join("docker/base-image.sh")).arg(BASE_IMAGE));
        let project = format!("cvy{name}{}", std::process::id());
        let image = format!("convoy-test:{project}");
        let binary = PathBuf::from(env!("CARGO_BIN_EXE_convoy"));
        let prebuilt = binary.strip_prefix(root()).expect("the binary is under the workspace (default target dir)");
        ok(Command::new("docker")
            .args(["build", "-q", "-f", "docker/Dockerfile", "--target", "prebuilt"])
            .args(["--build-arg", &format!("RUNTIME_IMAGE={BASE_IMAGE}")])
            .args(["--build-arg", &format!("PREBUILT={}", prebuilt.display())])
            .args(["-t", &image, "."])
            .current_dir(root()));
        let out = super::workdir();
        Self {
            bridge: format!("cvy{octet}br"),
            prefix: format!("172.28.{octet}"),
            project,
            image,
            domain,
            out,
            vars: Vec::new(),
            overrides: Vec::new(),
            netns: None,
        }
    }

    /// `docker-compose -p PROJECT -f docker/docker-compose.yml ARGS` with this run's variables.
    pub fn compose(&self, args: &[&str]) -> Output {
        let mut cmd = Command::new("docker-compose");
        cmd.args(["-p", &self.project, "-f"]).arg(root().join("docker/docker-compose.yml"));
        for file in &self.overrides {
            cmd.arg("-f").arg(root().join("docker").join(file));
        }
        run(cmd
            .args(args)
            .env("CONVOY_IMAGE", &self.image)
            .env("ROS_DOMAIN_ID", self.domain.to_string())
            .env("CONVOY_SUBNET_PREFIX", &self.prefix)
            .env("CONVOY_BRIDGE", &self.bridge)
            .env("CONVOY_OUT", self.out.path())
            .envs(self.vars.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null()))
    }

    /// Creates the network and every container, starting none.
    pub fn create(&self) {
        let out = self.compose(&["up", "--no-start", "--no-build"]);
        assert!(out.status.success(), "compose up --no-start: {}", String::from_utf8_lossy(&out.stderr));
    }

    /// Starts services (all of them when `services` is empty).
    pub fn up(&self, services: &[&str]) {
        let mut args = vec!["up", "-d", "--no-build", "--no-deps"];
        args.extend_from_slice(services);
        let out = self.compose(&args);
        assert!(out.status.success(), "compose up {services:?}: {}", String::from_utf8_lossy(&out.stderr));
    }

    /// The container of a service.
    pub fn container(&self, service: &str) -> String {
        format!("{}_{service}_1", self.project)
    }

    /// Runs a command inside a service's container.
    pub fn exec(&self, service: &str, args: &[&str]) -> String {
        ok(Command::new("docker").args(["exec", &self.container(service)]).args(args))
    }

    /// Cuts a container's link: its interface goes down (a cable pulled).
    pub fn cut(&self, service: &str) {
        self.exec(service, &["ip", "link", "set", "eth0", "down"]);
    }

    /// Restores a cut link, with its default route.
    pub fn restore(&self, service: &str) {
        self.exec(service, &["ip", "link", "set", "eth0", "up"]);
        let _ = run(Command::new("docker").args(["exec", &self.container(service)]).args([
            "ip",
            "route",
            "replace",
            "default",
            "via",
            &format!("{}.1", self.prefix),
        ]));
    }

    /// The compose network's name on the engine.
    pub fn network(&self) -> String {
        format!("{}_convoy", self.project)
    }

    /// Takes a container off the convoy network (`docker network disconnect`):
    /// its interface is gone, as a robot's Wi-Fi that drops out.
    pub fn disconnect(&self, service: &str) {
        ok(Command::new("docker").args(["network", "disconnect", &self.network(), &self.container(service)]));
    }

    /// Puts it back with the same address (`docker network connect --ip`):
    /// the interface returns, possibly under another name.
    pub fn connect(&self, service: &str, ip: &str) {
        ok(Command::new("docker").args(["network", "connect", "--ip", ip, &self.network(), &self.container(service)]));
    }

    /// The names of a container's interfaces with an IPv4 address, loopback aside.
    pub fn interfaces(&self, service: &str) -> Vec<String> {
        self.exec(service, &["ip", "-o", "-4", "addr", "show"])
            .lines()
            .filter_map(|l| l.split_whitespace().nth(1).map(str::to_owned))
            .filter(|n| n != "lo")
            .collect()
    }

    /// A container's output so far (`docker logs`).
    pub fn logs(&self, service: &str) -> String {
        let out = run(Command::new("docker").args(["logs", &self.container(service)]));
        format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
    }

    /// Drops `percent` % of the UDP packets a container receives, at random (nftables).
    pub fn loss(&self, service: &str, percent: u32) {
        self.clear_loss(service);
        assert!((1..100).contains(&percent));
        // numgen random mod 100 < percent: drop.
        let rules = format!(
            "table inet convoy_loss {{\n  chain input {{\n    type filter hook input priority 0; policy accept;\n    meta l4proto udp numgen random mod 100 < {percent} counter drop\n  }}\n}}\n"
        );
        let mut child = Command::new("docker")
            .args(["exec", "-i", &self.container(service), "nft", "-f", "-"])
            .stdin(Stdio::piped())
            .spawn()
            .expect("docker exec");
        use std::io::Write;
        child.stdin.take().expect("stdin").write_all(rules.as_bytes()).expect("rules");
        assert!(child.wait().expect("nft").success(), "nft rules in {service}");
    }

    /// Packets the loss rule of a container dropped so far.
    pub fn dropped(&self, service: &str) -> u64 {
        let out = run(Command::new("docker").args([
            "exec",
            &self.container(service),
            "nft",
            "list",
            "table",
            "inet",
            "convoy_loss",
        ]));
        let text = String::from_utf8_lossy(&out.stdout);
        text.split("packets ")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|n| n.parse().ok())
            .unwrap_or(0)
    }

    /// Removes a container's loss rule.
    pub fn clear_loss(&self, service: &str) {
        let _ = run(Command::new("docker").args([
            "exec",
            &self.container(service),
            "nft",
            "delete",
            "table",
            "inet",
            "convoy_loss",
        ]));
    }

    /// Kills a service's container (SIGKILL).
    pub fn kill(&self, service: &str) {
        ok(Command::new("docker").args(["kill", &self.container(service)]));
    }

    /// Starts a stopped container again.
    pub fn start(&self, service: &str) {
        ok(Command::new("docker").args(["start", &self.container(service)]));
    }

    /// When a container last started (docker's StartedAt).
    pub fn started_at(&self, service: &str) -> String {
        ok(Command::new("docker").args(["inspect", "-f", "{{.State.StartedAt}}", &self.container(service)]))
            .trim()
            .to_owned()
    }

    /// A network namespace on the convoy network (address .200), for rclpy peers.
    pub fn observer_namespace(&mut self) -> String {
        let ns = format!("{}obs", self.project);
        let (host, inner) = (format!("{}h", &self.bridge), format!("{}n", &self.bridge));
        ok(Command::new("ip").args(["netns", "add", &ns]));
        self.netns = Some(ns.clone());
        ok(Command::new("ip").args(["link", "add", &host, "type", "veth", "peer", "name", &inner]));
        ok(Command::new("ip").args(["link", "set", &inner, "netns", &ns]));
        ok(Command::new("ip").args(["link", "set", &host, "master", &self.bridge, "up"]));
        let addr = format!("{}.200/24", self.prefix);
        ok(Command::new("ip").args(["netns", "exec", &ns, "ip", "addr", "add", &addr, "dev", &inner]));
        ok(Command::new("ip").args(["netns", "exec", &ns, "ip", "link", "set", &inner, "up"]));
        ok(Command::new("ip").args(["netns", "exec", &ns, "ip", "link", "set", "lo", "up"]));
        ns
    }

    /// Starts the rclpy peer of `distro` inside the observer namespace.
    pub fn peer_start(&self, distro: &str, args: &[&str], dir: &Path) -> Proc {
        let ns = self.netns.as_ref().expect("observer_namespace() first");
        let log = dir.join(format!("peer-{distro}-{}.log", args[0]));
        let mut cmd = Command::new("ip");
        cmd.args(["netns", "exec", ns, "env"])
            .arg(format!("ROS_DOMAIN_ID={}", self.domain))
            .arg("ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET")
            // At the nodes' priority, as every test's instrument (super::instrument).
            .args(["nice", "-n", &(super::CONTROL_NICE - super::own_nice()).to_string()])
            .arg(venv_python(distro))
            .arg(root().join("tests/interop/peer.py"))
            .args(args)
            .current_dir(dir)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).expect("log"));
        Proc { name: format!("peer {distro} {}", args[0]), child: cmd.spawn().expect("peer starts"), log }
    }

    /// What is left of this deployment on the engine and the host (empty when clean).
    pub fn leftovers(&self) -> Vec<String> {
        let mut left = Vec::new();
        let containers =
            run(Command::new("docker").args(["ps", "-aq", "--filter", &format!("name={}_", self.project)]));
        if !containers.stdout.is_empty() {
            left.push(format!("containers: {}", String::from_utf8_lossy(&containers.stdout).trim()));
        }
        let nets =
            run(Command::new("docker").args(["network", "ls", "-q", "--filter", &format!("name={}_", self.project)]));
        if !nets.stdout.is_empty() {
            left.push("the compose network".into());
        }
        if run(Command::new("docker").args(["image", "inspect", &self.image])).status.success() {
            left.push(format!("image {}", self.image));
        }
        let ns = run(Command::new("ip").args(["netns", "list"]));
        if String::from_utf8_lossy(&ns.stdout).contains(&format!("{}obs", self.project)) {
            left.push("the observer namespace".into());
        }
        if run(Command::new("ip").args(["link", "show", &self.bridge])).status.success() {
            left.push(format!("bridge {}", self.bridge));
        }
        left
    }

    /// Removes everything this deployment made. First, every container's
    /// log goes to the test's standard error, which nextest shows for a
    /// failing test only, so that a failure judged after the teardown can
    /// still be read (and no file is left behind).
    pub fn teardown(&mut self) {
        if !self.compose(&["ps", "-q"]).stdout.is_empty() {
            let logs = self.compose(&["logs", "--no-color", "--timestamps"]);
            eprintln!(
                "--- the containers' logs ({})\n{}{}",
                self.project,
                String::from_utf8_lossy(&logs.stdout),
                String::from_utf8_lossy(&logs.stderr)
            );
        }
        let _ = self.compose(&["down", "-v", "-t", "10", "--remove-orphans"]);
        let _ = run(Command::new("docker").args(["rmi", "-f", &self.image]));
        if let Some(ns) = self.netns.take() {
            let _ = run(Command::new("ip").args(["netns", "del", &ns]));
            let _ = run(Command::new("ip").args(["link", "del", &format!("{}h", self.bridge)]));
        }
    }
}

impl Drop for Deployment {
    fn drop(&mut self) {
        self.teardown();
    }
}
