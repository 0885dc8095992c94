"""Diagnose on data this project did not simulate (not part of `cargo test`).

MuJoCo plays the robot: the Baxter + cabinet scene built from the project's URDFs by
`benches/mujoco/baxter_cabinet.py`, with one effect hidden in it that the project's model lacks. It
replays the position and gripper commands of the project's recorded demonstration (its own contact
model, integrator and time step decide what the arm and the drawer do), records Baxter's topics at
100 Hz with sensor noise, and writes them as a ROS 1 bag with the `rosbags` package. Then
`simtwin diagnose` runs on that bag, and this script prints what it named and how the held-out gap
changed.

    python3 -m venv venv && venv/bin/pip install mujoco rosbags numpy
    cargo build --release
    venv/bin/python tests/external/mujoco_diagnose.py                   # every case below
    venv/bin/python tests/external/mujoco_diagnose.py damping-s1 none   # some of them
    CUT=250 venv/bin/python tests/external/mujoco_diagnose.py           # the first 2.5 s only

NOSLIP, SOLREF and SOLIMP override the no-slip iterations and the pads' contact impedance.

What is measured by MuJoCo and how it maps to the bag:
- joint positions and velocities: MuJoCo's qpos/qvel (with an encoder offset hidden, the drive closes
  on the offset angle and the true one is recorded, as the project's `joint_position_offset` has it);
- joint efforts: the position actuator's force plus the gravity compensation torque (what Baxter
  reports: everything its motors apply);
- the endpoint wrench: Baxter's estimate, the damped pseudo-inverse of J^T applied to the torque its
  nominal gravity model does not explain, at the `right_gripper` point, in the base frame;
- the drawer: the drawer joint's position, on /cabinet/joint_states.
"""

import json
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
from rosbags.rosbag1 import Reader, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "benches", "mujoco"))
import baxter_cabinet as bc  # noqa: E402

# SIMTWIN=path runs another build of the binary (to compare two versions on the same cases).
BIN = os.environ.get("SIMTWIN", os.path.join(ROOT, "target", "release", "simtwin"))
DT = 0.001  # MuJoCo's step: not the project's 1/600 s
RATE = 100.0
NOISE = {"position": 0.0005, "velocity": 0.005, "effort": 0.05, "wrench": 0.3, "drawer": 0.0005}

# name -> (hidden effect for MuJoCo, what diagnose should name: effect, joint or None)
CASES = {
    "none": ({}, None),
    "damping-s1": ({"damping": ("right_s1", 12.0)}, ("joint_viscous_damping", "right_s1")),
    "damping-e1": ({"damping": ("right_e1", 4.0)}, ("joint_viscous_damping", "right_e1")),
    "friction-s1": ({"friction": ("right_s1", 5.0)}, ("joint_coulomb_friction", "right_s1")),
    "payload-1.5": ({"payload": 1.5}, ("payload", None)),
    "gravity-plus20": ({"gravcomp": 1.2}, ("gravity_compensation_error", None)),
    "delay-30ms": ({"delay": 0.03}, ("actuator_delay", None)),
    "gain-e1-0.6": ({"gain": ("right_e1", 0.6)}, ("position_gain_error", "right_e1")),
    "offset-e1": ({"offset": ("right_e1", -0.05)}, ("joint_position_offset", "right_e1")),
    "cabinet-dx": ({"cabinet": (-0.04, 0.0)}, ("cabinet_offset", None)),
    "drawer-damping-80": ({"drawer_damping": 80.0}, ("drawer_damping", None)),
    "drawer-friction-25": ({"drawer_friction": 25.0}, ("drawer_friction", None)),
    "bias": ({"bias": (-5.0, 4.0, 1.0)}, ("force_sensor_bias", None)),
}


def build(hidden):
    """The MuJoCo model with the hidden effect's model changes (the others act in the loop)."""
    old = (bc.CABINET_POS, bc.DRAWER_DAMPING, bc.DRAWER_FRICTIONLOSS, bc.CABINET_YAW)
    dx, dy = hidden.get("cabinet", (0.0, 0.0))
    bc.CABINET_POS = (old[0][0] + dx, old[0][1] + dy, old[0][2])
    bc.CABINET_YAW = old[3] + hidden.get("cabinet_yaw", 0.0)
    bc.DRAWER_DAMPING = old[1] + hidden.get("drawer_damping", 0.0)
    bc.DRAWER_FRICTIONLOSS = old[2] + hidden.get("drawer_friction", 0.0)
    try:
        xml = bc.build_mjcf(bc.Urdf(os.path.join(ROOT, "assets/baxter/baxter.urdf")),
                            bc.Urdf(os.path.join(ROOT, "assets/cabinet/cabinet.urdf")),
                            DT, "implicitfast", "actuator", "0.004 1", "0.99 0.999 0.001")
    finally:
        bc.CABINET_POS, bc.DRAWER_DAMPING, bc.DRAWER_FRICTIONLOSS, bc.CABINET_YAW = old
    root = ET.fromstring(xml)
    # MuJoCo's soft friction lets a held bar creep out of the pads under a steady pull; the no-slip
    # pass makes the grasp hold as a real rubber pad does.
    root.find("option").set("noslip_iterations", os.environ.get("NOSLIP", "10"))
    # MuJoCo's default contact softness lets the closing finger sink to its target through the bar,
    # so the squeeze ends near zero; a stiffer impedance gives the pads a rubber-like 0.5 mm.
    for pair in root.iter("pair"):
        pair.set("solref", os.environ.get("SOLREF", "0.002 1"))
        pair.set("solimp", os.environ.get("SOLIMP", "0.99 0.999 0.0005"))
    joints = {j.get("name"): j for j in root.iter("joint") if j.get("name")}
    if "damping" in hidden:
        name, c = hidden["damping"]
        joints[name].set("damping", repr(float(joints[name].get("damping", 0)) + c))
    if "friction" in hidden:
        name, f = hidden["friction"]
        joints[name].set("frictionloss", repr(float(joints[name].get("frictionloss", 0)) + f))
    if "gain" in hidden:
        name, s = hidden["gain"]
        act = next(a for a in root.iter("position") if a.get("joint") == name)
        act.set("kp", repr(float(act.get("kp")) * s))
    if "gravcomp" in hidden:
        for b in root.iter("body"):
            if b.get("gravcomp"):
                b.set("gravcomp", repr(hidden["gravcomp"]))
    if "payload" in hidden:
        grip = next(b for b in root.iter("body") if b.get("name") == bc.ENDPOINT_LINK)
        # No gravcomp on it: Baxter's model does not know the mass.
        ET.SubElement(grip, "body", name="payload", pos="0 0 0").append(
            ET.Element("inertial", pos="0 0 0", mass=repr(hidden["payload"]), diaginertia="1e-6 1e-6 1e-6"))
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def indices(m):
    """Where the scene's parts sit in `m`: the left and right finger joints, the drawer joint, the
    arm's position and velocity addresses, the grip site, and the finger's range."""
    jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
    arm_j = [jid(n) for n in bc.ARM_JOINTS]
    lf = jid(bc.FINGER_JOINT)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "grip_site")
    f_lo, f_hi = m.jnt_range[lf]
    return (lf, jid("right_gripper_r_finger_joint"), jid(bc.DRAWER_JOINT), m.jnt_qposadr[arm_j], m.jnt_dofadr[arm_j],
            site, f_lo, f_hi)


def endpoint_wrench(m, d, va, site, tau_ext):
    """Baxter's endpoint wrench estimate: the damped pseudo-inverse of J^T applied to the joint torque
    its gravity model does not explain, at the grip site, in the robot's base frame."""
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, site)
    jac = np.vstack([jacp[:, va], jacr[:, va]])
    w = np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), jac @ tau_ext)
    base = bc.rpy_to_mat((0.0, 0.0, bc.BAXTER_YAW))
    return np.concatenate([base.T @ w[:3], base.T @ w[3:]])


def read_commands(path):
    """The demonstration's commands and first joint state, with their bag times."""
    store = get_typestore(Stores.ROS1_NOETIC)
    with Reader(path) as r:
        for c in r.connections:
            store.register(get_types_from_msg(c.msgdef.data, c.msgtype))
        conns = list(r.connections)
        arm, grip, first, raw = [], [], None, {}
        for c, t, data in r.messages():
            raw.setdefault(c.topic, (c, []))[1].append((t, data))
            msg = store.deserialize_ros1(data, c.msgtype)
            if c.topic == "/robot/limb/right/joint_command":
                arm.append((t, dict(zip(msg.names, msg.command))))
            elif c.topic.endswith("right_gripper/command"):
                grip.append((t, json.loads(msg.args)["position"]))
            elif c.topic == "/robot/joint_states" and first is None:
                first = (t, dict(zip(msg.name, msg.position)))
    return store, conns, raw, arm, grip, first


def simulate(m, hidden, arm, grip, first, seed):
    """Replays the commands on MuJoCo; returns one sample per command."""
    d = mujoco.MjData(m)
    lf, rf, drawer, qa, va, site, f_lo, f_hi = indices(m)
    d.qpos[qa] = [first[1][n] for n in bc.ARM_JOINTS]
    f0 = first[1][bc.FINGER_JOINT]
    d.qpos[m.jnt_qposadr[lf]], d.qpos[m.jnt_qposadr[rf]] = f0, -f0
    offset = np.zeros(7)
    if "offset" in hidden:
        offset[bc.ARM_JOINTS.index(hidden["offset"][0])] = hidden["offset"][1]
    d.ctrl[:7] = d.qpos[qa]
    d.ctrl[7] = f0
    mujoco.mj_forward(m, d)
    base = bc.rpy_to_mat((0.0, 0.0, bc.BAXTER_YAW))
    gcomp = hidden.get("gravcomp", 1.0)
    rng = np.random.default_rng(seed)
    steps = int(round(1.0 / (RATE * DT)))
    delay = int(round(hidden.get("delay", 0.0) * RATE))
    grip_at = dict(grip)
    out = []
    finger = f0
    for k, (t, cmd) in enumerate(arm):
        # The sample is taken before this command acts (as the project's recordings are).
        g_true = d.qfrc_gravcomp[va] / gcomp  # the arm's weight (nominal masses, no payload)
        act = d.actuator_force[:7].copy()
        effort = act + d.qfrc_gravcomp[va]
        w = endpoint_wrench(m, d, va, site, g_true - effort)
        w[:3] += hidden.get("bias", (0.0, 0.0, 0.0))
        pos = d.qpos[qa].copy()
        fq = d.qpos[m.jnt_qposadr[lf]]
        s = {
            "t": t,
            "position": np.append(pos, fq) + NOISE["position"] * rng.standard_normal(8),
            "velocity": np.append(d.qvel[va], d.qvel[m.jnt_dofadr[lf]]) + NOISE["velocity"] * rng.standard_normal(8),
            "effort": np.append(effort, d.actuator_force[7]) + NOISE["effort"] * rng.standard_normal(8),
            "wrench": w + np.concatenate([np.full(3, NOISE["wrench"]), np.full(3, 0.1 * NOISE["wrench"])]) * rng.standard_normal(6),
            "drawer": d.qpos[m.jnt_qposadr[drawer]] + NOISE["drawer"] * rng.standard_normal(),
            "pose": (base.T @ (d.site_xpos[site] - np.array(bc.BAXTER_POS))),
        }
        out.append(s)
        if t in grip_at:
            finger = f_lo + grip_at[t] / 100.0 * (f_hi - f_lo)
        acting = arm[max(k - delay, 0)][1]
        # The drive closes on its encoder angle, which reads `offset` more than the joint is.
        d.ctrl[:7] = np.array([acting[n] for n in bc.ARM_JOINTS]) - offset
        d.ctrl[7] = finger
        bc.step_n(m, d, steps)
    return out


def write_bag(path, store, conns, raw, samples):
    t_ = store.types
    Header, Time = t_["std_msgs/msg/Header"], t_["builtin_interfaces/msg/Time"]
    JointState = t_["sensor_msgs/msg/JointState"]
    Pose, Point, Quat = t_["geometry_msgs/msg/Pose"], t_["geometry_msgs/msg/Point"], t_["geometry_msgs/msg/Quaternion"]
    Twist, Wrench, Vec3 = t_["geometry_msgs/msg/Twist"], t_["geometry_msgs/msg/Wrench"], t_["geometry_msgs/msg/Vector3"]
    Endpoint = t_["baxter_core_msgs/msg/EndpointState"]
    names = bc.ARM_JOINTS + [bc.FINGER_JOINT]
    w = Writer(path)
    w.set_compression(Writer.CompressionFormat.LZ4)
    with w:
        out = {c.topic: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest) for c in conns}
        for topic in ("/robot/limb/right/joint_command", "/robot/end_effector/right_gripper/command"):
            for t, data in raw[topic][1]:
                w.write(out[topic], t, data)
        for seq, s in enumerate(samples):
            t = s["t"]
            hdr = Header(seq=seq, stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="")
            js = JointState(header=hdr, name=names, position=s["position"], velocity=s["velocity"], effort=s["effort"])
            w.write(out["/robot/joint_states"], t, store.serialize_ros1(js, JointState.__msgtype__))
            v = lambda a: Vec3(x=float(a[0]), y=float(a[1]), z=float(a[2]))
            p = s["pose"]
            ep = Endpoint(header=hdr, pose=Pose(position=Point(x=p[0], y=p[1], z=p[2]), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
                          twist=Twist(linear=v([0, 0, 0]), angular=v([0, 0, 0])),
                          wrench=Wrench(force=v(s["wrench"][:3]), torque=v(s["wrench"][3:])))
            w.write(out["/robot/limb/right/endpoint_state"], t, store.serialize_ros1(ep, Endpoint.__msgtype__))
            cab = JointState(header=hdr, name=[bc.DRAWER_JOINT], position=np.array([s["drawer"]]),
                             velocity=np.zeros(0), effort=np.zeros(0))
            w.write(out["/cabinet/joint_states"], t, store.serialize_ros1(cab, JointState.__msgtype__))


def main():
    cases = sys.argv[1:] or list(CASES)
    work = tempfile.mkdtemp(prefix="simtwin-mujoco-")
    commands = os.path.join(work, "commands.bag")
    subprocess.run([BIN, "rollout", "--backend", "cpu", "--bag", commands], check=True, capture_output=True)
    store, conns, raw, arm, grip, first = read_commands(commands)
    cut = int(os.environ.get("CUT", "0"))
    if cut:
        arm = arm[:cut]
        keep = {t for t, _ in arm}
        raw = {k: (c, [(t, d) for t, d in v if t in keep]) for k, (c, v) in raw.items()}
    rows = []
    for i, name in enumerate(cases):
        hidden, expect = CASES[name]
        samples = simulate(build(hidden), hidden, arm, grip, first, seed=200 + i)
        bag = os.path.join(work, f"{name}.bag")
        write_bag(bag, store, conns, raw, samples)
        out = os.path.join(work, name)
        run = subprocess.run([BIN, "diagnose", "--measured", bag, "--out", out], capture_output=True, text=True)
        if run.returncode != 0:
            rows.append((name, "ERROR", run.stderr.strip().splitlines()[-1:], None))
            continue
        rep = json.load(open(os.path.join(out, "report.json")))
        found = [(e["name"], e.get("joint"), {k: round(v, 4) for k, v in e["params"].items()}) for e in rep["effects"]]
        if expect is None:
            ok = rep["no_effect_supported"]
        else:
            ok = bool(found) and (found[0][0], found[0][1]) == expect
        before, after = rep["gap_before"], rep["gap_after"]
        shrunk = {k: round(after[k] / before[k], 2) for k in before if before[k] > 0}
        rows.append((name, "ok" if ok else "WRONG", found, rep.get("gap_reduction"), shrunk,
                     round(samples[-1]["drawer"], 3)))
        print(rows[-1], flush=True)
    print(f"\n{sum(r[1] == 'ok' for r in rows)} of {len(rows)} named as hidden; data and reports in {work}")


if __name__ == "__main__":
    main()
