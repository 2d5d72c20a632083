#!/usr/bin/env python3
"""Runs `convoy launch` of one convoy several times and says, per run, whether
it held: the large-launch check of BENCHMARKS.md ("`convoy launch` of 100
robots"), which `convoy bench` does not cover because the bench runs without
the launcher's monitor.

    python3 benches/launch_repeat.py --robots 100 --runs 10 --out out/launch100

Each run is `convoy launch CONFIG --out DIR/runK --quiet --sched POLICY` (`--sched`
here, default batch, as `convoy launch`'s own default) of a generated
launch file (N robots 0.5 m apart, the leader on a circle at 1 m/s, radius
10 m unless `--omega` says otherwise, velocity pursuit, the given rate,
duration and spacing policy), on its own ROS_DOMAIN_ID, confined to this
host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). A run holds when:

- every follower drove: each travelled at least 90 % of the leader's path
  length (from the launcher's trajectory.csv), over the whole run at
  constant distance, over the last `--window` seconds under a time headway
  (whose convoy first has to open its gaps, from the line at rest);
- the last follower's peak speed is at most 1.1 times the leader's;
- the monitor's sample sets cover the run (the last one within 2 s of its end);
- at constant distance, the last follower's spacing RMS after the transient
  (metrics.json) is under 1 cm;
- the shutdown was clean: `convoy launch` exited 0 and needed no SIGTERM.

    python3 benches/launch_repeat.py --robots 100 --runs 10 --policy time_headway \\
        --headway 0.5 --omega 0.02 --duration 120 --out out/launch100-headway

`--sigstop ROBOT` freezes that follower's process (SIGSTOP) `--sigstop-at`
seconds after the leader starts, for `--sigstop-for` seconds, then lets it go
on (SIGCONT): a disturbance in mid-convoy, whose wave the tail's peak speed
shows (held then means a tail peak of at most 1.2 times the leader's).

It also gives the peak speed the plant applied to the first and the last
follower (a wave of speed down the chain shows there first), and counts the
followers' "leader odometry stale" warnings and the
plant's "no cmd_vel" stops in the run's log, up to the launcher's shutdown
(after it, the followers stop first and the plant stops their robots),
and the clock alarms: "clocks drift apart" and "clock offset jumped"
warnings, which on one host (one clock) are all false. A run holds only
with no stop and no clock alarm.

`--hosts 2` spreads each run over two hosts: two network namespaces that the
bench makes itself, joined by a veth pair (10.231.K.1 and .2, nothing else on
their links), each node confined to its namespace's veth
(`ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`, `CONVOY_NETWORK_INTERFACE`). Host B
runs `convoy launch --nodes follower_S-(N-1)` (the second half of the chain,
S = `--split`, default N/2) and starts first; host A runs the plant, the
leader and `follower_1-(S-1)`, `--host-lead` seconds later. Host A's monitor
records every robot, and is judged; host B's launcher is ended with SIGINT
once host A's has finished, and must exit 0 too. Each host holds fewer than
RustDDS's 120 participants (`convoy check --nodes` says so before the run).

    python3 benches/launch_repeat.py --robots 150 --rate 50 --hosts 2 --runs 3 \\
        --policy time_headway --omega 0.02 --duration 120 --out out/launch150-2hosts

Each run also counts UDP datagrams the kernel dropped because a socket's
receive buffer was full (on one host): the host's count while the launch ran
(/proc/net/snmp RcvbufErrors, each second in DIR/runK/drops.json), and each
node's own sockets (/proc/net/udp `drops`), for the launcher's monitor, the
plant, all followers and the worst follower. They are reported, not judged.

Prints one row per run and a summary; exits 0 when every run held.
`--reread` judges the runs already in `--out` again without running them.
"""

import argparse
import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

CONFIG = """name: launch-{robots}
duration_secs: {duration}
rate_hz: {rate}
robots: {robots}
spacing_m: 0.5
initial: {{x_m: 0.0, y_m: 0.0, theta_rad: 0.0}}
leader: {{trajectory: circle, v_mps: 1.0, omega_radps: {omega}}}
followers: {{law: velocity_pursuit, gains: {{k_theta_per_s: 1.0, k_r_per_s: 1.0}}{policy}}}
"""


def path_lengths(trajectory: Path, robots: int, since: float = 0.0):
    """Path length from `since` seconds on and peak speed (|v| the plant
    applied, over the whole run) of each robot, and the last sample's time."""
    last = [None] * robots
    length = [0.0] * robots
    peak = [0.0] * robots
    t_last = 0.0
    with trajectory.open() as f:
        for row in csv.DictReader(f):
            i = int(row["robot"])
            t = float(row["t"])
            p = (float(row["x"]), float(row["y"]))
            t_last = max(t_last, t)
            peak[i] = max(peak[i], abs(float(row["v"])))
            if last[i] is not None and t >= since:
                length[i] += math.dist(p, last[i])
            last[i] = p
    return length, peak, t_last


def udp_rcvbuf_errors() -> int:
    """The host's count of UDP datagrams dropped because a socket's receive buffer was full."""
    rows = [line.split() for line in Path("/proc/net/snmp").read_text().splitlines() if line.startswith("Udp:")]
    return int(rows[1][rows[0].index("RcvbufErrors")])


def udp_socket_drops() -> dict:
    """Each UDP socket's dropped datagrams (/proc/net/udp's `drops`), by inode."""
    drops = {}
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            drops[f[9]] = int(f[-1])
    return drops


def socket_drops(pid: int, by_inode: dict) -> int:
    """Datagrams dropped on the UDP sockets `pid` holds (`by_inode` from udp_socket_drops)."""
    drops = 0
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            drops += by_inode.get(target[8:-1], 0)
    return drops


def sample_drops(proc: subprocess.Popen, out: Path, stop: threading.Event):
    """Every second until `stop`, the host's UDP receive-buffer drops since
    the start, and each node's own (the launcher's children, by name), kept
    in out/drops.json: where datagrams were lost, and when. The sockets'
    table is read once a sample (it lists every node's sockets): read once
    per node, it cost this script 13 % of a core at 100 robots, on a
    machine the convoy keeps busy."""
    host0, started = udp_rcvbuf_errors(), time.monotonic()
    timeline, per_node = [], {}
    while not stop.wait(1.0):
        timeline.append([round(time.monotonic() - started, 1), udp_rcvbuf_errors() - host0])
        by_inode = udp_socket_drops()
        listed = subprocess.run(["pgrep", "-a", "-P", str(proc.pid)], capture_output=True, text=True).stdout
        # The launcher itself runs the monitor's node.
        for line in [f"{proc.pid} convoy monitor"] + listed.splitlines():
            pid, _, command = line.partition(" ")
            words = command.split()
            name = words[1] if len(words) > 1 else command
            if name == "follower" and "--robot" in words:
                name = f"follower_{words[words.index('--robot') + 1]}"
            try:
                per_node[name] = max(per_node.get(name, 0), socket_drops(int(pid), by_inode))
            except (OSError, ValueError):
                pass
    (out / "drops.json").write_text(json.dumps({"host_timeline": timeline, "per_node": per_node}) + "\n")


def one_run(args, k: int) -> dict:
    out = args.out / f"run{k}"
    out.mkdir(parents=True, exist_ok=True)
    cfg = out / "convoy.yaml"
    policy = ""
    if args.policy == "time_headway":
        policy = f", spacing_policy: time_headway, headway_secs: {args.headway}"
    cfg.write_text(CONFIG.format(robots=args.robots, duration=args.duration, rate=args.rate, omega=args.omega,
                                 policy=policy))
    (out / "window.json").write_text(json.dumps({"window_s": args.window}) + "\n")
    domain = str(args.domain_base + k)
    launch = [args.convoy, "launch", str(cfg), "--quiet", "--sched", args.sched]
    if args.hosts == 1:
        env = dict(os.environ, ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        started = time.monotonic()
        rc = run_launch(args, out, launch + ["--out", str(out)], [], env)
        ended = {"exit": rc, "wall_s": time.monotonic() - started}
    else:
        ended = two_hosts(args, k, out, cfg, launch, domain)
    (out / "exit.json").write_text(json.dumps(ended) + "\n")
    return judge(k, out)


def run_launch(args, out: Path, cmd: list, prefix: list, env: dict):
    """Runs one `convoy launch` (behind `prefix`, e.g. `ip netns exec NS`)
    to its end, logging to out/launch.log; its exit code (None: killed
    after the run's time and 300 s more)."""
    with (out / "launch.log").open("w") as log:
        proc = subprocess.Popen(prefix + cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
        stop_sampling = threading.Event()
        sampler = threading.Thread(target=sample_drops, args=(proc, out, stop_sampling), daemon=True)
        if not prefix:
            sampler.start()
        stopper = None
        if args.sigstop is not None:
            stopper = threading.Thread(target=freeze_follower, args=(args, out, proc), daemon=True)
            stopper.start()
        try:
            rc = proc.wait(timeout=args.duration + 300)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = None
        if stopper is not None:
            stopper.join(timeout=5.0)
        stop_sampling.set()
        if sampler.is_alive():
            sampler.join(timeout=10.0)
    return rc


def ip(*words: str):
    subprocess.run(["ip", *words], check=True)


def two_hosts(args, k: int, out: Path, cfg: Path, launch: list, domain: str) -> dict:
    """Run `k` over two network namespaces joined by one veth pair (see the
    module's doc): host B's followers first, then host A's launcher; host B's
    ended with SIGINT after host A's. Removes both namespaces, whatever
    happens."""
    split = args.split or args.robots // 2
    tag = f"cv{os.getpid() % 10000}r{k}"
    hosts = [(f"{tag}a", f"{tag}va", f"10.231.{k % 250}.1/24"), (f"{tag}b", f"{tag}vb", f"10.231.{k % 250}.2/24")]
    b_out = out / "host-b"
    b_out.mkdir(exist_ok=True)
    try:
        for ns, _, _ in hosts:
            ip("netns", "add", ns)
        ip("link", "add", hosts[0][1], "netns", hosts[0][0], "type", "veth", "peer", "name", hosts[1][1],
           "netns", hosts[1][0])
        for ns, dev, addr in hosts:
            ip("-n", ns, "addr", "add", addr, "dev", dev)
            ip("-n", ns, "link", "set", dev, "up")
            ip("-n", ns, "link", "set", "lo", "up")
            # DDS discovery's multicast leaves by the veth: the only link there is.
            ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        head = "follower_1" if split == 2 else f"follower_1-{split - 1}"
        shares = [["--nodes", f"plant,leader,{head}"],
                  ["--nodes", f"follower_{split}-{args.robots - 1}"]]
        envs = [dict(os.environ, ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
                     CONVOY_NETWORK_INTERFACE=dev) for _, dev, _ in hosts]
        # Each share fits its host (convoy check counts it), said in the run's directory.
        for (ns, _, _), share, env, where in zip(hosts, shares, envs, [out, b_out]):
            checked = subprocess.run(["ip", "netns", "exec", ns, args.convoy, "check", str(cfg), *share], env=env,
                                     capture_output=True, text=True)
            (where / "check.txt").write_text(checked.stdout + checked.stderr)
            if checked.returncode != 0:
                raise RuntimeError(f"convoy check {' '.join(share)}: {checked.stderr.strip()}")
        started = time.monotonic()
        # Host B outlives host A: a long duration, ended by SIGINT below.
        with (b_out / "launch.log").open("w") as b_log:
            b = subprocess.Popen(["ip", "netns", "exec", hosts[1][0], *launch, "--out", str(b_out), *shares[1],
                                  "--duration", str(args.duration + args.host_lead + 600)],
                                 env=envs[1], stdout=b_log, stderr=subprocess.STDOUT)
            time.sleep(args.host_lead)
            rc = run_launch(args, out, launch + ["--out", str(out), *shares[0]], ["ip", "netns", "exec", hosts[0][0]],
                            envs[0])
            wall = time.monotonic() - started
            b.send_signal(signal.SIGINT)
            try:
                rc_b = b.wait(timeout=60)
            except subprocess.TimeoutExpired:
                b.kill()
                rc_b = None
        return {"exit": rc, "exit_host_b": rc_b, "wall_s": wall, "split": split}
    finally:
        for ns, _, _ in hosts:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def freeze_follower(args, out: Path, launch: subprocess.Popen):
    """Waits for the leader to start, then SIGSTOPs follower `args.sigstop`
    for `args.sigstop_for` seconds; writes what it did to sigstop.json."""
    log = out / "launch.log"
    deadline = time.monotonic() + args.duration + 240
    while time.monotonic() < deadline and launch.poll() is None:
        if "plant is up; driving" in log.read_text(errors="replace"):
            break
        time.sleep(0.2)
    else:
        return
    time.sleep(args.sigstop_at)
    found = subprocess.run(["pgrep", "-P", str(launch.pid), "-f", f"follower --robot {args.sigstop}( |$)"],
                           capture_output=True, text=True).stdout.split()
    if not found:
        (out / "sigstop.json").write_text(json.dumps({"error": f"no follower {args.sigstop} process"}) + "\n")
        return
    pid = int(found[0])
    os.kill(pid, signal.SIGSTOP)
    time.sleep(args.sigstop_for)
    os.kill(pid, signal.SIGCONT)
    (out / "sigstop.json").write_text(json.dumps({"robot": args.sigstop, "pid": pid, "at_s": args.sigstop_at,
                                                  "for_s": args.sigstop_for}) + "\n")


def t_last_of(out: Path) -> float:
    """The time of the trajectory's last sample."""
    t_last = 0.0
    with (out / "trajectory.csv").open() as f:
        for row in csv.DictReader(f):
            t_last = max(t_last, float(row["t"]))
    return t_last


def judge(k: int, out: Path) -> dict:
    """Whether run `k`, kept in `out`, held (see the module's doc)."""
    row = {"run": k + 1, "exit": None, "wall_s": float("nan"), "sigterm": False, "stale": 0, "no_cmd": 0,
           "clock_alarms": 0}
    try:
        ended = json.loads((out / "exit.json").read_text())
        text = (out / "launch.log").read_text(errors="replace")
        # Warnings after the launcher began its shutdown are the shutdown's: the
        # followers stop first, and the plant stops each robot whose commands ended.
        running = text.split("[launch] shutting down:")[0]
        # Host B's followers (--hosts 2) log there; its launcher ends after A's.
        other = out / "host-b" / "launch.log"
        other_text = other.read_text(errors="replace") if other.exists() else ""
        other_running = other_text.split("[launch] shutting down:")[0]
        both = running + other_running
        row.update(
            exit=ended["exit"],
            wall_s=ended["wall_s"],
            sigterm="sending SIGTERM" in text + other_text,
            stale=both.count("leader odometry stale"),
            no_cmd=both.count("no cmd_vel for"),
            clock_alarms=both.count("clocks drift apart") + both.count("clock offset jumped"),
        )
        if "exit_host_b" in ended and ended["exit_host_b"] != 0:
            row["error"] = f"{other}: host B's launcher exited {ended['exit_host_b']}"
        config = (out / "convoy.yaml").read_text()
        duration = float(re.search(r"^duration_secs: *([0-9.]+)", config, re.M)[1])
        headway = "time_headway" in config
        window = json.loads((out / "window.json").read_text())["window_s"] if headway else duration
        metrics = json.loads((out / "metrics.json").read_text())
        row["last_rms_m"] = metrics["followers"][-1]["spacing_error_rms_m"]
        row["headway"] = headway
        lengths, peaks, t_last = path_lengths(out / "trajectory.csv", metrics["robots"], since=t_last_of(out) - window)
        row["peak_first_mps"], row["peak_last_mps"], row["peak_leader_mps"] = peaks[1], peaks[-1], peaks[0]
        row["leader_m"] = lengths[0]
        row["min_fraction"] = min(lengths[1:]) / lengths[0] if lengths[0] > 0 else 0.0
        row["last_fraction"] = lengths[-1] / lengths[0] if lengths[0] > 0 else 0.0
        row["covered_s"] = t_last
    except (OSError, KeyError, IndexError, ValueError, TypeError) as e:
        row["error"] = f"{out}: {type(e).__name__}: {e}"
    drops = out / "drops.json"
    if drops.exists():
        d = json.loads(drops.read_text())
        nodes = d["per_node"]
        followers = [v for n, v in nodes.items() if n.startswith("follower_")]
        row["udp_drops"] = {
            "host": d["host_timeline"][-1][1] if d["host_timeline"] else 0,
            "plant": nodes.get("plant", 0),
            "followers": sum(followers),
            "worst_follower": max(followers, default=0),
            "monitor": nodes.get("monitor", 0),
        }
    stopped = (out / "sigstop.json").exists()
    row["held"] = (
        "error" not in row
        and row["exit"] == 0
        and not row["sigterm"]
        and row["no_cmd"] == 0
        and row["clock_alarms"] == 0
        and row["min_fraction"] >= 0.9
        and row["peak_last_mps"] <= (1.2 if stopped else 1.1) * row["peak_leader_mps"]
        and row["covered_s"] >= duration - 2.0
        and (row["headway"] or row["last_rms_m"] < 0.01)
    )
    return row


def drops_cell(r: dict) -> str:
    d = r.get("udp_drops")
    if d is None:
        return "not read"
    return f"{d['host']:,} / {d.get('monitor', 0):,} / {d['plant']:,} / {d['followers']:,} ({d['worst_follower']:,})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=100)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--domain-base", type=int, default=140)
    ap.add_argument("--convoy", default="target/release/convoy")
    ap.add_argument("--sched", choices=["batch", "other"], default="batch",
                    help="the followers' and the leader's scheduling policy (convoy launch --sched)")
    ap.add_argument("--out", type=Path, default=Path("out/launch-repeat"))
    ap.add_argument("--policy", choices=["constant_distance", "time_headway"], default="constant_distance",
                    help="followers.spacing_policy")
    ap.add_argument("--headway", type=float, default=0.5, help="followers.headway_secs under time_headway")
    ap.add_argument("--omega", type=float, default=0.1, help="the leader's turn rate, rad/s (radius 1/omega m)")
    ap.add_argument("--sigstop", type=int, default=None, help="freeze this follower's process mid-run")
    ap.add_argument("--sigstop-at", type=float, default=30.0, help="seconds after the leader starts")
    ap.add_argument("--sigstop-for", type=float, default=1.0, help="seconds frozen")
    ap.add_argument("--window", type=float, default=20.0,
                    help="under time_headway, the last seconds over which every follower must drive")
    ap.add_argument("--hosts", type=int, choices=[1, 2], default=1,
                    help="2: the convoy over two network namespaces joined by a veth (needs root)")
    ap.add_argument("--split", type=int, default=None,
                    help="with --hosts 2, the first follower on host B (default: robots / 2)")
    ap.add_argument("--host-lead", type=float, default=15.0,
                    help="with --hosts 2, seconds host B's followers start before host A")
    ap.add_argument("--reread", action="store_true", help="judge the runs already in --out again, running nothing")
    args = ap.parse_args()
    if not 2 <= args.robots <= 1000 or args.runs < 1 or args.duration <= 2.0:
        ap.error("--robots must be 2 to 1000, --runs at least 1, --duration over 2 s")
    if args.hosts == 2 and args.split is not None and not 2 <= args.split <= args.robots - 1:
        ap.error(f"--split {args.split}: allowed 2 to {args.robots - 1} (a follower of host B; host A keeps follower 1)")
    if args.reread and not args.out.is_dir():
        ap.error(f"--out {args.out}: no such directory to reread")
    if not 0 <= args.domain_base <= 232 - args.runs:
        ap.error(f"--domain-base must leave room for {args.runs} domains below 233")
    print(f"`{' '.join(sys.argv)}`: {args.robots} robots at {args.rate:g} Hz, {args.duration:g} s each, "
          f"{args.policy}{', over 2 hosts' if args.hosts == 2 else ''}\n")
    print("| run | held | every follower drove (least, % of leader) | last follower travelled | "
          "sets cover (s) | last spacing RMS (mm) | peak speed, first / last follower (m/s) | stale warnings | "
          "no-cmd_vel stops | clock alarms | clean shutdown | wall (s) | UDP drops: host / monitor / plant / followers (worst) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    rows = []
    for k in range(args.runs):
        r = judge(k, args.out / f"run{k}") if args.reread else one_run(args, k)
        rows.append(r)
        if "error" in r:
            print(f"| {r['run']} | no | {r['error']} | | | | | {r['stale']} | {r['no_cmd']} | {r['clock_alarms']} | exit {r['exit']} | {r['wall_s']:.0f} | {drops_cell(r)} |")
        else:
            clean = "yes" if r["exit"] == 0 and not r["sigterm"] else f"no (exit {r['exit']}, SIGTERM {r['sigterm']})"
            print(f"| {r['run']} | {'yes' if r['held'] else 'no'} | {100 * r['min_fraction']:.0f} % | "
                  f"{100 * r['last_fraction']:.0f} % of {r['leader_m']:.1f} m | {r['covered_s']:.1f} | "
                  f"{1000 * r['last_rms_m']:.2f} | {r['peak_first_mps']:.2f} / {r['peak_last_mps']:.2f} | "
                  f"{r['stale']} | {r['no_cmd']} | {r['clock_alarms']} | {clean} | {r['wall_s']:.0f} | {drops_cell(r)} |",
                  flush=True)
    held = sum(r["held"] for r in rows)
    print(f"\nheld {held} of {len(rows)}")
    (args.out / "runs.json").write_text(json.dumps(rows, indent=1) + "\n")
    return 0 if held == len(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
