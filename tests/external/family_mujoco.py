"""MuJoCo members of the sweep family (`sweep_family.py`): the project's Baxter asset in MuJoCo, driven
by servo laws and read by wrench conventions chosen per member.

A member's structure is a dict:

- `deriv`: "measurement" (tau = kp (target - q) - kv qd, as MuJoCo's position actuator) or
  "error_ff" (tau = kp (target - q) + kv (target rate - qd): the derivative on the error, the command's
  rate fed forward);
- `vel_filter_hz`: the derivative term acts on the velocity low-passed at this cut-off (None: the true
  velocity);
- `ki`: integral gains per joint (N m / (rad s)), the integral clamped to `ki_limit` (None: no
  integral term);
- `interp`: "zoh" (each 100 Hz command held until the next) or "linear" (the drive ramps from the
  previous command to this one over the tick);
- `rate_limit`: the drive's target moves at most this fast (rad/s) toward the command (None: no limit);
- `cogging`, `effort_cal`: the cogging ripple and the per-joint effort scale and offset of
  `mujoco_sweep.py`;
- `sample`: "before" (the default: each sample taken before its command acts, as the project's
  recordings have it) or "after" (the command acts for its tick, then the state is sampled and
  recorded with that command);
- `wrench`: "baxter" (Baxter's estimate from the reported efforts), "tared" (an external-only wrench:
  the contact wrench on the gripper, none in free space), "wrist_tool" (a wrist force sensor between
  the wrist and the hand, untared: it carries the gripper's weight and inertia, and a payload's) or
  "none" (not measured).

The hidden effects are `mujoco_sweep.case()`'s, applied as that script applies them: the model's
damping, friction, gain and payload by `mujoco_diagnose.build`, the gravity compensation scaled, the
delay in MuJoCo steps, the encoder offset on the drive's target, the bias added to the wrench.
"""

import mujoco
import numpy as np

import mujoco_diagnose as md
import mujoco_sweep as ms

bc = md.bc
DT = md.DT
RATE = ms.RATE


def build(hidden):
    return md.build(hidden)


def simulate(m, hidden, t, cmds, seed, st):
    """Plays the commands through the member's servo; one sample per command, taken before the command
    acts. Raises where the sweep leaves a joint's limits or touches anything."""
    d = mujoco.MjData(m)
    lf, rf, _, qa, va, site, _, f_hi = md.indices(m)
    arm_j = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in bc.ARM_JOINTS]
    lo, hi = m.jnt_range[arm_j, 0], m.jnt_range[arm_j, 1]
    assert np.all(cmds >= lo) and np.all(cmds <= hi), "the sweep leaves a joint's limits"
    hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "right_hand")
    d.qpos[qa] = cmds[0]
    d.qpos[m.jnt_qposadr[lf]], d.qpos[m.jnt_qposadr[rf]] = f_hi, -f_hi
    d.ctrl[:7] = cmds[0]
    d.ctrl[7] = f_hi
    rng = np.random.default_rng(seed)
    cal = np.random.default_rng(12345)
    if st.get("effort_cal"):
        scale = 1.0 + ms.EFFORT_SCALE_SD * cal.standard_normal(7)
        off = ms.EFFORT_OFFSET_SD * cal.standard_normal(7)
    else:
        scale, off = np.ones(7), np.zeros(7)
    cog_phase = cal.uniform(0, 2 * np.pi, 7)
    cogging = np.array(ms.COGGING) if st.get("cogging") else np.zeros(7)
    kv = np.array(bc.ARM_KV)
    ki = np.array(st["ki"]) if st.get("ki") is not None else np.zeros(7)
    ki_limit = np.array(st.get("ki_limit", [0.0] * 7))
    offset = np.zeros(7)
    if "offset" in hidden:
        offset[bc.ARM_JOINTS.index(hidden["offset"][0])] = hidden["offset"][1]
    base = bc.rpy_to_mat((0.0, 0.0, bc.BAXTER_YAW))
    gcomp = hidden.get("gravcomp", 1.0)
    steps = int(round(1.0 / (RATE * DT)))
    delay = int(round(hidden.get("delay", 0.0) / DT))
    fc = st.get("vel_filter_hz")
    alpha = DT / (DT + 1.0 / (2 * np.pi * fc)) if fc else 1.0
    rate = st.get("rate_limit")

    def command_at(n):
        """The drive's raw target at MuJoCo step n (delay applied), and its rate (rad/s)."""
        n = max(n - delay, 0)
        k = n // steps
        now, before = cmds[min(k, len(cmds) - 1)], cmds[max(min(k, len(cmds) - 1) - 1, 0)]
        slope = (now - before) * RATE
        if st.get("interp") == "linear":
            frac = (n % steps + 1) / steps
            return before + frac * (now - before), slope
        return now, slope

    # Settle at the start, so that the recording begins at rest as a robot's does (the integrator,
    # the filter and the rate limiter settle with it).
    target = cmds[0].copy()
    v_f = d.qvel[va].copy()
    integ = np.zeros(7)
    servo = np.zeros(7)

    def substep(raw, slope):
        nonlocal target, servo
        if rate is None:
            target = raw.copy()
        else:
            target = target + np.clip(raw - target, -rate * DT, rate * DT)
            slope = np.clip(slope, -rate, rate)
        goal = target - offset
        d.ctrl[:7] = goal
        q, v = d.qpos[qa], d.qvel[va]
        v_f[:] += alpha * (v - v_f)
        # MuJoCo's actuator gives kp (goal - q) - kv qd on the true velocity; what the member's servo
        # does differently is applied on top.
        extra = kv * (v - v_f)
        if st.get("deriv") == "error_ff":
            extra = extra + kv * slope
        if st.get("ki") is not None:
            integ[:] = np.clip(integ + (goal - q) * DT, -ki_limit / np.maximum(ki, 1e-12), ki_limit / np.maximum(ki, 1e-12))
            extra = extra + ki * integ
        servo = extra + cogging * np.sin(q / ms.COGGING_PERIOD + cog_phase)
        d.qfrc_applied[va] = servo
        mujoco.mj_step(m, d)

    for _ in range(2000):
        substep(cmds[0], np.zeros(7))
    out = []
    closest = np.inf
    t0 = 1000.0
    for k in range(len(t)):
        if st.get("sample") == "after":
            # The loop a first MuJoCo script writes: the command acts for its tick, then the state is
            # sampled and recorded with it (the project's recordings sample before the command acts).
            for i in range(steps):
                substep(*command_at(k * steps + i))
        g_true = d.qfrc_gravcomp[va] / gcomp
        effort = d.actuator_force[:7] + d.qfrc_gravcomp[va] + servo
        reported = effort * scale + off
        w = wrench(m, d, va, site, hand, base, st["wrench"], g_true - reported)
        if w is not None:
            w[:3] += hidden.get("bias", (0.0, 0.0, 0.0))
            w = w + np.concatenate([np.full(3, ms.NOISE["wrench"]), np.full(3, 0.1 * ms.NOISE["wrench"])]) * rng.standard_normal(6)
        out.append({
            "t": int(round((t0 + t[k]) * 1e9)),
            "position": np.append(d.qpos[qa], d.qpos[m.jnt_qposadr[lf]]) + ms.NOISE["position"] * rng.standard_normal(8),
            "velocity": np.append(d.qvel[va], d.qvel[m.jnt_dofadr[lf]]) + ms.NOISE["velocity"] * rng.standard_normal(8),
            "effort": np.append(reported, d.actuator_force[7]) + ms.NOISE["effort"] * rng.standard_normal(8),
            "wrench": w,
            "pose": base.T @ (d.site_xpos[site] - np.array(bc.BAXTER_POS)),
        })
        if st.get("sample") != "after":
            for i in range(steps):
                substep(*command_at(k * steps + i))
        closest = min(closest, ms.clearance(m, d))
        if d.ncon:
            raise RuntimeError(f"the sweep touched something at t = {t[k]:.2f} s")
    return out, closest


def wrench(m, d, va, site, hand, base, kind, tau_unexplained):
    """The member's wrench reading (base frame, before bias and noise), or None where not measured."""
    if kind == "baxter":
        return md.endpoint_wrench(m, d, va, site, tau_unexplained)
    if kind == "tared":
        # The contact wrench on the gripper: a sweep that touches anything is refused, so in free space
        # this is zero, whatever the gripper and a payload weigh.
        return np.zeros(6)
    if kind == "wrist_tool":
        # What the hand (with the gripper, its fingers and a payload) puts on a sensor at the wrist:
        # minus the force and torque the wrist applies to it, the torque about the sensor's origin.
        mujoco.mj_rnePostConstraint(m, d)
        c = d.subtree_com[m.body_rootid[hand]]
        tau_c, f = d.cfrc_int[hand][:3], d.cfrc_int[hand][3:]
        tau = tau_c + np.cross(c - d.xpos[hand], f)
        return -np.concatenate([base.T @ f, base.T @ tau])
    if kind == "none":
        return None
    raise ValueError(f"unknown wrench convention {kind}")
