#!/usr/bin/env python3
"""Samples this host's CPU each second for DURATION seconds, by the role of
each convoy process (its subcommand: plant, follower, leader, launch, record,
...; every other process is "other"), and the run-queue wait of the plant's
threads: where the CPU of a live convoy goes, and whether the plant waited
for it. Run it beside a launch:

    python3 benches/cpu_by_role.py 150 out/cpu.json &
    python3 benches/launch_repeat.py --robots 100 --runs 1 ...

It prints the mean idle share (in % of one core; 200 on two idle cores),
the kernel's share, and each role's mean CPU in % of one core, summed over
its processes and per process. OUT (optional) gets one row per second: idle,
each role's CPU, and for each plant thread [ms it ran, ms it waited runnable]
(from /proc/PID/task/TID/schedstat), the evidence of a plant that waits for
a core while the followers hold them.
"""
import collections
import json
import os
import sys
import time

HZ = os.sysconf("SC_CLK_TCK")


def role(pid: int):
    try:
        cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
    except OSError:
        return None
    if not cmd or not cmd[0]:
        return None
    exe = os.path.basename(cmd[0].decode(errors="replace"))
    if "convoy" not in exe:
        return "other"
    args = [c.decode(errors="replace") for c in cmd[1:]]
    return args[0] if args else exe


def process_ticks() -> dict:
    ticks = {}
    for p in os.listdir("/proc"):
        if not p.isdigit():
            continue
        try:
            s = open(f"/proc/{p}/stat").read()
        except OSError:
            continue
        f = s[s.rfind(")") + 2 :].split()
        ticks[int(p)] = int(f[11]) + int(f[12])
    return ticks


def host_ticks():
    v = list(map(int, open("/proc/stat").readline().split()[1:]))
    return sum(v), v[3] + v[4], v[2] + v[5] + v[6]


def thread_schedstat(pid: int) -> dict:
    out = {}
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            name = open(f"/proc/{pid}/task/{tid}/comm").read().strip()
            ran, waited = open(f"/proc/{pid}/task/{tid}/schedstat").read().split()[:2]
            out[f"{tid}:{name}"] = (int(ran), int(waited))
    except OSError:
        pass
    return out


def main() -> int:
    duration = float(sys.argv[1])
    out = sys.argv[2] if len(sys.argv) > 2 else None
    cores = os.cpu_count() or 1
    roles, acc, idle, kernel, rows = {}, collections.defaultdict(list), [], [], []
    before, host_before, started = process_ticks(), host_ticks(), time.time()
    plant, plant_before = None, {}
    while time.time() - started < duration:
        time.sleep(1.0)
        now, host_now = process_ticks(), host_ticks()
        total = host_now[0] - host_before[0]
        idle.append(100.0 * cores * (host_now[1] - host_before[1]) / total)
        kernel.append(100.0 * (host_now[2] - host_before[2]) / total)
        per, count = collections.defaultdict(float), collections.Counter()
        for pid, t in now.items():
            if pid not in roles:
                roles[pid] = role(pid)
            r = roles[pid]
            if r is None:
                continue
            per[r] += 100.0 * (t - before.get(pid, t)) / HZ
            count[r] += 1
            if r == "plant":
                plant = pid
        for r in per:
            acc[r].append((per[r], count[r]))
        row = {"t": round(time.time() - started, 1), "idle": round(idle[-1], 1), "kernel_pct": round(kernel[-1], 1)}
        row.update({r: round(v, 1) for r, v in per.items()})
        if plant:
            threads = thread_schedstat(plant)
            row["plant_threads_ran_waited_ms"] = {
                k: [round((v[0] - plant_before.get(k, v)[0]) / 1e6, 1), round((v[1] - plant_before.get(k, v)[1]) / 1e6, 1)]
                for k, v in threads.items()
            }
            plant_before = threads
        rows.append(row)
        before, host_before = now, host_now
    print(f"mean idle: {sum(idle) / len(idle):.1f} % of a core (of {100 * cores}); kernel share {sum(kernel) / len(kernel):.1f} %")
    for r, v in sorted(acc.items(), key=lambda kv: -sum(x for x, _ in kv[1])):
        mean, n = sum(x for x, _ in v) / len(v), max(c for _, c in v)
        print(f"{r:12s} {mean:7.1f} % of a core over {n} processes ({mean / max(n, 1):.2f} each)")
    if out:
        with open(out, "w") as f:
            json.dump(rows, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
