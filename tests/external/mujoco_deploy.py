"""`simtwin deploy` against a Baxter that MuJoCo plays over ROS 1 (not part of `cargo test`).

The robot is a ROS node written apart from the project's solver: MuJoCo (its own contact model,
soft constraints, implicitfast integrator at 1 ms) drives the project's Baxter and cabinet assets
(the scene of `benches/mujoco/`), with the cabinet displaced along the approach axis, sideways
(`--across-cm`) and turned about its base (`--yaw-deg`) by offsets the twin is not told. The node speaks Baxter's topics with ROS's MD5 sums (message classes that Debian's
genpy generates from the crate's `msg/`) and behaves as Baxter's SDK describes it:

- position-mode joint commands, refused unless every name is one of the arm's;
- the speed ratio (`set_speed_ratio`): each joint's target moves toward the command at most at that
  share of the joint's speed limit; the command timeout (`joint_command_timeout`): without a command for
  that long the arm holds where it is;
- MuJoCo's position servos (kp, kv per joint, effort limits) over its gravity compensation;
- joint states without the gripper's finger joints (a real Baxter names none); the gripper on
  `/robot/end_effector/right_gripper/state` (position in percent, gripping, missed), at 20 Hz;
- the endpoint wrench as Baxter estimates it, from the joint torques its gravity model does not
  explain (the servo's own inertial and damping terms included), in the base frame, with a standing
  bias and Baxter's noise.

The harness starts a master on a free loopback port, runs one node and one `simtwin deploy` per
case (offset, with and without the Twin module), and prints the drawer's opening as MuJoCo measured it.

    python3 -m venv ~/venv-mj && ~/venv-mj/bin/pip install mujoco rosbags numpy
    apt-get install python3-rospy python3-rosmaster python3-genpy      # Debian's ROS 1
    cargo build --release
    ~/venv-mj/bin/python tests/external/mujoco_deploy.py --twin RUN/twin                 # the demonstration
    ~/venv-mj/bin/python tests/external/mujoco_deploy.py --run RUN --offsets-cm -6,0,6  # a learned policy

A case succeeds when deploy ends without a safety stop and MuJoCo's drawer opened at least 0.3 m.
"""

import argparse
import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

import mujoco
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import mujoco_diagnose as md  # noqa: E402

bc = md.bc
ROOT = md.ROOT
BIN = os.environ.get("SIMTWIN", md.BIN)
RATE = 100.0
SUBSTEPS = int(round(1.0 / (RATE * md.DT)))
NOISE = {"position": 0.0005, "velocity": 0.005, "effort": 0.05, "wrench": 0.3, "gripper": 0.5}
# Baxter's joint speed limits (rad/s), arm order.
SPEED_LIMIT = [1.5, 1.5, 1.5, 1.5, 4.0, 4.0, 4.0]
SUCCESS_OPENING = 0.3
# Joints a real Baxter reports beside the arm's (held still here).
OTHER_JOINTS = ["head_pan", "left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2", "torso_t0"]


# ------------------------------------------------------------------------------------------------
# The stand-in's gripper, sensor and handle (one member of the family in deploy_family.py).
# ------------------------------------------------------------------------------------------------
MEMBER_DEFAULTS = {
    # "friction": MuJoCo's pads hold the bar by friction (no-slip pass `noslip` iterations, pad
    # friction `pad_friction`); "radius": the pads pass through the bar, and the gripper holds it only
    # if it closes with the bar's axis within `grasp_radius` (m) of the point between the pads.
    "grasp": "friction", "grasp_radius": 0.015, "noslip": 10, "pad_friction": 1.0,
    # Baxter's estimate: a standing bias drawn in +-force_bias (N) per axis and white noise (N).
    "force_bias": 3.0, "wrench_noise": NOISE["wrench"],
    # The real handle's radius times this (the model's is 10.8 mm).
    "handle_scale": 1.0,
}


def build_member(offset, member, across=0.0, yaw=0.0, hidden=None):
    """The scene with the cabinet `offset` along the approach axis, `across` sideways (m) and turned by
    `yaw` (rad) about its base, the member's gripper and handle, and the robot's `hidden` effects
    (`mujoco_diagnose.CASES`' form; the delay and the encoder offset act in the node's loop)."""
    os.environ["NOSLIP"] = str(member["noslip"])
    compile_xml = mujoco.MjModel.from_xml_string

    def edited(xml, *a, **k):
        import xml.etree.ElementTree as ET
        root = ET.fromstring(xml)
        for g in root.iter("geom"):
            if g.get("name") == bc.HANDLE_GEOM:
                size = [float(v) for v in g.get("size").split()]
                size[0] *= member["handle_scale"]
                g.set("size", " ".join(repr(v) for v in size))
        contact = root.find("contact")
        for pair in list(contact):
            pads = pair.get("geom1") in ("l_finger_pad", "r_finger_pad")
            if pads:
                f = member["pad_friction"]
                pair.set("friction", f"{f!r} {f!r} 0.005 0.0001 0.0001")
            if member["grasp"] == "radius" and pads and pair.get("geom2") == bc.HANDLE_GEOM:
                contact.remove(pair)
        if member["grasp"] == "radius":
            ET.SubElement(root.find("equality"), "connect", name="grasp", body1=bc.ENDPOINT_LINK, body2=bc.HANDLE_LINK,
                          anchor="0 0 0", active="false")
        return compile_xml(ET.tostring(root, encoding="unicode"), *a, **k)

    mujoco.MjModel.from_xml_string = edited
    try:
        return md.build(dict(hidden or {}, cabinet=(offset, across), cabinet_yaw=yaw))
    finally:
        mujoco.MjModel.from_xml_string = compile_xml


# Where the demonstration's grasp puts the bar: the endpoint 1.5 cm beyond it (`[task.demo] waypoints`).
GRASP_DEPTH = 0.015


class RadiusGrasp:
    """A gripper that holds the bar only within a radius: when a closing command finds the bar's axis
    within `radius` of the point between the pads, the hand and the bar are joined there (MuJoCo's
    connect constraint) and the fingers stop where they are, as on a bar; otherwise they close on air."""

    def __init__(self, m, radius):
        self.m, self.radius = m, radius
        self.eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp")
        self.hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, bc.ENDPOINT_LINK)
        self.bar = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, bc.HANDLE_LINK)
        self.site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "grip_site")
        self.bar_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, bc.HANDLE_GEOM)
        self.lf = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, bc.FINGER_JOINT)
        self.held_at, self.was_closing, self.grasps = None, False, 0

    def update(self, d, closing):
        if not closing:
            d.eq_active[self.eq] = 0
            self.held_at = None
        elif not self.was_closing:
            # The moment the command closes: the bar is within the radius of where the twin's own grasp
            # holds it (the demonstration's grasp waypoint: 1.5 cm short of the gripper's endpoint along
            # its approach axis), or not.
            hand_z = d.xmat[self.hand].reshape(3, 3)[:, 2]
            mid = d.site_xpos[self.site] - GRASP_DEPTH * hand_z
            rel = mid - d.xpos[self.bar]
            axis = d.geom_xmat[self.bar_geom].reshape(3, 3)[:, 2]
            along = float(rel @ axis)
            off_axis = np.linalg.norm(rel - along * axis)
            print(f"stand-in gripper: closing {1000 * off_axis:.1f} mm off the bar's axis, {1000 * along:.1f} mm along it",
                  file=sys.stderr, flush=True)
            if off_axis <= self.radius and abs(along) <= self.m.geom_size[self.bar_geom][1]:
                self.m.eq_data[self.eq][0:3] = d.xmat[self.hand].reshape(3, 3).T @ (mid - d.xpos[self.hand])
                self.m.eq_data[self.eq][3:6] = d.xmat[self.bar].reshape(3, 3).T @ (mid - d.xpos[self.bar])
                d.eq_active[self.eq] = 1
                # The fingers stop on the bar: a little closed from where they are, not at the stop.
                q = d.qpos[self.m.jnt_qposadr[self.lf]]
                lo, hi = self.m.jnt_range[self.lf]
                self.held_at = max(q - 0.15 * (hi - lo), lo + 0.3 * (hi - lo))
                self.grasps += 1
        self.was_closing = closing


# ------------------------------------------------------------------------------------------------
# The node: MuJoCo's Baxter on ROS.
# ------------------------------------------------------------------------------------------------
def node(args):
    sys.path.insert(0, args.msgs)
    # Debian's rospy beside the venv's MuJoCo.
    sys.path.append("/usr/lib/python3/dist-packages")
    import rospy
    from baxter_core_msgs.msg import EndEffectorCommand, EndEffectorState, EndpointState, JointCommand
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    member = dict(MEMBER_DEFAULTS, **json.loads(args.member))
    hidden = json.loads(args.hidden)
    m = build_member(args.offset, member, args.across, args.yaw, hidden)
    d = mujoco.MjData(m)
    lf, rf, drawer, qa, va, site, f_lo, f_hi = md.indices(m)
    grasp = RadiusGrasp(m, member["grasp_radius"]) if member["grasp"] == "radius" else None
    start = json.load(open(args.start))
    d.qpos[qa] = np.array(start["arm"])
    d.qpos[m.jnt_qposadr[lf]], d.qpos[m.jnt_qposadr[rf]] = f_hi, -f_hi
    target = d.qpos[qa].copy()
    d.ctrl[:7], d.ctrl[7] = target, f_hi
    mujoco.mj_forward(m, d)
    base = bc.rpy_to_mat((0.0, 0.0, bc.BAXTER_YAW))
    rng = np.random.default_rng(args.seed)
    bias = rng.uniform(-3.0, 3.0, 3) * member["force_bias"] / 3.0
    wrench_noise = member["wrench_noise"]
    # Hidden in the robot's loop: commands acting `delay` s late, and encoders that read `offset` more
    # than the joint is (the drive closes on the encoder; the joint states report the true angle, as
    # `mujoco_diagnose.simulate` has it). The compensation's gain scales Baxter's gravity model, whose
    # weight the wrench estimate removes.
    delay_ticks = int(round(hidden.get("delay", 0.0) * RATE))
    encoder = np.zeros(7)
    if "offset" in hidden:
        encoder[bc.ARM_JOINTS.index(hidden["offset"][0])] = hidden["offset"][1]
    gcomp = hidden.get("gravcomp", 1.0)
    past = []

    lock = threading.Lock()
    inbox = {"command": None, "at": None, "ratio": 0.3, "timeout": 0.2, "gripper": 100.0, "refused": 0, "commands": 0}

    def on_command(msg):
        with lock:
            if msg.mode != JointCommand.POSITION_MODE or any(n not in bc.ARM_JOINTS for n in msg.names):
                inbox["refused"] += 1
                return
            inbox["command"] = dict(zip(msg.names, msg.command))
            inbox["at"] = time.monotonic()
            inbox["commands"] += 1

    def on_gripper(msg):
        with lock:
            if msg.command == "go":
                inbox["gripper"] = float(json.loads(msg.args or "{}").get("position", inbox["gripper"]))
            elif msg.command == "grip":
                inbox["gripper"] = 0.0
            elif msg.command == "release":
                inbox["gripper"] = 100.0

    def setter(key):
        def f(msg):
            with lock:
                inbox[key] = float(msg.data)
        return f

    rospy.init_node("mujoco_baxter", anonymous=True, disable_signals=True)
    rospy.Subscriber("/robot/limb/right/joint_command", JointCommand, on_command, queue_size=1, tcp_nodelay=True)
    rospy.Subscriber("/robot/end_effector/right_gripper/command", EndEffectorCommand, on_gripper, queue_size=10)
    rospy.Subscriber("/robot/limb/right/set_speed_ratio", Float64, setter("ratio"), queue_size=1)
    rospy.Subscriber("/robot/limb/right/joint_command_timeout", Float64, setter("timeout"), queue_size=1)
    js_pub = rospy.Publisher("/robot/joint_states", JointState, queue_size=10, tcp_nodelay=True)
    ep_pub = rospy.Publisher("/robot/limb/right/endpoint_state", EndpointState, queue_size=10, tcp_nodelay=True)
    g_pub = rospy.Publisher("/robot/end_effector/right_gripper/state", EndEffectorState, queue_size=10)

    stop = {"now": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    held = None
    finger_prev = d.qpos[m.jnt_qposadr[lf]]
    max_opening, k = 0.0, 0
    epoch = time.monotonic()
    ready_written = False
    while not stop["now"]:
        with lock:
            command, at, ratio, timeout = inbox["command"], inbox["at"], inbox["ratio"], inbox["timeout"]
            grip_percent = inbox["gripper"]
        now = time.monotonic()
        if command is not None and now - at <= timeout:
            held = None
            desired = np.array([command.get(n, target[i]) for i, n in enumerate(bc.ARM_JOINTS)])
        else:
            # No command within the timeout: the arm leaves position mode and holds where it is.
            if held is None:
                held = d.qpos[qa].copy() + encoder
            desired = held
        past.append(desired)
        desired = past[max(len(past) - 1 - delay_ticks, 0)]
        del past[:max(len(past) - 1 - delay_ticks, 0)]
        desired = desired - encoder
        rate = max(min(ratio, 1.0), 0.0) * np.array(SPEED_LIMIT) * md.DT
        d.ctrl[7] = f_lo + np.clip(grip_percent, 0.0, 100.0) / 100.0 * (f_hi - f_lo)
        if grasp is not None:
            grasp.update(d, grip_percent < 50.0)
            if grasp.held_at is not None:
                d.ctrl[7] = grasp.held_at
        for _ in range(SUBSTEPS):
            target += np.clip(desired - target, -rate, rate)
            d.ctrl[:7] = target
            mujoco.mj_step(m, d)
        opening = float(d.qpos[m.jnt_qposadr[drawer]])
        max_opening = max(max_opening, opening)

        stamp = rospy.Time.now()
        act = d.actuator_force[:7].copy()
        effort = act + d.qfrc_gravcomp[va]
        w = md.endpoint_wrench(m, d, va, site, d.qfrc_gravcomp[va] / gcomp - effort)
        force = w[:3] + bias + wrench_noise * rng.standard_normal(3)
        torque = w[3:] + 0.1 * wrench_noise * rng.standard_normal(3)
        js = JointState()
        js.header.stamp = stamp
        js.name = bc.ARM_JOINTS + OTHER_JOINTS
        n_other = len(OTHER_JOINTS)
        js.position = list(d.qpos[qa] + NOISE["position"] * rng.standard_normal(7)) + [0.0] * n_other
        js.velocity = list(d.qvel[va] + NOISE["velocity"] * rng.standard_normal(7)) + [0.0] * n_other
        js.effort = list(effort + NOISE["effort"] * rng.standard_normal(7)) + [0.0] * n_other
        js_pub.publish(js)
        ep = EndpointState()
        ep.header.stamp = stamp
        p = base.T @ (d.site_xpos[site] - np.array(bc.BAXTER_POS))
        ep.pose.position.x, ep.pose.position.y, ep.pose.position.z = p
        ep.pose.orientation.w = 1.0
        ep.wrench.force.x, ep.wrench.force.y, ep.wrench.force.z = force
        ep.wrench.torque.x, ep.wrench.torque.y, ep.wrench.torque.z = torque
        ep_pub.publish(ep)
        if k % 5 == 0:
            finger = d.qpos[m.jnt_qposadr[lf]]
            percent = 100.0 * (finger - f_lo) / (f_hi - f_lo)
            settled = abs(finger - finger_prev) < 1e-4
            finger_prev = finger
            # The last command asked it to close (Baxter's grip: a position below half-open).
            closing = grip_percent < 50.0
            g = EndEffectorState()
            g.timestamp = stamp
            g.id = 65538
            g.enabled = g.calibrated = g.ready = 1
            g.moving = int(not settled)
            # Baxter's gripper: stopped short of a closing command is a grip, closed to the end a miss.
            g.gripping = int(closing and settled and percent > grip_percent + 2.0)
            g.missed = int(closing and settled and percent <= grip_percent + 2.0)
            g.position = float(np.clip(percent + NOISE["gripper"] * rng.standard_normal(), 0.0, 100.0))
            g_pub.publish(g)
        if not ready_written and k > 10:
            open(args.result + ".ready", "w").close()
            ready_written = True
        k += 1
        delay = epoch + k / RATE - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    with lock:
        summary = {"opening": opening, "max_opening": max_opening, "commands": inbox["commands"],
                   "refused": inbox["refused"], "steps": k, "offset": args.offset, "force_bias": list(bias),
                   "member": member, "grasps": grasp.grasps if grasp else None}
    json.dump(summary, open(args.result, "w"))


# ------------------------------------------------------------------------------------------------
# The harness.
# ------------------------------------------------------------------------------------------------
@contextlib.contextmanager
def stand_in(node_args, result, msgs, start, env, label):
    """The MuJoCo node (`node` mode with `node_args`) running on `env`'s master for the `with` block,
    which begins once the node has written `result`.ready and ends with the node stopped; it writes
    its summary to `result`."""
    node_p = subprocess.Popen([sys.executable, os.path.abspath(__file__), "node", "--result", result, "--msgs", msgs,
                               "--start", start] + node_args, env=env)
    try:
        t0 = time.monotonic()
        while not os.path.exists(result + ".ready"):
            if node_p.poll() is not None or time.monotonic() - t0 > 60:
                raise RuntimeError(f"the MuJoCo node did not start ({label})")
            time.sleep(0.05)
        yield node_p
    finally:
        node_p.send_signal(signal.SIGINT)
        node_p.wait(timeout=30)


@contextlib.contextmanager
def harness(prefix):
    """A work folder with Baxter's messages for Python and the twin's start pose, and a ROS master on a
    free loopback port for the `with` block: yields (work, msgs, start, env), env naming the master."""
    work = tempfile.mkdtemp(prefix=prefix)
    msgs = os.path.join(work, "py")
    python_messages(msgs)
    start = start_pose(work)
    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_IP="127.0.0.1", ROS_HOSTNAME="127.0.0.1")
    master = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    try:
        yield work, msgs, start, env
    finally:
        stop_master(master)


def stop_master(master):
    """Stops a rosmaster: SIGINT, and a kill if it has not gone within 30 s (one once hung a whole run)."""
    master.send_signal(signal.SIGINT)
    try:
        master.wait(timeout=30)
    except subprocess.TimeoutExpired:
        master.kill()
        master.wait()


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def python_messages(out):
    """baxter_core_msgs as Python classes, generated by Debian's genpy from the crate's msg/."""
    gen = "/usr/lib/genpy/genmsg_py.py"
    msg = os.path.join(ROOT, "msg")
    pkg = os.path.join(out, "baxter_core_msgs")
    inc = lambda p: f"-I{p}:{os.path.join(msg, p, 'msg')}"
    src = os.path.join(msg, "baxter_core_msgs", "msg")
    for f in sorted(os.listdir(src)):
        subprocess.run(["/usr/bin/python3", gen, "-p", "baxter_core_msgs", "-o", os.path.join(pkg, "msg"),
                        inc("baxter_core_msgs"), inc("std_msgs"), inc("geometry_msgs"), os.path.join(src, f)], check=True)
    subprocess.run(["/usr/bin/python3", gen, "--initpy", "-p", "baxter_core_msgs", "-o", os.path.join(pkg, "msg")], check=True)
    open(os.path.join(pkg, "__init__.py"), "w").close()


def start_pose(work):
    """The twin's start pose (the demonstration's first joint state), moved a little so that the
    approach to it is a real free-space motion."""
    bag = os.path.join(work, "demo.bag")
    subprocess.run([BIN, "rollout", "--backend", "cpu", "--bag", bag], check=True, capture_output=True)
    first = md.read_commands(bag)[5]
    arm = np.array([first[1][n] for n in bc.ARM_JOINTS]) + np.array([0.08, -0.08, 0.0, 0.1, 0.0, -0.08, 0.0])
    path = os.path.join(work, "start.json")
    json.dump({"arm": list(arm)}, open(path, "w"))
    return path


def run_case(args, work, env, start, msgs, offset, with_module, episode, across=0.0, yaw_deg=0.0):
    name = f"{'with' if with_module else 'without'}_{offset * 100:+.0f}cm"
    name += (f"_y{across * 100:+.0f}cm" if across else "") + (f"_yaw{yaw_deg:+.1f}" if yaw_deg else "") + f"_{episode}"
    out = os.path.join(work, name)
    result = out + ".node.json"
    seed = args.seed * 1000 + episode
    node_args = ["--offset", repr(offset), "--across", repr(across), "--yaw", repr(math.radians(yaw_deg)), "--seed",
                 str(seed), "--member", json.dumps(getattr(args, "member", {})),
                 "--hidden", json.dumps(getattr(args, "hidden", {}))]
    with stand_in(node_args, result, msgs, start, env, f"case {name}"):
        cmd = [BIN, "deploy", "--out", out]
        cmd += ["--run", args.run] if args.run else ["--policy", "demo"]
        if getattr(args, "config", None):
            cmd += ["--config", args.config]
        if with_module:
            cmd += ["--twin", args.twin]
        else:
            cmd += ["--no-twin"]
        dep = subprocess.run(cmd, env=env, capture_output=True, text=True)
    sim = json.load(open(result))
    report = {}
    if os.path.exists(os.path.join(out, "report.json")):
        report = json.load(open(os.path.join(out, "report.json")))
    stop = report.get("stop") if dep.returncode == 0 else (dep.stderr.strip().splitlines() or ["deploy failed"])[-1]
    kept = [c for c in report.get("corrections", []) if c.get("undone_at") is None]
    return {
        "case": name, "offset": offset, "across": across, "yaw_deg": yaw_deg, "module": with_module, "episode": episode,
        "opening": round(sim["max_opening"], 4), "final_opening": round(sim["opening"], 4),
        "success": dep.returncode == 0 and stop is None and sim["opening"] >= SUCCESS_OPENING,
        "stop": stop, "corrections": len(report.get("corrections", [])), "kept": len(kept),
        "twin_cabinet_offset": report.get("twin_cabinet_offset_m"), "refused": sim["refused"],
        "hz": report.get("timing", {}).get("rate_hz"),
        "hand_mm_p50": (report.get("hand_tracking_mm") or {}).get("p50"),
        "estimate": estimate_summary(report.get("twin_estimate"), offset),
    }


def placements(args):
    """(along m, across m, yaw deg) for every combination of the three lists."""
    cm = lambda s: [float(x) / 100.0 for x in s.split(",")]
    return [(o, c, float(y)) for y in args.yaw_deg.split(",") for c in cm(args.across_cm) for o in cm(args.offsets_cm)]


def placement_name(o, c, y):
    return f"{o * 100:+.0f}" + (f" y{c * 100:+.0f}" if c else "") + (f" yaw{y:+.1f}" if y else "")


def by_placement(rows):
    """Successes per placement, as `+2: 1/1, -4 y+2: 0/1, ...`."""
    by = {}
    for r in rows:
        by.setdefault((r.get("yaw_deg", 0.0), r.get("across", 0.0), r["offset"]), []).append(r["success"])
    return ", ".join(f"{placement_name(o, c, y)}: {sum(v)}/{len(v)}" for (y, c, o), v in sorted(by.items()))


def estimate_summary(e, offset):
    """The module's estimate: the offsets its evidence allows (cm), whether the truth is among them,
    and whether it handed back the nominal model."""
    if not e:
        return None
    allowed = e.get("allowed_m", [])
    inside = any(lo - 5e-4 <= offset <= hi + 5e-4 for lo, hi in allowed)
    return {"offset_cm": round(100 * e["offset_m"], 1), "allowed_cm": [[round(100 * lo, 1), round(100 * hi, 1)] for lo, hi in allowed],
            "truth_allowed": inside, "gave_up": e.get("gave_up")}


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="mode")
    n = sub.add_parser("node")
    n.add_argument("--offset", type=float, required=True)
    n.add_argument("--across", type=float, default=0.0, help="sideways offset (m)")
    n.add_argument("--yaw", type=float, default=0.0, help="the cabinet's yaw about its base (rad)")
    n.add_argument("--seed", type=int, default=0)
    n.add_argument("--result", required=True)
    n.add_argument("--msgs", required=True)
    n.add_argument("--start", required=True)
    n.add_argument("--member", default="{}", help="the stand-in's gripper, sensor and handle (JSON; MEMBER_DEFAULTS)")
    n.add_argument("--hidden", default="{}", help="effects hidden in the robot (JSON; mujoco_diagnose.CASES' form)")
    ap.add_argument("--run", help="a training run whose SAC policy deploy runs (default: the demonstration)")
    ap.add_argument("--twin", help="the Twin-Net (default: the run's)")
    ap.add_argument("--offsets-cm", default="-6,-4,-2,0,2,4,6")
    ap.add_argument("--across-cm", default="0", help="sideways offsets, each with every offset along the axis")
    ap.add_argument("--yaw-deg", default="0", help="the cabinet's yaws about its base, each with every offset above")
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=500)
    ap.add_argument("--only-module", action="store_true", help="skip the cases without the module")
    ap.add_argument("--member", default="{}", help="the stand-in's gripper, sensor and handle (JSON; MEMBER_DEFAULTS)")
    ap.add_argument("--hidden", default="{}", help="effects hidden in the robot (JSON; mujoco_diagnose.CASES' form)")
    ap.add_argument("--config", help="the twin's model for deploy (a model.toml from diagnose)")
    args = ap.parse_args()
    if args.mode == "node":
        return node(args)
    args.member = json.loads(args.member)
    args.hidden = json.loads(args.hidden)
    args.twin = args.twin or (os.path.join(args.run, "twin") if args.run else None)
    if not args.twin:
        sys.exit("give --twin (a Twin-Net) or --run (a main-job run holding one)")
    rows = []
    with harness("simtwin-mujoco-deploy-") as (work, msgs, start, env):
        for offset, across, yaw in placements(args):
            for episode in range(args.episodes):
                for with_module in ([True] if args.only_module else [False, True]):
                    r = run_case(args, work, env, start, msgs, offset, with_module, episode, across, yaw)
                    rows.append(r)
                    print(json.dumps(r), flush=True)
    for with_module in [False, True]:
        sel = [r for r in rows if r["module"] == with_module]
        if not sel:
            continue
        print(f"{'with' if with_module else 'without'} the module: {by_placement(sel)}")
    nominal = [r for r in rows if r["module"] and abs(r["offset"]) < 1e-9 and not r["across"] and not r["yaw_deg"]]
    print(f"corrections kept at the nominal placement: {sum(r['kept'] for r in nominal)} in {len(nominal)} episodes; "
          f"data in {work}")


if __name__ == "__main__":
    main()
