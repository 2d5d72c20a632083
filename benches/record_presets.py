#!/usr/bin/env python3
"""Records a live `convoy launch` with each storage preset and says what it
cost: the bag's size, the recorder's CPU and peak RSS, the messages it lost,
and how long `convoy analyze` takes on the bag (BENCHMARKS.md, "Recording a
large convoy").

    python3 benches/record_presets.py --robots 100 --duration 60 --out out/record-presets

For each preset in `--presets` (default none, fastwrite, zstd_fast,
zstd_small), on its own ROS_DOMAIN_ID confined to this host: `convoy record
--all --storage-preset-profile PRESET --config CONFIG` starts at the nodes'
priority (nice -10, as `convoy launch` runs them: a recorder below the nodes
it records would be the first to starve on a busy machine), then `convoy
launch CONFIG --quiet` of a generated launch file (N robots 0.5 m apart, the
leader on a 50 m circle at 1 m/s, velocity pursuit under a time headway of
0.5 s, at `--rate`); once the launch has ended, the recorder gets SIGINT.

- CPU is the recorder's user + system time while the launch ran, as a share
  of one core over that wall time (/proc/PID/stat); RSS is its peak
  (VmHWM, /proc/PID/status) just before the SIGINT.
- Lost: the plant logs how many steps it took ("after N steps"), and each
  step publishes every robot's odometry and one /tf message; the recorder
  started before the plant and stopped after it, so a bag that lost nothing
  holds N samples of each `/robotI/odom` and N of `/tf`. Commands and
  /diagnostics have no such count and are reported as recorded.
- Analyze is the wall time of `convoy analyze BAG --out REPORT`.
- UDP drops: datagrams the kernel dropped because a socket's receive buffer was
  full, over the whole host while the launch ran (/proc/net/snmp RcvbufErrors),
  and on the recorder's and the plant's own sockets (/proc/net/udp `drops`,
  the plant's read a second before its end).

Prints one row per preset; exits 0 when every run recorded something.
"""

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from launch_repeat import CONFIG, socket_drops, udp_rcvbuf_errors  # noqa: E402  (shared with the launch bench)

TICK = os.sysconf("SC_CLK_TCK")


def cpu_secs(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def plant_pid(launch_pid: int):
    found = subprocess.run(["pgrep", "-P", str(launch_pid), "-f", "convoy(-node)? plant "], capture_output=True, text=True)
    return int(found.stdout.split()[0]) if found.stdout.split() else None


def wait_for(path: Path, needle: str, secs: float) -> bool:
    end = time.monotonic() + secs
    while time.monotonic() < end:
        if needle in path.read_text(errors="replace"):
            return True
        time.sleep(0.1)
    return False


def bag_counts(convoy: str, bag: Path) -> dict:
    """Topic → message count, from `convoy bag info`."""
    out = subprocess.run([convoy, "bag", "info", str(bag)], capture_output=True, text=True, check=True).stdout
    counts = {}
    for m in re.finditer(r"Topic: (\S+) \| Type: \S+ \| Count: (\d+)", out):
        counts[m.group(1)] = int(m.group(2))
    return counts


def one_preset(args, k: int, preset: str) -> dict:
    out = args.out / preset
    out.mkdir(parents=True, exist_ok=True)
    cfg = out / "convoy.yaml"
    policy = ", spacing_policy: time_headway, headway_secs: 0.5"
    cfg.write_text(CONFIG.format(robots=args.robots, duration=args.duration, rate=args.rate, omega=0.02,
                                 policy=policy))
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_base + k), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    bag = out / "bag"
    rec_log = out / "record.log"
    launch = None
    with rec_log.open("w") as log:
        rec = subprocess.Popen(["nice", "-n", "-10", args.convoy, "record", "--all", "-o", str(bag),
                                "--storage-preset-profile", preset, "--config", str(cfg)],
                               env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        if not wait_for(rec_log, "recording to", 30.0):
            raise RuntimeError(f"{preset}: the recorder did not start: {rec_log}")
        cpu0, t0, host_drops0 = cpu_secs(rec.pid), time.monotonic(), udp_rcvbuf_errors()
        plant_drops = None
        with (out / "launch.log").open("w") as log:
            launch = subprocess.Popen([args.convoy, "launch", str(cfg), "--quiet"], env=env, stdout=log,
                                      stderr=subprocess.STDOUT)
            # The plant's socket drops, read shortly before the launch ends it.
            while launch.poll() is None:
                time.sleep(1.0)
                pid = plant_pid(launch.pid)
                if pid is not None:
                    try:
                        plant_drops = socket_drops(pid)
                    except OSError:
                        pass
        cpu1, t1, host_drops1 = cpu_secs(rec.pid), time.monotonic(), udp_rcvbuf_errors()
        recorder_drops = socket_drops(rec.pid)
        time.sleep(2.0)
        rss = peak_rss_mb(rec.pid)
    finally:
        if launch is not None and launch.poll() is None:
            launch.send_signal(signal.SIGINT)
            launch.wait(timeout=60)
        rec.send_signal(signal.SIGINT)
        try:
            rec.wait(timeout=120)
        except subprocess.TimeoutExpired:
            rec.kill()
    steps = [int(s) for s in re.findall(r"after (\d+) steps", (out / "launch.log").read_text(errors="replace"))]
    counts = bag_counts(args.convoy, bag)
    odom = [counts.get(f"/robot{i}/odom", 0) for i in range(args.robots)]
    size = sum(f.stat().st_size for f in bag.iterdir() if f.suffix == ".mcap")
    started = time.monotonic()
    analyzed = subprocess.run([args.convoy, "analyze", str(bag), "--out", str(out / "report")],
                              capture_output=True, text=True)
    analyze_s = time.monotonic() - started
    return {
        "preset": preset,
        "launch_exit": launch.returncode,
        "host_rcvbuf_errors": host_drops1 - host_drops0,
        "recorder_drops": recorder_drops,
        "plant_drops": plant_drops,
        "steps": steps[0] if steps else None,
        "odom_lost": None if not steps else sum(max(0, steps[0] - c) for c in odom),
        "odom_min": min(odom),
        "odom_max": max(odom),
        "tf": counts.get("/tf", 0),
        "messages": sum(counts.values()),
        "size_mb": size / 1e6,
        "cpu_share": (cpu1 - cpu0) / (t1 - t0),
        "rss_mb": rss,
        "analyze_s": analyze_s if analyzed.returncode == 0 else None,
        "wall_s": t1 - t0,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=100)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--presets", default="none,fastwrite,zstd_fast,zstd_small")
    ap.add_argument("--domain-base", type=int, default=160)
    ap.add_argument("--convoy", default="target/release/convoy")
    ap.add_argument("--out", type=Path, default=Path("out/record-presets"))
    args = ap.parse_args()
    presets = [p for p in args.presets.split(",") if p]
    if not 2 <= args.robots <= 110 or args.duration <= 2.0:
        ap.error("--robots must be 2 to 110 (one host), --duration over 2 s")
    if not 0 <= args.domain_base <= 232 - len(presets):
        ap.error(f"--domain-base must leave room for {len(presets)} domains below 233")
    print(f"`{' '.join(sys.argv)}`: {args.robots} robots at {args.rate:g} Hz, {args.duration:g} s each\n")
    rmem = [Path(f"/proc/sys/net/core/{k}").read_text().strip() for k in ("rmem_default", "rmem_max")]
    print(f"UDP receive buffers: rmem_default {rmem[0]} B, rmem_max {rmem[1]} B\n")
    print("| preset | bag (MB) | messages | plant steps | odometry per robot (least / most) | /tf | lost | "
          "recorder CPU (% of a core) | recorder peak RSS (MB) | `convoy analyze` (s) | "
          "UDP drops: host / recorder / plant |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    rows, failed = [], False
    for k, preset in enumerate(presets):
        r = one_preset(args, k, preset)
        rows.append(r)
        steps = r["steps"]
        lost = "?" if steps is None else f"{r['odom_lost']} odometry, {max(0, steps - r['tf'])} /tf"
        failed |= r["messages"] == 0 or r["launch_exit"] != 0
        analyze = "failed" if r["analyze_s"] is None else f"{r['analyze_s']:.1f}"
        print(f"| {preset} | {r['size_mb']:.0f} | {r['messages']:,} | {steps} | {r['odom_min']:,} / "
              f"{r['odom_max']:,} | {r['tf']:,} | {lost} | {100 * r['cpu_share']:.0f} | {r['rss_mb']:.0f} | "
              f"{analyze} | {r['host_rcvbuf_errors']:,} / {r['recorder_drops']:,} / {r['plant_drops']} |", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
