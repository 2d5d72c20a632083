#!/usr/bin/env python3
"""The rclpy peer of `convoy bench`: the follower a ROS user would otherwise
write in Python. It implements the same control loop as `convoy follower`
with velocity pursuit and the same feedback (k_theta = k_r = 1/s):

    v = v_l cos(delta_l) + k_r (r - d)
    w = sigma' + k_theta wrap(sigma - theta),  sigma' = (v_l sin delta_l - v sin delta_f) / r

computed on every sample of its own odometry, with both robots predicted from
their stamps to now along their arcs, zero when the leader's odometry is older
than 0.3 s. It publishes /robotI/cmd_vel and, for the benchmark's probe, echoes
each command its law computed on /robotI/cmd_vel_stamped, stamped with the
odometry sample it answers (a zero command while it waits echoes nothing).

QoS: with `--qos convoy` (what `convoy bench` calls "rclpy") it subscribes as
convoy's followers do, best effort keep-last 10, and publishes reliable
keep-last 10 (the echo best effort, as convoy's follower sends it); with
`--qos defaults` it uses rclpy's default profile (reliable, keep-last 10) for
its subscriptions too.

With `--sched batch` (as `convoy bench` starts it, like convoy's followers)
its threads run under SCHED_BATCH, set before rclpy starts any of them.
"""

import argparse
import math
import os

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry

PUBLISH = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
# The echo only the bench's probe reads (best effort), as convoy's follower publishes it.
ECHO = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)
SUBSCRIBE = {
    "convoy": QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST),
    "defaults": PUBLISH,
}
K_THETA, K_R, STALE_S = 1.0, 1.0, 0.3


def wrap(a):
    return math.atan2(math.sin(a), math.cos(a))


def state(m):
    q = m.pose.pose.orientation
    th = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    t = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    return t, m.pose.pose.position.x, m.pose.pose.position.y, th, m.twist.twist.linear.x, m.twist.twist.angular.z


def ahead(s, now):
    t, x, y, th, v, w = s
    dt = max(now - t, 0.0)
    if abs(w * dt) < 1e-6:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th + w * dt
    r = v / w
    return x + r * (math.sin(th + w * dt) - math.sin(th)), y + r * (math.cos(th) - math.cos(th + w * dt)), th + w * dt


class Follower(Node):
    def __init__(self, robot, spacing, qos):
        super().__init__(f"follower_{robot}")
        self.d = spacing
        self.leader = None
        self.cmd = self.create_publisher(Twist, f"/robot{robot}/cmd_vel", PUBLISH)
        self.stamped = self.create_publisher(TwistStamped, f"/robot{robot}/cmd_vel_stamped", ECHO)
        self.create_subscription(Odometry, f"/robot{robot - 1}/odom", self.on_leader, SUBSCRIBE[qos])
        self.create_subscription(Odometry, f"/robot{robot}/odom", self.on_own, SUBSCRIBE[qos])

    def on_leader(self, m):
        s = state(m)
        if all(math.isfinite(v) for v in s) and (self.leader is None or s[0] >= self.leader[0]):
            self.leader = s

    def on_own(self, m):
        me = state(m)
        if not all(math.isfinite(v) for v in me):
            return
        now = self.get_clock().now().nanoseconds * 1e-9
        out = Twist()
        computed = False
        if self.leader is not None and now - self.leader[0] <= STALE_S:
            lx, ly, lth = ahead(self.leader, now)
            x, y, th = ahead(me, now)
            vl = self.leader[4]
            r = math.hypot(lx - x, ly - y)
            if r > 1e-6:
                sigma = math.atan2(ly - y, lx - x)
                dl, df = wrap(lth - sigma), wrap(th - sigma)
                v = vl * math.cos(dl) + K_R * (r - self.d)
                sigma_dot = (vl * math.sin(dl) - v * math.sin(df)) / r
                out.linear.x = v
                out.angular.z = sigma_dot + K_THETA * wrap(-df)
                computed = True
        self.cmd.publish(out)
        if not computed:
            return
        echo = TwistStamped()
        echo.header = m.header
        echo.twist = out
        self.stamped.publish(echo)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--robot", type=int, required=True)
    ap.add_argument("--spacing", type=float, required=True)
    ap.add_argument("--qos", choices=sorted(SUBSCRIBE), default="convoy")
    ap.add_argument("--sched", choices=["batch", "other"])
    a = ap.parse_args()
    if a.sched:
        # The calling thread's policy; the threads started after it inherit it.
        policy = os.SCHED_BATCH if a.sched == "batch" else os.SCHED_OTHER
        os.sched_setscheduler(0, policy, os.sched_param(0))
    rclpy.init()
    node = Follower(a.robot, a.spacing, a.qos)
    # Like convoy's own nodes: stop when the benchmark that started us is gone.
    parent = os.environ.get("CONVOY_LAUNCH_PID")
    if parent:
        node.create_timer(0.25, lambda: os.getppid() != int(parent) and rclpy.try_shutdown())
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
