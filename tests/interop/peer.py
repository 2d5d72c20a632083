#!/usr/bin/env python3
"""A real ROS 2 peer for convoy's interoperability tests, written with rclpy.

Each subcommand plays one part a ROS user plays against a running convoy,
checks what it sees, prints a JSON summary on stdout, and exits non-zero with
a message when a check fails. The Rust tests in tests/ros_interop.rs start the
convoy processes and run this script with the Kilted or Jazzy venv's python.
"""

import argparse
import json
import math
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)


def fail(msg, **details):
    print(json.dumps({"ok": False, "error": msg, **details}, default=str))
    sys.exit(1)


def check(cond, msg, **details):
    if not cond:
        fail(msg, **details)


def yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def stamp_s(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class Odoms:
    """Keeps every odometry message of robots 0..n-1."""

    def __init__(self, node, n):
        self.msgs = {i: [] for i in range(n)}
        # When each message was taken, on this process's monotonic clock.
        self.taken = {i: [] for i in range(n)}
        for i in range(n):
            node.create_subscription(Odometry, f"/robot{i}/odom", lambda m, i=i: self.take(i, m), QOS)

    def take(self, i, m):
        self.msgs[i].append(m)
        self.taken[i].append(time.monotonic())

    def clear(self):
        for i in self.msgs:
            self.msgs[i].clear()
            self.taken[i].clear()

    def delivery(self, i, since, until):
        """How robot i's odometry came in over [since, until]: enough to tell
        a stream that stalled and came back (long gaps between takes, stamps
        one step apart) from one whose samples were lost (gaps in the stamps)."""
        msgs, taken = self.msgs[i], self.taken[i]
        takes = [since] + taken + [until]
        stamps = [stamp_s(m) for m in msgs]
        return {
            "messages": len(msgs),
            "longest_silence_s": round(max(b - a for a, b in zip(takes, takes[1:])), 3),
            "first_taken_after_s": round(taken[0] - since, 3) if taken else None,
            "stamps_span_s": round(stamps[-1] - stamps[0], 3) if stamps else None,
            "largest_stamp_step_s": round(max((b - a for a, b in zip(stamps, stamps[1:])), default=0.0), 3),
        }

    def latest(self, i):
        return self.msgs[i][-1] if self.msgs[i] else None


def spin_for(node, secs, every=None):
    end = time.monotonic() + secs
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.005)
        if every:
            every()


def wait_for(node, cond, secs, what):
    end = time.monotonic() + secs
    while time.monotonic() < end:
        if cond():
            return
        rclpy.spin_once(node, timeout_sec=0.05)
    fail(f"timed out after {secs} s waiting for {what}")


def call(node, client, request, what):
    check(client.wait_for_service(timeout_sec=10.0), f"service for {what} not available")
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
    check(future.done() and future.result() is not None, f"no answer to {what}")
    return future.result()


# --- observe: odometry and graph -------------------------------------------------


def observe(node, a):
    odoms = Odoms(node, a.robots)
    wait_for(node, lambda: all(odoms.msgs[i] for i in range(a.robots)), 20.0, "odometry of every robot")
    odoms.clear()
    since = time.monotonic()
    spin_for(node, a.secs)
    until = time.monotonic()
    delivery = {i: odoms.delivery(i, since, until) for i in range(a.robots)}
    summary = {}
    for i in range(a.robots):
        msgs = odoms.msgs[i]
        check(len(msgs) >= a.min_messages, f"robot {i}: {len(msgs)} odometry messages in {a.secs} s", robot=i,
              delivery=delivery)
        check(all(m.header.frame_id == "odom" for m in msgs), f"robot {i}: frame_id is not odom")
        check(all(m.child_frame_id == f"robot{i}/base_link" for m in msgs), f"robot {i}: wrong child_frame_id")
        worst, worst_pair = 0.0, None
        # A sample's twist is the velocity over the one step that ends at its stamp, so
        # only two samples one step apart can be checked against it: where this
        # observer missed a sample (best effort, a busy host), the speed may have
        # changed over the step it did not see.
        steps = sorted(stamp_s(cur) - stamp_s(prev) for prev, cur in zip(msgs, msgs[1:]))
        period = steps[len(steps) // 2] if steps else 0.0
        one_step = 0
        for prev, cur in zip(msgs, msgs[1:]):
            dt = stamp_s(cur) - stamp_s(prev)
            check(dt > 0, f"robot {i}: stamps do not increase")
            if dt > 1.5 * period:
                continue
            one_step += 1
            v = cur.twist.twist.linear.x
            # The chord of the step's arc points along the mean heading.
            turn = wrap(yaw(cur.pose.pose.orientation) - yaw(prev.pose.pose.orientation))
            heading = yaw(prev.pose.pose.orientation) + 0.5 * turn
            dx = cur.pose.pose.position.x - prev.pose.pose.position.x
            dy = cur.pose.pose.position.y - prev.pose.pose.position.y
            # The motion agrees with the reported twist: displacement = v dt along the heading.
            err = math.hypot(dx - v * dt * math.cos(heading), dy - v * dt * math.sin(heading))
            rel = err / max(abs(v) * dt, 1e-3)
            if rel > worst:
                worst, worst_pair = rel, [(stamp_s(m), m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x) for m in (prev, cur)]
        check(worst < 0.05, f"robot {i}: displacement disagrees with twist by {worst:.3f} of v dt", pair=worst_pair)
        check(one_step >= 0.8 * (len(msgs) - 1), f"robot {i}: only {one_step} of {len(msgs) - 1} samples one step apart")
        summary[i] = {"messages": len(msgs), "one_step_pairs": one_step, "worst_relative_motion_error": worst}
    if a.circle_radius:
        c = (a.center_x, a.center_y)
        radii = [math.hypot(m.pose.pose.position.x - c[0], m.pose.pose.position.y - c[1]) for m in odoms.msgs[0]]
        check(all(abs(r - a.circle_radius) < 0.01 * a.circle_radius for r in radii), "robot 0 is off its circle", radii=radii[:5])

    expected_nodes = set(a.nodes.split(","))
    def graph_ok():
        names = {n for n, ns in node.get_node_names_and_namespaces() if ns == "/"}
        return expected_nodes <= names
    wait_for(node, graph_ok, 20.0, f"nodes {sorted(expected_nodes)} in the graph")
    topics = dict(node.get_topic_names_and_types())
    for i in range(a.robots):
        check(topics.get(f"/robot{i}/odom") == ["nav_msgs/msg/Odometry"], f"/robot{i}/odom type", types=topics.get(f"/robot{i}/odom"))
        check(topics.get(f"/robot{i}/cmd_vel") == ["geometry_msgs/msg/Twist"], f"/robot{i}/cmd_vel type", types=topics.get(f"/robot{i}/cmd_vel"))
    print(json.dumps({"ok": True, "robots": summary, "nodes": sorted(n for n, _ in node.get_node_names_and_namespaces())}))


# --- teleop: drive an external leader ------------------------------------------


def teleop(node, a):
    pub = node.create_publisher(Twist, "/robot0/cmd_vel", QOS)
    odoms = Odoms(node, a.robots)
    wait_for(node, lambda: all(odoms.msgs[i] for i in range(a.robots)), 20.0, "odometry of every robot")
    start_pose = odoms.latest(0).pose.pose.position
    t0 = time.monotonic()
    worst = [0.0] * a.robots
    last_pub = 0.0
    while (t := time.monotonic() - t0) < a.secs:
        if t - last_pub >= 0.02:
            last_pub = t
            cmd = Twist()
            cmd.linear.x = a.v
            cmd.angular.z = a.omega if t < a.secs / 2 else -a.omega
            pub.publish(cmd)
        rclpy.spin_once(node, timeout_sec=0.002)
        if t > a.transient:
            for i in range(1, a.robots):
                lead, me = odoms.latest(i - 1), odoms.latest(i)
                if stamp_s(lead) == stamp_s(me):
                    r = math.hypot(lead.pose.pose.position.x - me.pose.pose.position.x,
                                   lead.pose.pose.position.y - me.pose.pose.position.y)
                    worst[i] = max(worst[i], abs(r - a.spacing))
    pub.publish(Twist())
    end_pose = odoms.latest(0).pose.pose.position
    moved = math.hypot(end_pose.x - start_pose.x, end_pose.y - start_pose.y)
    check(moved > 0.5 * a.v * a.secs * 0.8, f"the leader moved only {moved:.2f} m")
    check(max(worst) < a.tolerance, f"spacing error {max(worst):.4f} m over tolerance {a.tolerance} m", worst=worst)
    print(json.dumps({"ok": True, "leader_moved_m": moved, "worst_spacing_error_m": worst}))


# --- params: read and set a follower's parameter -------------------------------


def params(node, a):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters

    get = node.create_client(GetParameters, f"/{a.node}/get_parameters")
    put = node.create_client(SetParameters, f"/{a.node}/set_parameters")
    lst = node.create_client(ListParameters, f"/{a.node}/list_parameters")
    names = call(node, lst, ListParameters.Request(), "list_parameters").result.names
    for n in ("law", "alpha_rad", "k", "spacing_m", "k_theta_per_s", "k_r_per_s", "filter_enabled"):
        check(n in names, f"parameter {n} not listed", names=list(names))
    values = call(node, get, GetParameters.Request(names=["law", "alpha_rad"]), "get_parameters").values
    check(values[0].string_value == "deviated_pursuit", "law", got=values[0].string_value)
    before_alpha = values[1].double_value

    odoms = Odoms(node, a.robot + 1)

    def mean_offset(secs):
        # delta = theta_follower - sigma: the deviated pursuit holds it at alpha.
        samples = []
        end = time.monotonic() + secs
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
            lead, me = odoms.latest(a.robot - 1), odoms.latest(a.robot)
            if lead is None or me is None:
                continue
            sigma = math.atan2(lead.pose.pose.position.y - me.pose.pose.position.y,
                               lead.pose.pose.position.x - me.pose.pose.position.x)
            samples.append(wrap(yaw(me.pose.pose.orientation) - sigma))
        check(samples, "no odometry")
        return sum(samples) / len(samples)

    wait_for(node, lambda: odoms.latest(a.robot) is not None, 20.0, "odometry")
    spin_for(node, 1.0)
    offset_before = mean_offset(1.0)
    check(abs(offset_before - before_alpha) < 0.02, f"offset {offset_before:.4f} before the change is not alpha {before_alpha}")

    def set_alpha(v):
        p = Parameter(name="alpha_rad", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v))
        return call(node, put, SetParameters.Request(parameters=[p]), "set_parameters").results[0]

    res = set_alpha(a.alpha)
    check(res.successful, f"setting alpha_rad = {a.alpha} refused: {res.reason}")
    spin_for(node, a.settle)
    offset_after = mean_offset(1.0)
    check(abs(offset_after - a.alpha) < 0.02, f"after the change the offset is {offset_after:.4f}, not {a.alpha}")
    bad = set_alpha(0.5)
    check(not bad.successful, "alpha_rad = 0.5 was accepted")
    check("alpha_rad" in bad.reason and "0.17453" in bad.reason, f"the refusal does not say why: {bad.reason!r}")
    now = call(node, get, GetParameters.Request(names=["alpha_rad"]), "get_parameters").values[0].double_value
    check(abs(now - a.alpha) < 1e-12, f"a refused value changed alpha_rad to {now}")
    out = {"ok": True, "offset_before_rad": offset_before, "offset_after_rad": offset_after, "refusal": bad.reason}
    if a.headway is not None:
        # Switch the follower to a time headway live: its range to its leader
        # settles at d + h v, v its own speed; then back to constant distance.
        def set_param(name, value):
            if isinstance(value, str):
                pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
            else:
                pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
            req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
            return call(node, put, req, "set_parameters").results[0]

        refused = set_param("headway_secs", -0.5)
        check(not refused.successful and "headway_secs" in refused.reason,
              f"headway_secs = -0.5 was not refused with a reason: {refused.reason!r}")
        for name, value in (("headway_secs", a.headway), ("spacing_policy", "time_headway")):
            res = set_param(name, value)
            check(res.successful, f"setting {name} = {value} refused: {res.reason}")
        spacing = call(node, get, GetParameters.Request(names=["spacing_m"]), "get_parameters").values[0].double_value
        spin_for(node, a.settle)
        ranges, speeds = [], []
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
            lead, me = odoms.latest(a.robot - 1), odoms.latest(a.robot)
            ranges.append(math.hypot(lead.pose.pose.position.x - me.pose.pose.position.x,
                                     lead.pose.pose.position.y - me.pose.pose.position.y))
            speeds.append(me.twist.twist.linear.x)
        r, v = sum(ranges) / len(ranges), sum(speeds) / len(speeds)
        want = spacing + a.headway * v
        check(abs(r - want) < 0.02, f"under a headway of {a.headway} s the range is {r:.4f} m, not d + h v = {want:.4f} m")
        res = set_param("spacing_policy", "constant_distance")
        check(res.successful, f"back to constant_distance refused: {res.reason}")
        out.update(headway_range_m=r, headway_want_m=want, headway_refusal=refused.reason)
    print(json.dumps(out))


# --- fake-plant: make a follower's leader go stale ------------------------------


def fake_plant(node, a):
    """Plays the plant for robots 0 and 1: R0 drives straight at 0.5 m/s, R1
    integrates the follower's cmd_vel. R0's odometry is withheld for a while."""
    pubs = [node.create_publisher(Odometry, f"/robot{i}/odom", QOS) for i in range(2)]
    cmds = []
    node.create_subscription(Twist, "/robot1/cmd_vel", lambda m: cmds.append((time.monotonic(), m.linear.x, m.angular.z)), QOS)
    state = [[0.0, 0.0, 0.0, 0.5, 0.0], [-a.spacing, 0.0, 0.0, 0.0, 0.0]]  # x, y, theta, v, omega
    dt = 0.02

    def publish(i, bad=False):
        x, y, th, v, w = state[i]
        m = Odometry()
        now = node.get_clock().now().to_msg()
        m.header.stamp = now
        m.header.frame_id = "odom"
        m.child_frame_id = f"robot{i}/base_link"
        m.pose.pose.position.x = float("nan") if bad else x
        m.pose.pose.position.y = y
        m.pose.pose.orientation.z = math.sin(th / 2)
        m.pose.pose.orientation.w = math.cos(th / 2)
        m.twist.twist.linear.x = v
        m.twist.twist.angular.z = w
        pubs[i].publish(m)

    wait_for(node, lambda: all(p.get_subscription_count() > 0 for p in pubs), 20.0, "the follower's subscriptions")
    t0 = time.monotonic()
    next_tick = t0
    phases = {"fresh": (0.0, a.withhold_at), "stale": (a.withhold_at, a.withhold_at + a.withhold_for),
              "back": (a.withhold_at + a.withhold_for, a.withhold_at + a.withhold_for + 3.0)}
    end = phases["back"][1]
    nan_sent = False
    while time.monotonic() - t0 < end:
        rclpy.spin_once(node, timeout_sec=0.002)
        if time.monotonic() < next_tick:
            continue
        next_tick += dt
        t = time.monotonic() - t0
        if cmds:
            state[1][3], state[1][4] = cmds[-1][1], cmds[-1][2]
        for s in state:
            s[0] += s[3] * dt * math.cos(s[2])
            s[1] += s[3] * dt * math.sin(s[2])
            s[2] += s[4] * dt
        withheld = phases["stale"][0] <= t < phases["stale"][1]
        if not withheld:
            # One non-finite sample right after the leader returns: ignored.
            bad = t >= phases["back"][0] and not nan_sent
            nan_sent = nan_sent or bad
            publish(0, bad=bad)
        publish(1)

    def in_phase(name, settle):
        lo, hi = phases[name]
        return [c for c in cmds if t0 + lo + settle <= c[0] < t0 + hi]

    fresh, stale, back = in_phase("fresh", 2.0), in_phase("stale", a.stale_timeout + 0.2), in_phase("back", 1.0)
    check(fresh and all(c[1] > 0.3 for c in fresh), "following a fresh leader, v should be near 0.5", sample=fresh[-3:])
    check(stale and all(c[1] == 0.0 and c[2] == 0.0 for c in stale), "a stale leader must give zero commands", sample=stale[:3])
    check(back and all(c[1] > 0.2 for c in back), "after the leader returns the follower must move again", sample=back[:3])
    check(all(math.isfinite(c[1]) and math.isfinite(c[2]) for c in cmds), "a command was not finite")
    print(json.dumps({"ok": True, "commands": len(cmds), "fresh_v": fresh[-1][1], "stale_commands": len(stale), "back_v": back[-1][1]}))


# --- nan-cmd: a NaN command never reaches a robot; reset restores the convoy ---


def nan_cmd(node, a):
    from std_srvs.srv import Empty

    pub = node.create_publisher(Twist, "/robot1/cmd_vel", QOS)
    odoms = Odoms(node, 2)
    wait_for(node, lambda: odoms.latest(1) is not None and pub.get_subscription_count() > 0, 20.0, "the plant")
    x0 = odoms.latest(1).pose.pose.position.x

    def drive(v, secs):
        end = time.monotonic() + secs
        while time.monotonic() < end:
            m = Twist()
            m.linear.x = v
            pub.publish(m)
            spin_for(node, 0.02)

    drive(0.5, 1.0)
    x1 = odoms.latest(1).pose.pose.position.x
    check(x1 - x0 > 0.3, f"robot 1 did not move under a valid command ({x1 - x0:.3f} m)")
    drive(float("nan"), 1.0)
    m = Twist()
    m.angular.z = float("inf")
    pub.publish(m)
    spin_for(node, 0.3)
    for i in range(2):
        for o in odoms.msgs[i]:
            p = o.pose.pose
            vals = [p.position.x, p.position.y, p.orientation.z, p.orientation.w, o.twist.twist.linear.x, o.twist.twist.angular.z]
            check(all(math.isfinite(v) for v in vals), f"robot {i}: non-finite odometry after NaN commands")
    call(node, node.create_client(Empty, "/reset"), Empty.Request(), "/reset")
    spin_for(node, 0.5)
    x_reset = odoms.latest(1).pose.pose.position.x
    check(abs(x_reset - a.reset_x) < 1e-6, f"after /reset robot 1 is at x = {x_reset}, not {a.reset_x}")
    print(json.dumps({"ok": True, "moved_m": x1 - x0, "x_after_reset": x_reset}))


# --- clock: a convoy on simulated time --------------------------------------------


def clock(node, a):
    from rosgraph_msgs.msg import Clock

    clocks, odoms = [], Odoms(node, 2)
    # /clock is best effort, keep-last 1, as ROS 2's clock QoS (rclcpp::ClockQoS) is.
    clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec + m.clock.nanosec * 1e-9), clock_qos)
    wait_for(node, lambda: clocks and odoms.latest(1) is not None, 20.0, "/clock and odometry")
    clocks.clear()
    spin_for(node, a.secs)
    # A best-effort, keep-last-1 reader may lose any sample it is slow to take (on
    # 2026-12-21 this one took 110 of some 300 in 3 s, a busy machine), so its count
    # says how fast rclpy read, not how often the plant published. What the plant
    # guarantees is checked instead: /clock increases, in whole steps of the plant's
    # period, and covers the time that went by (published throughout, at 1x).
    check(len(clocks) >= a.min_messages, f"{len(clocks)} /clock messages in {a.secs} s")
    check(all(b > c for c, b in zip(clocks, clocks[1:])), "/clock does not increase")
    steps = [(b - c) / a.period for c, b in zip(clocks, clocks[1:])]
    check(all(abs(s - round(s)) < 1e-3 for s in steps), f"/clock moves off the {a.period} s steps: {steps[:20]}")
    covered = clocks[-1] - clocks[0]
    check(covered >= 0.6 * a.secs, f"/clock covered {covered:.3f} s of {a.secs} s")
    check(clocks[-1] < 1000.0, f"/clock = {clocks[-1]} s is not simulated time from 0")
    stamp = stamp_s(odoms.latest(1))
    check(abs(stamp - clocks[-1]) < 0.2, f"odometry stamped {stamp} s while /clock is {clocks[-1]} s")
    print(json.dumps({"ok": True, "clock_messages": len(clocks), "clock_s": clocks[-1], "odom_stamp_s": stamp}))


# --- record: write every odometry sample for the Rust side to analyse ------------


def record(node, a):
    odoms = Odoms(node, a.robots)
    t0 = time.monotonic()
    spin_for(node, a.secs)
    with open(a.out, "w") as f:
        f.write("stamp,robot,x,y,theta,v,omega\n")
        for i, msgs in odoms.msgs.items():
            for m in msgs:
                p = m.pose.pose
                f.write(f"{stamp_s(m):.9f},{i},{p.position.x},{p.position.y},{yaw(p.orientation)},"
                        f"{m.twist.twist.linear.x},{m.twist.twist.angular.z}\n")
    print(json.dumps({"ok": True, "samples": sum(len(v) for v in odoms.msgs.values()), "secs": time.monotonic() - t0}))


def diagnostics(node, a):
    """Listens to /diagnostics for --secs (as rqt_robot_monitor would) and prints the
    latest status of each name, with its values, and how many arrays each name came in."""
    from diagnostic_msgs.msg import DiagnosticArray

    latest, counts = {}, {}

    def take(m):
        for s in m.status:
            latest[s.name] = {"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
                              "message": s.message, "hardware_id": s.hardware_id,
                              "values": {kv.key: kv.value for kv in s.values},
                              "stamp_s": stamp_s(m)}
            counts[s.name] = counts.get(s.name, 0) + 1

    node.create_subscription(DiagnosticArray, "/diagnostics", take, QOS)
    spin_for(node, a.secs)
    check(latest, "no /diagnostics in %s s" % a.secs)
    print(json.dumps({"ok": True, "statuses": latest, "counts": counts}))


def reset(node, a):
    """Calls /reset (std_srvs/Empty) once, as `ros2 service call /reset` does, after
    seeing --servers servers of it (one per plant): a request reaches only the servers
    the caller has discovered."""
    from std_srvs.srv import Empty

    client = node.create_client(Empty, "/reset")
    wait_for(node, lambda: node.count_services("/reset") >= a.servers, 20.0, f"{a.servers} /reset servers")
    spin_for(node, 0.5)  # let the request writer match every server's reader
    call(node, client, Empty.Request(), "/reset")
    print(json.dumps({"ok": True, "servers": node.count_services("/reset")}))


def count_pub(node, a):
    """Publishes Twist k (linear.x = k, angular.z = k / 1000) at --rate once a subscriber
    is matched, writing "k,epoch_secs" to --out as each one goes, until --secs pass or a
    signal stops it."""
    pub = node.create_publisher(Twist, a.topic, QOS)
    wait_for(node, lambda: pub.get_subscription_count() > 0, 30.0, f"a subscriber on {a.topic}")
    time.sleep(0.5)  # let the reliable match settle both ways
    k = 0
    period = 1.0 / a.rate
    end = time.monotonic() + a.secs
    with open(a.out, "w") as out:
        try:
            next_at = time.monotonic()
            while time.monotonic() < end:
                msg = Twist()
                msg.linear.x = float(k)
                msg.angular.z = k / 1000.0
                pub.publish(msg)
                out.write(f"{k},{time.time():.6f}\n")
                out.flush()
                k += 1
                next_at += period
                rclpy.spin_once(node, timeout_sec=max(0.0, next_at - time.monotonic()))
        except KeyboardInterrupt:
            pass
    print(json.dumps({"ok": True, "published": k}))


def count_sub(node, a):
    """Receives Twist messages on --topic until --expect arrive or --secs pass, and prints
    their linear.x values in arrival order."""
    got = []
    node.create_subscription(Twist, a.topic, lambda m: got.append(m.linear.x), QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST))
    print("subscribed", file=sys.stderr, flush=True)
    end = time.monotonic() + a.secs
    while len(got) < a.expect and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    spin_for(node, 0.5)
    print(json.dumps({"ok": True, "values": got}))


def replay_watch(node, a):
    """Watches a replay: /clock, and Odometry on --topic and on --unmapped (which should stay
    silent), from the first message until --idle seconds pass without one, or --secs in all;
    prints the clock values and the odometry stamps received, in order."""
    from rosgraph_msgs.msg import Clock

    clocks, stamps, unmapped = [], [], []
    best_effort = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
    last = [None]

    def heard(store, value):
        store.append(value)
        last[0] = time.monotonic()

    node.create_subscription(Clock, "/clock", lambda m: heard(clocks, m.clock.sec + m.clock.nanosec * 1e-9), clock_qos)
    node.create_subscription(Odometry, a.topic, lambda m: heard(stamps, stamp_s(m)), best_effort)
    node.create_subscription(Odometry, a.unmapped, lambda m: heard(unmapped, stamp_s(m)), best_effort)
    print("subscribed", file=sys.stderr, flush=True)
    end = time.monotonic() + a.secs
    while time.monotonic() < end and (last[0] is None or time.monotonic() - last[0] < a.idle):
        rclpy.spin_once(node, timeout_sec=0.01)
    print(json.dumps({"ok": True, "clock": clocks, "stamps": stamps, "unmapped": len(unmapped)}))


def intrude(node, a):
    """Publishes Twist(v = 0, omega = --omega) on /robot{--robot}/cmd_vel at --rate for
    --secs, without waiting for anyone, and counts the odometry of that robot it
    receives: against a secured convoy it should drive nothing and read nothing."""
    pub = node.create_publisher(Twist, f"/robot{a.robot}/cmd_vel", QOS)
    odom = []
    node.create_subscription(Odometry, f"/robot{a.robot}/odom", odom.append, QOS)
    msg = Twist()
    msg.angular.z = a.omega
    k = 0
    period = 1.0 / a.rate
    end = time.monotonic() + a.secs
    next_at = time.monotonic()
    while time.monotonic() < end:
        pub.publish(msg)
        k += 1
        next_at += period
        rclpy.spin_once(node, timeout_sec=max(0.0, next_at - time.monotonic()))
    print(json.dumps({"ok": True, "published": k, "odom_received": len(odom),
                      "cmd_vel_subscribers": pub.get_subscription_count()}))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("observe")
    p.add_argument("--robots", type=int, required=True)
    p.add_argument("--secs", type=float, default=3.0)
    p.add_argument("--min-messages", type=int, default=100)
    p.add_argument("--nodes", required=True)
    p.add_argument("--circle-radius", type=float, default=0.0)
    p.add_argument("--center-x", type=float, default=0.0)
    p.add_argument("--center-y", type=float, default=0.0)
    p = sub.add_parser("teleop")
    p.add_argument("--robots", type=int, required=True)
    p.add_argument("--secs", type=float, default=10.0)
    p.add_argument("--v", type=float, default=0.6)
    p.add_argument("--omega", type=float, default=0.3)
    p.add_argument("--spacing", type=float, required=True)
    p.add_argument("--transient", type=float, default=3.0)
    p.add_argument("--tolerance", type=float, required=True)
    p = sub.add_parser("params")
    p.add_argument("--node", required=True)
    p.add_argument("--robot", type=int, required=True)
    p.add_argument("--alpha", type=float, required=True)
    p.add_argument("--settle", type=float, default=6.0)
    p.add_argument("--headway", type=float, default=None, help="params: also switch to this time headway, s")
    p = sub.add_parser("fake-plant")
    p.add_argument("--spacing", type=float, required=True)
    p.add_argument("--withhold-at", type=float, default=4.0)
    p.add_argument("--withhold-for", type=float, default=2.0)
    p.add_argument("--stale-timeout", type=float, default=0.3)
    p = sub.add_parser("nan-cmd")
    p.add_argument("--reset-x", type=float, required=True)
    p = sub.add_parser("clock")
    p.add_argument("--secs", type=float, default=3.0)
    p.add_argument("--min-messages", type=int, default=100)
    p.add_argument("--period", type=float, default=0.01, help="the plant's step, seconds")
    p = sub.add_parser("record")
    p.add_argument("--robots", type=int, required=True)
    p.add_argument("--secs", type=float, required=True)
    p.add_argument("--out", required=True)
    p = sub.add_parser("diagnostics")
    p.add_argument("--secs", type=float, default=3.0)
    p = sub.add_parser("reset")
    p.add_argument("--servers", type=int, default=1)
    p = sub.add_parser("count-pub")
    p.add_argument("--topic", required=True)
    p.add_argument("--secs", type=float, required=True)
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--out", required=True)
    p = sub.add_parser("count-sub")
    p.add_argument("--topic", required=True)
    p.add_argument("--expect", type=int, required=True)
    p.add_argument("--secs", type=float, required=True)
    p = sub.add_parser("replay-watch")
    p.add_argument("--topic", required=True)
    p.add_argument("--unmapped", required=True)
    p.add_argument("--secs", type=float, required=True)
    p.add_argument("--idle", type=float, default=2.0)
    p = sub.add_parser("intrude")
    p.add_argument("--robot", type=int, required=True)
    p.add_argument("--omega", type=float, default=2.0)
    p.add_argument("--rate", type=float, default=300.0)
    p.add_argument("--secs", type=float, required=True)
    a = ap.parse_args()
    rclpy.init()
    node = Node(f"peer_{a.cmd.replace('-', '_')}")
    try:
        {"observe": observe, "teleop": teleop, "params": params, "fake-plant": fake_plant,
         "nan-cmd": nan_cmd, "clock": clock, "record": record,
         "diagnostics": diagnostics, "reset": reset, "count-pub": count_pub, "count-sub": count_sub,
         "intrude": intrude, "replay-watch": replay_watch}[a.cmd](node, a)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
