#!/usr/bin/env python3
"""Where a secured convoy's start-up goes: launches a convoy under DDS
Security (Enforce, a fresh keystore) with RustDDS's discovery and security
logging on, and reads from the launcher's log when each node started, when
each pair of participants began and finished its authentication handshake,
how often handshake messages were resent, and when every follower followed
and when the leader drove (BENCHMARKS.md, "Secured start-up: where the time
goes").

    python3 benches/secured_startup.py --robots 6 --runs 3 --out out/secured-startup

Each run, on its own ROS_DOMAIN_ID confined to this host: `convoy keystore
create` for the launch file (a shipped example with `--robots` robots), then
`convoy launch CONFIG --duration SECS` unsecured (the baseline, on another
domain), then secured, with
`RUST_LOG=warn,rustdds::discovery=debug,rustdds::security=info,convoy=info`.
A handshake's time runs from a node's first "Authenticating with Participant
P" to its "Authenticated successfully Participant P"; RustDDS resends an
unanswered handshake message once a second ("Resending …"). Prints one row
per run; exits 0 when every run's followers all followed.
"""

import argparse
import datetime
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LOG_FILTER = "warn,rustdds::discovery=debug,rustdds::security=info,convoy=info,convoy_ros=info"


def stamp(line: str):
    m = re.search(r"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d+)Z", line)
    return datetime.datetime.fromisoformat(m.group(1)).timestamp() if m else None


def read(log: Path) -> dict:
    """The start-up's parts, from one launcher's log."""
    lines = log.read_text(errors="replace").splitlines()
    times = [t for t in map(stamp, lines) if t is not None]
    t0 = min(times, default=0.0)
    started, began, done = {}, {}, {}
    resends = 0
    followed = drives = None
    for line in lines:
        # The launcher's own count, from its start: "every follower follows (5 in 7.0 s)",
        # or "(5 in 6.0 s, 1 of them by their robots moving on their commands: …)".
        m = re.search(r"every follower follows \(\d+ in ([0-9.]+) s[,)]", line)
        if m and followed is None:
            followed = float(m.group(1))
        t = stamp(line)
        if t is None:
            continue
        m = re.match(r"\[(\w+)\]", line)
        node = m.group(1) if m else "launch"
        started.setdefault(node, t - t0)
        peer = re.search(r"Participant (\S+)", line)
        if "Authenticating with Participant" in line and peer:
            began.setdefault((node, peer.group(1)), t)
        elif "Authenticated successfully Participant" in line and peer:
            done.setdefault((node, peer.group(1)), t)
        elif "Resending" in line:
            resends += 1
        if node == "leader" and "; driving" in line and drives is None:
            drives = t - t0
    handshakes = sorted(done[k] - began[k] for k in done if k in began)
    return {
        "started": started,
        "pairs": len(done) // 2,
        "handshake_s": handshakes,
        "resends": resends,
        "followed_s": followed,
        "drives_s": drives,
        "last_auth_s": max(done.values()) - t0 if done else None,
    }


def quantile(xs, q):
    return xs[min(len(xs) - 1, int(q * len(xs)))] if xs else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--robots", type=int, default=6)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=10.0, help="seconds the convoy runs once the leader starts")
    ap.add_argument("--domain-base", type=int, default=180)
    ap.add_argument("--convoy", default="target/release/convoy")
    ap.add_argument("--out", type=Path, default=Path("out/secured-startup"))
    args = ap.parse_args()
    if not 2 <= args.robots <= 10 or args.runs < 1:
        ap.error("--robots must be 2 to 10 (secured nodes answer participants at ids 0-11 only), --runs at least 1")
    example = (ROOT / "launch_configs/example1-circle-velocity-pursuit.yaml").read_text()
    print(f"`{' '.join(sys.argv)}`: {args.robots} robots, secured (Enforce)\n")
    print("| run | followers follow, unsecured / secured (s) | leader drives, unsecured / secured (s) | last handshake done (s) | pairs | handshake p50 / p90 / max (s) | "
          "handshake messages resent | nodes started (s after the launcher) |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    ok = True
    for k in range(args.runs):
        out = args.out / f"run{k}"
        out.mkdir(parents=True, exist_ok=True)
        cfg = out / "convoy.yaml"
        cfg.write_text(example.replace("robots: 6\n", f"robots: {args.robots}\n"))
        domain = str(args.domain_base + k)
        ks = out / "keystore"
        if not ks.exists():
            subprocess.run([args.convoy, "keystore", "create", str(ks), "--config", str(cfg), "--domain", domain],
                           check=True, capture_output=True)
        env = dict(os.environ, ROS_DOMAIN_ID=domain, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   ROS_SECURITY_ENABLE="true", ROS_SECURITY_STRATEGY="Enforce", ROS_SECURITY_KEYSTORE=str(ks),
                   RUST_LOG=LOG_FILTER)
        # The same launch unsecured first, on the next domain: the baseline, in the same run.
        plain = {k: v for k, v in env.items() if not k.startswith("ROS_SECURITY_")}
        plain["ROS_DOMAIN_ID"] = str(args.domain_base + args.runs + k)
        for name, e in (("unsecured.log", plain), ("launch.log", env)):
            with (out / name).open("w") as log:
                subprocess.run([args.convoy, "launch", str(cfg), "--duration", str(args.duration)], env=e, stdout=log,
                               stderr=subprocess.STDOUT, timeout=args.duration + 300)
        plain_run = read(out / "unsecured.log")
        baseline = plain_run["followed_s"]
        r = read(out / "launch.log")
        ok &= r["followed_s"] is not None
        h = r["handshake_s"]
        starts = ", ".join(f"{n} {t:.2f}" for n, t in sorted(r["started"].items(), key=lambda x: x[1])
                           if n in ("plant", "leader", "follower_1"))
        shown = lambda t: "never" if t is None else f"{t:.2f}"  # noqa: E731
        followed = f"{shown(baseline)} / {shown(r['followed_s'])}"
        drives = f"{shown(plain_run['drives_s'])} / {shown(r['drives_s'])}"
        last = "none" if r["last_auth_s"] is None else f"{r['last_auth_s']:.2f}"
        print(f"| {k + 1} | {followed} | {drives} | {last} | {r['pairs']} | {quantile(h, 0.5):.2f} / {quantile(h, 0.9):.2f} / "
              f"{quantile(h, 1.0):.2f} | {r['resends']} | {starts} |", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
