"""PyBullet member of the sweep family (`sweep_family.py`): the project's Baxter and cabinet URDFs loaded
by PyBullet 3.2.7, the arm driven by PyBullet's own PD controller.

- servo: `PD_CONTROL` with the project's gains and torque limits, the target velocity left at zero (the
  derivative on the measured velocity), computed by PyBullet once per step from the state at its start
  and applied explicitly (Featherstone's multibody, semi-implicit Euler); commands held between 100 Hz
  ticks; PyBullet's default link damping (0.04) left in place. The step is 0.25 ms: an explicit
  derivative term of 3 N m s/rad on w2, whose load is a few 1e-4 kg m^2, is unstable at 1 ms and
  chatters at the torque limit;
- gravity compensation: Baxter's feed-forward, the torque of PyBullet's inverse dynamics on a second,
  nominal copy of the robot (no payload), applied at each joint as a couple on its two links;
- efforts: what the drives apply, the PD torque (the controller's own law, clipped as it clips it) plus
  the gravity feed-forward;
- wrench: Baxter's estimate from those efforts (the damped pseudo-inverse of J^T applied to the torque
  the nominal gravity model does not explain), from PyBullet's Jacobian at the endpoint.

Links without an inertial in the URDF get 1 kg in PyBullet; the endpoint link (a frame, massless in the
project's model) is set to 0.1 g, and a hidden payload is that link's mass.

The hidden effects: damping as a torque -c qd and Coulomb friction as -f clip(qd / 0.01 rad/s) at the
joint (PyBullet has no per-joint viscous or Coulomb term on a torque-driven multibody joint); the
payload, the gravity compensation's scale, the delay in steps, the position gain's scale, the encoder
offset on the target and the wrench's bias as in the MuJoCo members.
"""

import os

import numpy as np
import pybullet as p

import mujoco_diagnose as md
import mujoco_sweep as ms

bc = md.bc
DT = 0.00025
RATE = ms.RATE
FRICTION_BAND = 0.01  # rad/s


def _load(c, payload=0.0):
    r = p.loadURDF(os.path.join(md.ROOT, "assets/baxter/baxter.urdf"), basePosition=list(bc.BAXTER_POS),
                   baseOrientation=p.getQuaternionFromEuler([0.0, 0.0, bc.BAXTER_YAW]), useFixedBase=True,
                   flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
    names = {p.getJointInfo(r, i, physicsClientId=c)[1].decode(): i for i in range(p.getNumJoints(r, physicsClientId=c))}
    links = {p.getJointInfo(r, i, physicsClientId=c)[12].decode(): i for i in range(p.getNumJoints(r, physicsClientId=c))}
    end = links[bc.ENDPOINT_LINK]
    p.changeDynamics(r, end, mass=1e-4 + payload, localInertiaDiagonal=[1e-6] * 3, physicsClientId=c)
    return r, names, end


def _client():
    c = p.connect(p.DIRECT)
    p.setGravity(*bc.GRAVITY, physicsClientId=c)
    p.setTimeStep(DT, physicsClientId=c)
    return c


def simulate(hidden, t, cmds, seed, st=None):
    """Plays the commands through PyBullet's PD controller; one sample per command, taken before the
    command acts."""
    c, cn = _client(), _client()
    try:
        return _simulate(c, cn, hidden, t, cmds, seed)
    finally:
        p.disconnect(c)
        p.disconnect(cn)


def _simulate(c, cn, hidden, t, cmds, seed):
    r, names, end = _load(c, hidden.get("payload", 0.0))
    nom, _, _ = _load(cn)
    cab = p.loadURDF(os.path.join(md.ROOT, "assets/cabinet/cabinet.urdf"), basePosition=list(bc.CABINET_POS),
                     useFixedBase=True, physicsClientId=c)
    arm = [names[n] for n in bc.ARM_JOINTS]
    lf, rf = names[bc.FINGER_JOINT], names["right_gripper_r_finger_joint"]
    dofs = arm + [lf, rf]  # the movable joints, in PyBullet's order
    assert dofs == sorted(dofs) and len(dofs) == 9, "the URDF's movable joints are not the arm and two fingers"
    info = [p.getJointInfo(r, j, physicsClientId=c) for j in arm]
    lo, hi = np.array([i[8] for i in info]), np.array([i[9] for i in info])
    assert np.all(cmds >= lo) and np.all(cmds <= hi), "the sweep leaves a joint's limits"
    f_hi = p.getJointInfo(r, lf, physicsClientId=c)[9]
    axes = [np.array(i[13]) for i in info]
    parents = [i[16] for i in info]
    kp = np.array(bc.ARM_KP)
    if "gain" in hidden:
        kp[bc.ARM_JOINTS.index(hidden["gain"][0])] *= hidden["gain"][1]
    kv, fmax = np.array(bc.ARM_KV), np.array(bc.ARM_FMAX)
    damping, friction, offset = np.zeros(7), np.zeros(7), np.zeros(7)
    if "damping" in hidden:
        damping[bc.ARM_JOINTS.index(hidden["damping"][0])] = hidden["damping"][1]
    if "friction" in hidden:
        friction[bc.ARM_JOINTS.index(hidden["friction"][0])] = hidden["friction"][1]
    if "offset" in hidden:
        offset[bc.ARM_JOINTS.index(hidden["offset"][0])] = hidden["offset"][1]
    gcomp = hidden.get("gravcomp", 1.0)
    delay = int(round(hidden.get("delay", 0.0) / DT))
    steps = int(round(1.0 / (RATE * DT)))
    base = bc.rpy_to_mat((0.0, 0.0, bc.BAXTER_YAW))

    for j, q in zip(arm, cmds[0]):
        p.resetJointState(r, j, q, physicsClientId=c)
    p.resetJointState(r, lf, f_hi, physicsClientId=c)
    p.resetJointState(r, rf, -f_hi, physicsClientId=c)
    # The arm's joints are torque-driven by PD_CONTROL; the fingers held open by PyBullet's motor.
    p.setJointMotorControlArray(r, arm, p.VELOCITY_CONTROL, forces=[0.0] * 7, physicsClientId=c)
    p.setJointMotorControlArray(r, [lf, rf], p.POSITION_CONTROL, targetPositions=[f_hi, -f_hi], forces=[20.0, 20.0],
                                physicsClientId=c)

    def state():
        s = p.getJointStates(r, dofs, physicsClientId=c)
        return np.array([x[0] for x in s]), np.array([x[1] for x in s]), s

    def gravity(q):
        """The nominal robot's gravity torque at q (the controller's model: no payload)."""
        return np.array(p.calculateInverseDynamics(nom, list(q), [0.0] * 9, [0.0] * 9, physicsClientId=cn))[:7]

    def couple(k, tau):
        # A joint torque as a couple on the joint's two links, about its axis in the world frame.
        ls = p.getLinkState(r, arm[k], computeForwardKinematics=True, physicsClientId=c)
        ax = np.array(p.getMatrixFromQuaternion(ls[5])).reshape(3, 3) @ axes[k]
        p.applyExternalTorque(r, arm[k], list(tau * ax), p.WORLD_FRAME, physicsClientId=c)
        if parents[k] >= 0:
            p.applyExternalTorque(r, parents[k], list(-tau * ax), p.WORLD_FRAME, physicsClientId=c)

    applied = {"pd": np.zeros(7), "ff": np.zeros(7)}

    def step(target):
        q, v, _ = state()
        goal = target - offset
        p.setJointMotorControlArray(r, arm, p.PD_CONTROL, targetPositions=list(goal), targetVelocities=[0.0] * 7,
                                    positionGains=list(kp), velocityGains=list(kv), forces=list(fmax), physicsClientId=c)
        # PD_CONTROL's torque, as PyBullet computes it (checked equal, step for step, to the same law
        # sent as TORQUE_CONTROL): PyBullet does not report it.
        applied["pd"] = np.clip(kp * (goal - q[:7]) - kv * v[:7], -fmax, fmax)
        applied["ff"] = gcomp * gravity(q)
        physical = -damping * v[:7] - friction * np.clip(v[:7] / FRICTION_BAND, -1.0, 1.0)
        for k in range(7):
            couple(k, applied["ff"][k] + physical[k])
        p.stepSimulation(physicsClientId=c)

    for _ in range(int(round(2.0 / DT))):
        step(cmds[0])
    rng = np.random.default_rng(seed)
    out, closest = [], np.inf
    t0 = 1000.0
    for k in range(len(t)):
        q, v, s = state()
        effort = applied["pd"] + applied["ff"]
        jt, jr = p.calculateJacobian(r, end, [0.0, 0.0, 0.0], list(q), [0.0] * 9, [0.0] * 9, physicsClientId=c)
        jac = np.vstack([np.array(jt)[:, :7], np.array(jr)[:, :7]])
        tau_ext = gravity(q) - effort
        w = np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), jac @ tau_ext)
        w = np.concatenate([base.T @ w[:3], base.T @ w[3:]])
        w[:3] += hidden.get("bias", (0.0, 0.0, 0.0))
        pose = np.array(p.getLinkState(r, end, computeForwardKinematics=True, physicsClientId=c)[4])
        out.append({
            "t": int(round((t0 + t[k]) * 1e9)),
            "position": q[:8] + ms.NOISE["position"] * rng.standard_normal(8),
            "velocity": v[:8] + ms.NOISE["velocity"] * rng.standard_normal(8),
            "effort": np.append(effort, s[7][3]) + ms.NOISE["effort"] * rng.standard_normal(8),
            "wrench": w + np.concatenate([np.full(3, ms.NOISE["wrench"]), np.full(3, 0.1 * ms.NOISE["wrench"])]) * rng.standard_normal(6),
            "pose": base.T @ (pose - np.array(bc.BAXTER_POS)),
        })
        for i in range(steps):
            n = max(k * steps + i - delay, 0)
            step(cmds[min(n // steps, len(cmds) - 1)])
        if p.getContactPoints(bodyA=r, bodyB=cab, physicsClientId=c):
            raise RuntimeError(f"the sweep touched the cabinet at t = {t[k]:.2f} s")
        pts = p.getClosestPoints(r, cab, 1.0, physicsClientId=c)
        closest = min([closest] + [x[8] for x in pts])
    return out, closest
