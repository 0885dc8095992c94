"""Diagnose on joint-space excitation sweeps that MuJoCo plays with its own servo and sensor models
(not part of `cargo test`).

The robot is the project's Baxter (the MuJoCo model of `benches/mujoco/`, cabinet in place and never
touched), driven through a band-limited multi-sine per joint: 2 s at rest, 8 s of sweep faded in and
out, 2 s at rest, commands at 100 Hz on Baxter's topics, no gripper commands. MuJoCo's robot differs
from the project's model in ways no candidate effect names, so that even the clean recording
disagrees with the model by far more than the noise:

- servo structure: the drive's derivative term acts on the joint velocity low-passed at 20 Hz (an
  encoder difference filtered, as servo firmware does), not on the true velocity; and each joint has
  a cogging ripple, a torque periodic in the joint angle;
- sensor conventions: each joint's reported effort has its own scale (a few percent off) and offset
  (tenths of N m), and the endpoint wrench is Baxter's estimate from those efforts;
- another integrator and time step (MuJoCo's implicitfast at 1 ms).

Each case hides one effect (or none) on top of that. Cases come in two sets: `dev`, looked at while
diagnose's settings were chosen, and `held`, other seeds, joints and magnitudes that no setting was
chosen on; figures are reported on `held` only.

    python3 -m venv ~/venv-mj && ~/venv-mj/bin/pip install mujoco rosbags numpy
    cargo build --release
    ~/venv-mj/bin/python tests/external/mujoco_sweep.py held        # the held-out set
    ~/venv-mj/bin/python tests/external/mujoco_sweep.py dev none    # one case of the dev set
    DIAGNOSE_ARGS=--wrench-offset-nuisance ~/venv-mj/bin/python tests/external/mujoco_sweep.py held

The wrench MuJoCo reports is estimated from the efforts it reports, so their offsets give it a
standing offset of several newtons that no data can tell from a force sensor's bias:
`DIAGNOSE_ARGS=--wrench-offset-nuisance` fits it as a nuisance (and then a hidden bias cannot be
named, by construction); without it diagnose names that offset as `force_sensor_bias` first on every
case, the hidden effect second.

It prints one line per case (named first, its parameter against the hidden value, the verdict) and
a summary: named first as hidden, parameter within 20%, and whether the clean recording gave no
effect and was not called "within noise".
"""

import json
import os
import subprocess
import sys
import tempfile

import mujoco
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import mujoco_diagnose as md  # noqa: E402

bc = md.bc
RATE = 100.0
DT = md.DT
NOISE = {"position": 1e-4, "velocity": 1e-3, "effort": 0.02, "wrench": 0.02}
REST, FADE, SWEEP = 2.0, 1.0, 8.0
# Band of the multi-sine (Hz) and the fastest any joint may go (rad/s).
BAND = (0.15, 1.0)
MAX_SPEED = 0.6
# The sweep's centre: the arm raised and bent back from the cabinet.
HOME = [0.3, -0.7, 0.0, 1.3, 0.0, 0.6, 0.0]
AMPLITUDE = [0.25, 0.2, 0.3, 0.3, 0.4, 0.3, 0.5]
VEL_FILTER_HZ = 20.0
COGGING = [0.4, 0.4, 0.3, 0.3, 0.12, 0.12, 0.08]  # N m
COGGING_PERIOD = 2 * np.pi / 50  # rad
EFFORT_SCALE_SD, EFFORT_OFFSET_SD = 0.03, 0.2


def case(effect, joint=None, value=None, expect=True):
    """hidden: the MuJoCo-side effect; want: (effect name, joint, parameter, value) diagnose should find."""
    hidden, want = {}, None
    if effect == "damping":
        hidden["damping"] = (joint, value)
        want = ("joint_viscous_damping", joint, "damping", value)
    elif effect == "friction":
        hidden["friction"] = (joint, value)
        want = ("joint_coulomb_friction", joint, "friction", value)
    elif effect == "payload":
        hidden["payload"] = value
        want = ("payload", None, "mass", value)
    elif effect == "gravcomp":
        hidden["gravcomp"] = 1.0 + value
        want = ("gravity_compensation_error", None, "error", value)
    elif effect == "delay":
        hidden["delay"] = value
        want = ("actuator_delay", None, "delay", value)
    elif effect == "gain":
        hidden["gain"] = (joint, value)
        want = ("position_gain_error", joint, "scale", value)
    elif effect == "offset":
        hidden["offset"] = (joint, value)
        want = ("joint_position_offset", joint, "offset", value)
    elif effect == "bias":
        hidden["bias"] = value
        want = ("force_sensor_bias", None, "fx", value[0])
    return hidden, want


# Extra diagnose options, e.g. DIAGNOSE_ARGS=--wrench-offset-nuisance.
EXTRA = os.environ.get("DIAGNOSE_ARGS", "").split()

SETS = {
    "dev": {
        "none": (case(None), 300),
        "damping-s1-8": (case("damping", "right_s1", 8.0), 301),
        "friction-s1-4": (case("friction", "right_s1", 4.0), 302),
        "payload-1": (case("payload", value=1.0), 303),
        "gravity-plus15": (case("gravcomp", value=0.15), 304),
        "delay-20ms": (case("delay", value=0.02), 305),
        "gain-e1-0.7": (case("gain", "right_e1", 0.7), 306),
        "offset-e1-0.03": (case("offset", "right_e1", 0.03), 307),
        "bias-4": (case("bias", value=(4.0, -3.0, 2.0)), 308),
    },
    "held": {
        "none": (case(None), 400),
        "none-b": (case(None), 401),
        "damping-e1-4": (case("damping", "right_e1", 4.0), 402),
        "damping-s1-15": (case("damping", "right_s1", 15.0), 403),
        "friction-e1-2": (case("friction", "right_e1", 2.0), 404),
        "friction-s1-6": (case("friction", "right_s1", 6.0), 405),
        "payload-0.6": (case("payload", value=0.6), 406),
        "payload-1.5": (case("payload", value=1.5), 407),
        "gravity-minus10": (case("gravcomp", value=-0.1), 408),
        "gravity-plus20": (case("gravcomp", value=0.2), 409),
        "delay-15ms": (case("delay", value=0.015), 410),
        "delay-30ms": (case("delay", value=0.03), 411),
        "gain-e1-0.6": (case("gain", "right_e1", 0.6), 412),
        "gain-s1-1.4": (case("gain", "right_s1", 1.4), 413),
        "offset-e1-minus0.05": (case("offset", "right_e1", -0.05), 414),
        "offset-w1-0.02": (case("offset", "right_w1", 0.02), 415),
        "bias-small": (case("bias", value=(2.0, 0.0, -3.0)), 416),
        "bias-large": (case("bias", value=(-5.0, 4.0, 1.0)), 417),
    },
}


def sweep(seed):
    """Commands (n, 7) at RATE: rest, fade in, multi-sine, fade out, rest; each joint's speed at most
    MAX_SPEED and its angle within its limits."""
    rng = np.random.default_rng(seed)
    n = int(round((2 * REST + SWEEP) * RATE))
    t = np.arange(n) / RATE
    ts = t - REST
    env = np.clip(np.minimum(ts, SWEEP - ts) / FADE, 0.0, 1.0)
    env = 0.5 - 0.5 * np.cos(np.pi * env)
    freqs = np.linspace(BAND[0], BAND[1], 6)
    q = np.zeros((n, 7))
    for j in range(7):
        f = rng.permutation(freqs)[:4]
        ph = rng.uniform(0, 2 * np.pi, 4)
        x = sum(np.sin(2 * np.pi * fk * ts + pk) for fk, pk in zip(f, ph))
        x = x / np.max(np.abs(x[(ts >= 0) & (ts <= SWEEP)]))
        q[:, j] = HOME[j] + AMPLITUDE[j] * env * x
        speed = np.max(np.abs(np.diff(q[:, j]))) * RATE
        if speed > MAX_SPEED:
            q[:, j] = HOME[j] + (q[:, j] - HOME[j]) * MAX_SPEED / speed
    return t, q


def simulate(m, hidden, t, cmds, seed):
    """Plays the commands through MuJoCo's servo (see the module comment); one sample per command,
    taken before the command acts."""
    d = mujoco.MjData(m)
    lf, rf, _, qa, va, site, _, f_hi = md.indices(m)
    arm_j = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in bc.ARM_JOINTS]
    lo, hi = m.jnt_range[arm_j, 0], m.jnt_range[arm_j, 1]
    assert np.all(cmds >= lo) and np.all(cmds <= hi), "the sweep leaves a joint's limits"
    d.qpos[qa] = cmds[0]
    d.qpos[m.jnt_qposadr[lf]], d.qpos[m.jnt_qposadr[rf]] = f_hi, -f_hi
    d.ctrl[:7] = cmds[0]
    d.ctrl[7] = f_hi
    # Settle at the start, so that the recording begins at rest as a robot's does.
    for _ in range(2000):
        mujoco.mj_step(m, d)
    rng = np.random.default_rng(seed)
    # This robot's sensor calibration: fixed per robot (seeded), not per recording.
    cal = np.random.default_rng(12345)
    scale = 1.0 + EFFORT_SCALE_SD * cal.standard_normal(7)
    off = EFFORT_OFFSET_SD * cal.standard_normal(7)
    cog_phase = cal.uniform(0, 2 * np.pi, 7)
    kv = np.array(bc.ARM_KV)
    offset = np.zeros(7)
    if "offset" in hidden:
        offset[bc.ARM_JOINTS.index(hidden["offset"][0])] = hidden["offset"][1]
    base = bc.rpy_to_mat((0.0, 0.0, bc.BAXTER_YAW))
    gcomp = hidden.get("gravcomp", 1.0)
    steps = int(round(1.0 / (RATE * DT)))
    # The delay in MuJoCo steps, not in commands: 15 ms is 15 ms, not one and a half commands.
    delay = int(round(hidden.get("delay", 0.0) / DT))
    alpha = DT / (DT + 1.0 / (2 * np.pi * VEL_FILTER_HZ))
    v_f = d.qvel[va].copy()
    servo = np.zeros(7)
    out = []
    closest = np.inf
    t0 = 1000.0
    for k in range(len(t)):
        g_true = d.qfrc_gravcomp[va] / gcomp
        effort = d.actuator_force[:7] + d.qfrc_gravcomp[va] + servo
        reported = effort * scale + off
        # Baxter's estimate from what its sensors report, against its nominal gravity model.
        w = md.endpoint_wrench(m, d, va, site, g_true - reported)
        w[:3] += hidden.get("bias", (0.0, 0.0, 0.0))
        out.append({
            "t": int(round((t0 + t[k]) * 1e9)),
            "position": np.append(d.qpos[qa], d.qpos[m.jnt_qposadr[lf]]) + NOISE["position"] * rng.standard_normal(8),
            "velocity": np.append(d.qvel[va], d.qvel[m.jnt_dofadr[lf]]) + NOISE["velocity"] * rng.standard_normal(8),
            "effort": np.append(reported, d.actuator_force[7]) + NOISE["effort"] * rng.standard_normal(8),
            "wrench": w + np.concatenate([np.full(3, NOISE["wrench"]), np.full(3, 0.1 * NOISE["wrench"])]) * rng.standard_normal(6),
            "pose": base.T @ (d.site_xpos[site] - np.array(bc.BAXTER_POS)),
        })
        for i in range(steps):
            d.ctrl[:7] = cmds[max((k * steps + i - delay) // steps, 0)] - offset
            q, v = d.qpos[qa], d.qvel[va]
            v_f += alpha * (v - v_f)
            # The actuator's own derivative term acts on the true velocity; the servo's on the
            # filtered one: the difference, plus the cogging ripple, is applied on top.
            servo = kv * (v - v_f) + np.array(COGGING) * np.sin(q / COGGING_PERIOD + cog_phase)
            d.qfrc_applied[va] = servo
            mujoco.mj_step(m, d)
        closest = min(closest, clearance(m, d))
        if d.ncon:
            raise RuntimeError(f"the sweep touched something at t = {t[k]:.2f} s")
    return out, closest


def clearance(m, d):
    """Distance (m) from the gripper's geoms to the cabinet's."""
    best = np.inf
    for a in md.bc.GRIPPER_GEOMS:
        for b in md.bc.DRAWER_GEOMS:
            ga = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, a)
            gb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, b)
            if ga >= 0 and gb >= 0:
                best = min(best, mujoco.mj_geomDistance(m, d, ga, gb, 1.0, np.zeros(6)))
    return best


def write_bag(path, store, conns, samples, cmds):
    t_ = store.types
    Header, Time = t_["std_msgs/msg/Header"], t_["builtin_interfaces/msg/Time"]
    JointState, JointCommand = t_["sensor_msgs/msg/JointState"], t_["baxter_core_msgs/msg/JointCommand"]
    Pose, Point, Quat = t_["geometry_msgs/msg/Pose"], t_["geometry_msgs/msg/Point"], t_["geometry_msgs/msg/Quaternion"]
    Twist, Wrench, Vec3 = t_["geometry_msgs/msg/Twist"], t_["geometry_msgs/msg/Wrench"], t_["geometry_msgs/msg/Vector3"]
    Endpoint = t_["baxter_core_msgs/msg/EndpointState"]
    names = bc.ARM_JOINTS + [bc.FINGER_JOINT]
    from rosbags.rosbag1 import Writer
    w = Writer(path)
    w.set_compression(Writer.CompressionFormat.LZ4)
    keep = {"/robot/joint_states", "/robot/limb/right/joint_command"}
    # A robot without a wrench reading (samples whose wrench is None) has no endpoint_state topic.
    if all(s.get("wrench") is not None for s in samples):
        keep.add("/robot/limb/right/endpoint_state")
    with w:
        out = {c.topic: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
               for c in conns if c.topic in keep}
        for seq, (s, c) in enumerate(zip(samples, cmds)):
            t = s["t"]
            hdr = Header(seq=seq, stamp=Time(sec=t // 10**9, nanosec=t % 10**9), frame_id="")
            js = JointState(header=hdr, name=names, position=s["position"], velocity=s["velocity"], effort=s["effort"])
            w.write(out["/robot/joint_states"], t, store.serialize_ros1(js, JointState.__msgtype__))
            v = lambda a: Vec3(x=float(a[0]), y=float(a[1]), z=float(a[2]))
            p = s["pose"]
            if "/robot/limb/right/endpoint_state" in out:
                ep = Endpoint(header=hdr, pose=Pose(position=Point(x=p[0], y=p[1], z=p[2]), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
                              twist=Twist(linear=v([0, 0, 0]), angular=v([0, 0, 0])),
                              wrench=Wrench(force=v(s["wrench"][:3]), torque=v(s["wrench"][3:])))
                w.write(out["/robot/limb/right/endpoint_state"], t, store.serialize_ros1(ep, Endpoint.__msgtype__))
            jc = JointCommand(mode=1, command=np.array(c, dtype=np.float64), names=list(bc.ARM_JOINTS))
            # The command goes out with the sample it answers (as the project's recordings have it).
            w.write(out["/robot/limb/right/joint_command"], t, store.serialize_ros1(jc, JointCommand.__msgtype__))


def judge(rep, want):
    found = rep["effects"]
    verdict = rep.get("verdict", {})
    if want is None:
        ok = not found and verdict.get("outcome") != "within_noise"
        return ok, None
    if not found:
        return False, None
    f = found[0]
    if (f["name"], f.get("joint")) != (want[0], want[1]):
        return False, None
    got = f["params"][want[2]]
    return True, abs(got - want[3]) <= 0.2 * abs(want[3])


def main():
    args = sys.argv[1:]
    which = args[0] if args and args[0] in SETS else "held"
    names = [a for a in args if a not in SETS] or list(SETS[which])
    work = tempfile.mkdtemp(prefix="simtwin-sweep-")
    demo = os.path.join(work, "demo.bag")
    subprocess.run([md.BIN, "rollout", "--backend", "cpu", "--duration", "1", "--bag", demo], check=True, capture_output=True)
    store, conns, _, _, _, _ = md.read_commands(demo)
    rows, named, close = [], 0, 0
    for name in names:
        (hidden, want), seed = SETS[which][name]
        t, cmds = sweep(seed)
        samples, clear = simulate(md.build(hidden), hidden, t, cmds, seed)
        bag = os.path.join(work, f"{name}.bag")
        write_bag(bag, store, conns, samples, cmds)
        out = os.path.join(work, name)
        run = subprocess.run([md.BIN, "diagnose", "--measured", bag, "--out", out] + EXTRA, capture_output=True, text=True)
        if run.returncode != 0:
            print((name, "ERROR", run.stderr.strip().splitlines()[-1:]), flush=True)
            rows.append((name, False, None))
            continue
        rep = json.load(open(os.path.join(out, "report.json")))
        ok, within = judge(rep, want)
        found = [(e["name"], e.get("joint"), {k: round(v, 4) for k, v in e["params"].items()}) for e in rep["effects"]]
        base = max(v / rep["noise"][k] for k, v in rep["gap_before"].items() if rep["noise"][k] > 0)
        rows.append((name, ok, within))
        print(json.dumps({"case": name, "ok": ok, "within_20%": within, "hidden": want, "found": found,
                          "outcome": rep["verdict"]["outcome"], "baseline_worst_x_noise": round(base, 1),
                          "gap_reduction": rep["gap_reduction"], "clearance_m": round(clear, 3),
                          "seconds": rep["seconds"], "statement": rep["verdict"]["statement"]}), flush=True)
    hid = [r for r in rows if SETS[which][r[0]][0][1] is not None]
    clean = [r for r in rows if SETS[which][r[0]][0][1] is None]
    print(f"\n{which}: hidden effect named first {sum(r[1] for r in hid)} of {len(hid)}, "
          f"parameter within 20% {sum(bool(r[2]) for r in hid)} of {len(hid)}; "
          f"clean recordings with no effect and not 'within noise': {sum(r[1] for r in clean)} of {len(clean)}; "
          f"data and reports in {work}")


if __name__ == "__main__":
    main()
