#!/usr/bin/env python3
"""MuJoCo baseline for the Baxter + cabinet scene: single-thread env-step throughput.

The model is generated as MJCF text from the project's URDFs (assets/baxter/baxter.urdf and
assets/cabinet/cabinet.urdf), parsed here with xml.etree so that masses, inertias, joint origins,
axes, limits, damping and friction are carried over exactly. See README.md next to this file.

Requirements: ``pip install mujoco numpy``.

    python baxter_cabinet.py                 # human summary + JSON line
    python baxter_cabinet.py --json          # the JSON line only (grasp diagnostics go to stderr)
    python baxter_cabinet.py --dump-xml m.xml  # also write the generated MJCF
"""

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, "..", ".."))

# ----------------------------------------------------------------------------------------------
# Scene constants (see README.md).
# ----------------------------------------------------------------------------------------------
BAXTER_POS = (1.4, 0.0, 1.0)
BAXTER_YAW = math.pi
CABINET_POS = (0.0, 0.0, 0.87)
# The cabinet's yaw about its base's vertical axis (rad); the scene's is zero, test beds turn it.
CABINET_YAW = 0.0
GRAVITY = (0.0, 0.0, -9.81)

ARM_JOINTS = ["right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2"]
ARM_KP = [800.0, 800.0, 600.0, 600.0, 150.0, 150.0, 100.0]
ARM_KV = [30.0, 30.0, 20.0, 20.0, 4.0, 4.0, 3.0]
ARM_FMAX = [50.0, 50.0, 50.0, 50.0, 15.0, 15.0, 15.0]
FINGER_JOINT = "right_gripper_l_finger_joint"
FINGER_KP, FINGER_KV, FINGER_FMAX = 50000.0, 100.0, 40.0
ENDPOINT_LINK = "right_gripper"

GRIPPER_GEOMS = ["l_finger_pad", "r_finger_pad", "palm"]
DRAWER_GEOMS = ["drawer_box", "handle_bar"]
HANDLE_LINK = "drawer_handle_top"
HANDLE_GEOM = "handle_bar"
DRAWER_JOINT = "drawer_top_joint"
DRAWER_DAMPING, DRAWER_FRICTIONLOSS = 10.0, 1.0
FRICTION = 1.0

ACTION_RATE = 0.5  # rad/s, per arm joint, uniform(-1, 1) * rate * control_dt per env step


# ----------------------------------------------------------------------------------------------
# Small math helpers.
# ----------------------------------------------------------------------------------------------
def rpy_to_mat(rpy):
    """URDF convention: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def mat_to_quat(mat):
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=np.float64).reshape(9))
    return q


def fmt(values):
    return " ".join(repr(float(v)) for v in values)


def vec(text, default="0 0 0"):
    return [float(x) for x in (text if text is not None else default).split()]


# ----------------------------------------------------------------------------------------------
# URDF -> MJCF.
# ----------------------------------------------------------------------------------------------
class Urdf:
    def __init__(self, path):
        self.path = path
        self.root = ET.parse(path).getroot()
        self.links = {l.get("name"): l for l in self.root.findall("link")}
        self.joints = self.root.findall("joint")
        self.child_joint = {j.find("child").get("link"): j for j in self.joints}
        self.children = {}
        for j in self.joints:
            self.children.setdefault(j.find("parent").get("link"), []).append(j)
        roots = [n for n in self.links if n not in self.child_joint]
        if len(roots) != 1:
            raise ValueError(f"{path}: expected one root link, found {roots}")
        self.root_link = roots[0]


def origin_of(elem):
    o = elem.find("origin") if elem is not None else None
    if o is None:
        return np.zeros(3), np.eye(3)
    return np.array(vec(o.get("xyz"))), rpy_to_mat(vec(o.get("rpy")))


def geom_xml(link_name, idx, col):
    pos, rot = origin_of(col)
    g = col.find("geometry")
    name = col.get("name") or f"{link_name}_collision{idx}"
    common = f'name="{name}" pos="{fmt(pos)}" quat="{fmt(mat_to_quat(rot))}" contype="0" conaffinity="0"'
    if g.find("box") is not None:
        half = np.array(vec(g.find("box").get("size"))) / 2.0
        return f'<geom {common} type="box" size="{fmt(half)}"/>'
    if g.find("cylinder") is not None or g.find("capsule") is not None:
        c = g.find("cylinder") if g.find("cylinder") is not None else g.find("capsule")
        r, length = float(c.get("radius")), float(c.get("length"))
        # A URDF cylinder is read as the capsule of the same radius whose total length (caps
        # included) equals the cylinder's length; when the cylinder is shorter than its diameter
        # this degenerates to a sphere.
        half = 0.5 * length - r if g.find("cylinder") is not None else 0.5 * length
        if half <= 1e-9:
            return f'<geom {common} type="sphere" size="{r!r}"/>'
        return f'<geom {common} type="capsule" size="{r!r} {half!r}"/>'
    if g.find("sphere") is not None:
        return f'<geom {common} type="sphere" size="{float(g.find("sphere").get("radius"))!r}"/>'
    raise ValueError(f"{link_name}: unsupported geometry (only primitives are used)")


def inertial_xml(link):
    inert = link.find("inertial")
    if inert is None:
        return ""  # massless; only allowed on bodies without joints (all such links here are welded)
    pos, rot = origin_of(inert)
    mass = float(inert.find("mass").get("value"))
    i = inert.find("inertia")
    g = lambda k: float(i.get(k, "0"))
    tensor = np.array([[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")], [g("ixz"), g("iyz"), g("izz")]])
    t = rot @ tensor @ rot.T  # express the inertia in the body (link) frame
    full = [t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]]
    return f'<inertial pos="{fmt(pos)}" mass="{mass!r}" fullinertia="{fmt(full)}"/>'


def joint_xml(j, overrides):
    jtype = j.get("type")
    if jtype == "fixed":
        return ""
    name = j.get("name")
    axis = np.array(vec(j.find("axis").get("xyz") if j.find("axis") is not None else None, "1 0 0"))
    axis = axis / np.linalg.norm(axis)
    attrs = [f'name="{name}"', f'type="{"slide" if jtype == "prismatic" else "hinge"}"', f'axis="{fmt(axis)}"']
    lim = j.find("limit")
    if jtype in ("revolute", "prismatic") and lim is not None:
        attrs.append(f'limited="true" range="{float(lim.get("lower", 0))!r} {float(lim.get("upper", 0))!r}"')
    dyn = j.find("dynamics")
    damping = float(dyn.get("damping", 0)) if dyn is not None else 0.0
    friction = float(dyn.get("friction", 0)) if dyn is not None else 0.0
    damping, friction = overrides.get(name, {}).get("damping", damping), overrides.get(name, {}).get("frictionloss", friction)
    attrs.append(f'damping="{damping!r}"')
    if friction > 0:
        attrs.append(f'frictionloss="{friction!r}"')
    return f'<joint {" ".join(attrs)}/>'


def body_xml(urdf, link_name, joint, out, depth, gravcomp, overrides, sites, place=None):
    pad = "  " * depth
    link = urdf.links[link_name]
    if place is not None:
        pos, rot = place
    else:
        pos, rot = origin_of(joint)
    extra = ' gravcomp="1"' if gravcomp else ""
    out.append(f'{pad}<body name="{link_name}" pos="{fmt(pos)}" quat="{fmt(mat_to_quat(rot))}"{extra}>')
    for line in (inertial_xml(link), joint_xml(joint, overrides) if joint is not None else ""):
        if line:
            out.append(pad + "  " + line)
    for k, col in enumerate(link.findall("collision")):
        out.append(pad + "  " + geom_xml(link_name, k, col))
    for s in sites.get(link_name, []):
        out.append(pad + "  " + s)
    for cj in urdf.children.get(link_name, []):
        body_xml(urdf, cj.find("child").get("link"), cj, out, depth + 1, gravcomp, overrides, sites)
    out.append(f"{pad}</body>")


def build_mjcf(baxter, cabinet, dt, integrator, kv_mode, mimic_solref="", mimic_solimp=""):
    """Returns MJCF text. kv_mode: 'actuator' (position actuator kv) or 'damping' (kv added to the
    joint damping, for MuJoCo versions without position/kv or for the Euler integrator).
    mimic_solref / mimic_solimp: softness of the finger mimic equality ('' = MuJoCo's default)."""
    eq_extra = (f' solref="{mimic_solref}"' if mimic_solref else "") + (f' solimp="{mimic_solimp}"' if mimic_solimp else "")
    overrides = {DRAWER_JOINT: {"damping": DRAWER_DAMPING, "frictionloss": DRAWER_FRICTIONLOSS}}
    if kv_mode == "damping":
        for jn, kv in zip(ARM_JOINTS + [FINGER_JOINT], ARM_KV + [FINGER_KV]):
            j = next(x for x in baxter.joints if x.get("name") == jn)
            dyn = j.find("dynamics")
            overrides[jn] = {"damping": (float(dyn.get("damping", 0)) if dyn is not None else 0.0) + kv}
    sites = {
        ENDPOINT_LINK: ['<site name="grip_site" pos="0 0 0" size="0.005"/>'],
        HANDLE_LINK: ['<site name="handle_site" pos="0 0 0" size="0.005"/>'],
    }
    out = ['<mujoco model="baxter_cabinet">',
           '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
           f'  <option timestep="{dt!r}" integrator="{integrator}" gravity="{fmt(GRAVITY)}"/>',
           "  <worldbody>"]
    body_xml(baxter, baxter.root_link, None, out, 2, True, overrides, sites,
             place=(np.array(BAXTER_POS), rpy_to_mat((0.0, 0.0, BAXTER_YAW))))
    body_xml(cabinet, cabinet.root_link, None, out, 2, False, overrides, sites,
             place=(np.array(CABINET_POS), rpy_to_mat((0.0, 0.0, CABINET_YAW))))
    out.append("  </worldbody>")

    out.append("  <contact>")
    fr = f"{FRICTION!r} {FRICTION!r} 0.005 0.0001 0.0001"
    for ga in GRIPPER_GEOMS:
        for gb in DRAWER_GEOMS:
            out.append(f'    <pair geom1="{ga}" geom2="{gb}" condim="3" friction="{fr}"/>')
    out.append("  </contact>")

    out.append("  <equality>")
    for j in baxter.joints:
        mim = j.find("mimic")
        if mim is not None:
            c0, c1 = float(mim.get("offset", 0)), float(mim.get("multiplier", 1))
            out.append(f'    <joint joint1="{j.get("name")}" joint2="{mim.get("joint")}" polycoef="{c0!r} {c1!r} 0 0 0"{eq_extra}/>')
    out.append("  </equality>")

    out.append("  <actuator>")
    limits = {j.get("name"): j.find("limit") for j in baxter.joints}
    for jn, kp, kv, fmax in zip(ARM_JOINTS + [FINGER_JOINT], ARM_KP + [FINGER_KP], ARM_KV + [FINGER_KV],
                                ARM_FMAX + [FINGER_FMAX]):
        lo, hi = float(limits[jn].get("lower")), float(limits[jn].get("upper"))
        kv_attr = f' kv="{kv!r}"' if kv_mode == "actuator" else ""
        out.append(f'    <position name="act_{jn}" joint="{jn}" kp="{kp!r}"{kv_attr} ctrllimited="true" '
                   f'ctrlrange="{lo!r} {hi!r}" forcelimited="true" forcerange="{-fmax!r} {fmax!r}"/>')
    out.append("  </actuator>")
    out.append("</mujoco>")
    return "\n".join(out) + "\n"


def compile_model(baxter, cabinet, dt, integrator, kv_mode, mimic_solref="", mimic_solimp=""):
    """kv_mode 'auto': actuator kv, except with Euler (whose implicit damping covers joint damping
    only, so a stiff actuator kv would be explicit) or where the MuJoCo version lacks position/kv."""
    if kv_mode == "auto":
        kv_mode = "damping" if integrator == "Euler" else "actuator"
    xml = build_mjcf(baxter, cabinet, dt, integrator, kv_mode, mimic_solref, mimic_solimp)
    try:
        return mujoco.MjModel.from_xml_string(xml), xml, kv_mode
    except ValueError as err:
        if kv_mode == "actuator" and "kv" in str(err):
            xml = build_mjcf(baxter, cabinet, dt, integrator, "damping", mimic_solref, mimic_solimp)
            return mujoco.MjModel.from_xml_string(xml), xml, "damping"
        raise


# ----------------------------------------------------------------------------------------------
# Initial grasp.
# ----------------------------------------------------------------------------------------------
def ik(m, d, site_id, qadr, dofadr, lo, hi, p_des, r_des, seeds, iters=400, damping=1e-2):
    q_des = mat_to_quat(r_des)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    best = (np.inf, None, np.inf, np.inf)
    for seed in seeds:
        q = np.clip(np.array(seed, dtype=float), lo, hi)
        for _ in range(iters):
            d.qpos[qadr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            e_p = p_des - d.site_xpos[site_id]
            q_cur, q_neg, q_err, e_r = mat_to_quat(d.site_xmat[site_id].reshape(3, 3)), np.zeros(4), np.zeros(4), np.zeros(3)
            mujoco.mju_negQuat(q_neg, q_cur)
            mujoco.mju_mulQuat(q_err, q_des, q_neg)
            mujoco.mju_quat2Vel(e_r, q_err, 1.0)  # world-frame rotation vector, current -> desired
            err = math.sqrt(e_p @ e_p + (0.1 * e_r) @ (0.1 * e_r))
            if err < best[0]:
                best = (err, q.copy(), float(np.linalg.norm(e_p)), float(np.linalg.norm(e_r)))
            if np.linalg.norm(e_p) < 1e-6 and np.linalg.norm(e_r) < 1e-5:
                break
            mujoco.mj_jacSite(m, d, jacp, jacr, site_id)
            jac = np.vstack([jacp[:, dofadr], jacr[:, dofadr]])
            e = np.concatenate([e_p, e_r])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + damping ** 2 * np.eye(6), e)
            n = np.linalg.norm(dq)
            if n > 0.2:
                dq *= 0.2 / n
            q = np.clip(q + dq, lo, hi)
        if best[2] < 1e-5 and best[3] < 1e-4:
            break
    return best


def step_n(m, d, n):
    """mj_step n times; one binding call where the bindings take nstep."""
    try:
        mujoco.mj_step(m, d, n)
    except TypeError:
        for _ in range(n):
            mujoco.mj_step(m, d)


def make_grasp(m, args, log):
    d = mujoco.MjData(m)
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "grip_site")
    handle_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "handle_site")
    arm = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
    qadr, dofadr = m.jnt_qposadr[arm], m.jnt_dofadr[arm]
    lo, hi = m.jnt_range[arm, 0], m.jnt_range[arm, 1]
    lf = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, FINGER_JOINT)
    rf = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "right_gripper_r_finger_joint")
    f_open = m.jnt_range[lf, 1]

    # Gripper open, drawer closed.
    d.qpos[:] = m.qpos0
    d.qpos[m.jnt_qposadr[lf]], d.qpos[m.jnt_qposadr[rf]] = f_open, -f_open
    mujoco.mj_kinematics(m, d)

    # Target orientation: gripper z along world -x (approach), gripper y along world +z.
    z_axis, y_axis = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    r_des = np.column_stack([np.cross(y_axis, z_axis), y_axis, z_axis])

    # Fingertip: the farthest pad point along the gripper z axis, relative to the endpoint site.
    r_site = d.site_xmat[site].reshape(3, 3)
    tip = -np.inf
    for gname in ("l_finger_pad", "r_finger_pad"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, gname)
        local = r_site.T @ (d.geom_xpos[g] - d.site_xpos[site])
        tip = max(tip, local[2] + m.geom_size[g, 2])

    # Bar axis point at the grasp y; the endpoint sits (depth - tip) beyond it along the approach.
    bar = d.site_xpos[handle_site].copy()
    bar_point = np.array([bar[0], args.grasp_y, bar[2]])
    p_des = bar_point + z_axis * (args.grasp_depth - tip)

    seeds = [[1.0, -0.6, 0.0, 1.2, 0.0, 1.0, 0.0], [0.8, -0.3, 0.0, 0.9, 0.0, 0.9, 0.0],
             [1.2, -0.8, 0.5, 1.5, -0.5, 1.2, 0.0], [0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0]]
    rng = np.random.default_rng(12345)
    seeds += [lo + (hi - lo) * rng.uniform(0.2, 0.8, size=7) for _ in range(30)]
    err, q_arm, ep, er = ik(m, d, site, qadr, dofadr, lo, hi, p_des, r_des, seeds)
    if ep > 1e-4 or er > 1e-3:
        raise SystemExit(f"IK failed: position error {ep:.2e} m, orientation error {er:.2e} rad")

    # Start: arm at the IK pose, gripper open, at rest; targets = IK pose, gripper closed (0).
    mujoco.mj_resetData(m, d)
    d.qpos[qadr] = q_arm
    d.qpos[m.jnt_qposadr[lf]], d.qpos[m.jnt_qposadr[rf]] = f_open, -f_open
    d.ctrl[:len(ARM_JOINTS)] = q_arm
    d.ctrl[len(ARM_JOINTS)] = 0.0
    mujoco.mj_forward(m, d)
    settle = int(round(args.settle / m.opt.timestep))
    step_n(m, d, settle)
    mujoco.mj_forward(m, d)

    bar_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, HANDLE_GEOM)
    on_bar = sum(1 for i in range(d.ncon) if bar_geom in (d.contact[i].geom1, d.contact[i].geom2))
    info = {
        "ik_q": [round(float(x), 6) for x in q_arm],
        "ik_pos_err_m": ep, "ik_rot_err_rad": er,
        "endpoint_target": [round(float(x), 6) for x in p_des],
        "bar_axis_world": [round(float(x), 6) for x in bar],
        "fingertip_beyond_endpoint_m": round(float(tip), 6),
        "settle_s": settle * m.opt.timestep,
        "ncon_after_close": int(d.ncon),
        "ncon_on_handle_bar": on_bar,
        "finger_q_after_close": round(float(d.qpos[m.jnt_qposadr[lf]]), 6),
        "drawer_q_after_close": round(float(d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, DRAWER_JOINT)]]), 6),
        "endpoint_drift_m": round(float(np.linalg.norm(d.site_xpos[site] - p_des)), 6),
    }
    log(f"grasp: IK err {ep:.1e} m / {er:.1e} rad; after {info['settle_s']:.3f} s closing: "
        f"ncon = {d.ncon} ({on_bar} on the handle bar), finger q = {info['finger_q_after_close']:.5f} m")
    if d.ncon <= 0:  # explicit check (an assert would vanish under python -O)
        raise SystemExit("no contacts after closing the gripper on the handle")
    return d, q_arm, info


def action_targets(rng, q0, lo, hi, k, control_dt, finger, episode=0):
    """Random-walk arm targets (open loop: they do not depend on the state), gripper closed.
    With episode > 0 the walk restarts from q0 every `episode` env steps (with the state reset)."""
    noise = rng.uniform(-1.0, 1.0, size=(k, len(q0))) * ACTION_RATE * control_dt
    out = np.empty((k, len(q0) + 1))
    q = np.array(q0, dtype=float)
    for i in range(k):
        if episode and i and i % episode == 0:
            q = np.array(q0, dtype=float)
        q = np.clip(q + noise[i], lo, hi)
        out[i, :-1] = q
    out[:, -1] = finger
    return out


# ----------------------------------------------------------------------------------------------
# Benchmark.
# ----------------------------------------------------------------------------------------------
def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dt", type=float, default=1.0 / 600.0, help="physics step [s] (default 1/600)")
    ap.add_argument("--substeps", type=int, default=10, help="physics steps per env step (default 10)")
    ap.add_argument("--integrator", default="implicitfast", choices=["Euler", "implicit", "implicitfast", "RK4"])
    ap.add_argument("--kv-mode", default="auto", choices=["auto", "actuator", "damping"],
                    help="where the actuator kv goes (auto: actuator kv, joint damping for Euler)")
    ap.add_argument("--steps", "-K", type=int, default=2000, help="env steps per timed repeat")
    ap.add_argument("--repeats", "-R", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=200, help="untimed env steps before timing")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--settle", type=float, default=0.5, help="seconds of gripper closing before timing")
    ap.add_argument("--grasp-depth", type=float, default=0.025,
                    help="bar axis distance from the fingertips along the approach [m]")
    ap.add_argument("--grasp-y", type=float, default=0.01, help="world y of the grasp point on the bar")
    ap.add_argument("--mimic-solref", default="0.004 1",
                    help="solref of the finger mimic equality ('default': MuJoCo's default, a soft coupling)")
    ap.add_argument("--mimic-solimp", default="0.99 0.999 0.001",
                    help="solimp of the finger mimic equality ('default': MuJoCo's default)")
    ap.add_argument("--episode-steps", type=int, default=0,
                    help="reset to the grasp state every N env steps inside the timed loop (0: never)")
    ap.add_argument("--rollout-batch", type=int, default=8, help="initial states per mujoco.rollout call (0: skip)")
    ap.add_argument("--baxter-urdf", default=os.path.join(ROOT, "assets", "baxter", "baxter.urdf"))
    ap.add_argument("--cabinet-urdf", default=os.path.join(ROOT, "assets", "cabinet", "cabinet.urdf"))
    ap.add_argument("--dump-xml", metavar="PATH", help="write the generated MJCF to PATH")
    ap.add_argument("--json", action="store_true", help="print only the JSON line on stdout")
    args = ap.parse_args()

    log = (lambda s: print(s, file=sys.stderr)) if args.json else print
    solref = "" if args.mimic_solref == "default" else args.mimic_solref
    solimp = "" if args.mimic_solimp == "default" else args.mimic_solimp
    m, xml, kv_mode = compile_model(Urdf(args.baxter_urdf), Urdf(args.cabinet_urdf), args.dt, args.integrator,
                                    args.kv_mode, solref, solimp)
    if args.dump_xml:
        with open(args.dump_xml, "w") as f:
            f.write(xml)

    d, q_arm, grasp = make_grasp(m, args, log)
    control_dt = args.dt * args.substeps
    arm = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
    lo, hi = m.jnt_range[arm, 0], m.jnt_range[arm, 1]

    state_spec = getattr(mujoco.mjtState, "mjSTATE_INTEGRATION", mujoco.mjtState.mjSTATE_FULLPHYSICS)
    full_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.zeros(mujoco.mj_stateSize(m, state_spec))
    mujoco.mj_getState(m, d, start, state_spec)
    start_full = np.zeros(mujoco.mj_stateSize(m, full_spec))
    mujoco.mj_getState(m, d, start_full, full_spec)
    start_warm = d.qacc_warmstart.copy()

    def reset():
        mujoco.mj_setState(m, d, start, state_spec)
        d.qacc_warmstart[:] = start_warm
        mujoco.mj_forward(m, d)

    substeps = args.substeps
    try:
        mujoco.mj_step(m, d, 1)  # does this version take nstep?
        step = mujoco.mj_step
    except TypeError:
        step = lambda m_, d_, n: [mujoco.mj_step(m_, d_) for _ in range(n)]

    episode = args.episode_steps

    def run(targets):
        ctrl = d.ctrl
        ncon_sum, ncon_max, with_contact = 0, 0, 0
        for k in range(targets.shape[0]):
            if episode and k and k % episode == 0:
                reset()
            ctrl[:] = targets[k]
            step(m, d, substeps)
            n = d.ncon
            ncon_sum += n
            if n:
                with_contact += 1
                if n > ncon_max:
                    ncon_max = n
        return ncon_sum, ncon_max, with_contact

    # Warm-up, then R timed repeats, each from the grasp state with the same action sequence.
    reset()
    run(action_targets(np.random.default_rng(args.seed + 1), q_arm, lo, hi, args.warmup, control_dt, 0.0,
                       args.episode_steps))
    targets = action_targets(np.random.default_rng(args.seed), q_arm, lo, hi, args.steps, control_dt, 0.0,
                             args.episode_steps)
    rates, ncon_mean, ncon_max, diverged = [], 0.0, 0, False
    warn_before = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number)
    for _ in range(args.repeats):
        reset()
        t0 = time.perf_counter()
        ns, nm, nc = run(targets)
        t1 = time.perf_counter()
        rates.append(args.steps / (t1 - t0))
        ncon_mean, ncon_max, frac_contact = ns / args.steps, max(ncon_max, nm), nc / args.steps
        diverged |= not bool(np.all(np.isfinite(d.qpos)))
    bad_qacc = int(d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) - warn_before
    drawer_q = float(d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, DRAWER_JOINT)]])
    env_rate = statistics.median(rates)

    result = {
        "engine": "mujoco",
        "mujoco_version": mujoco.__version__,
        "env_steps_per_s": round(env_rate, 2),
        "physics_steps_per_s": round(env_rate * substeps, 2),
        "us_per_physics_step": round(1e6 / (env_rate * substeps), 3),
        "physics_dt": args.dt,
        "substeps": substeps,
        "control_dt": control_dt,
        "integrator": args.integrator,
        "solver": mujoco.mjtSolver(m.opt.solver).name,
        "cone": mujoco.mjtCone(m.opt.cone).name,
        "kv_mode": kv_mode,
        "threads": 1,
        "nq": m.nq, "nv": m.nv, "nu": m.nu, "nbody": m.nbody, "ngeom": m.ngeom,
        "npair": m.npair, "neq": m.neq,
        "mean_ncon": round(ncon_mean, 3),
        "max_ncon": ncon_max,
        "frac_env_steps_with_contact": round(frac_contact, 4),
        "episode_steps": args.episode_steps,
        "mimic_solref": args.mimic_solref,
        "mimic_solimp": args.mimic_solimp,
        "env_steps": args.steps,
        "repeats": args.repeats,
        "warmup_env_steps": args.warmup,
        "env_steps_per_s_all": [round(r, 2) for r in rates],
        "seed": args.seed,
        "drawer_q_end": round(drawer_q, 5),
        "diverged": diverged,
        "bad_qacc_warnings": bad_qacc,
        "grasp": grasp,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
    }

    # Optional: mujoco.rollout, several initial states (one per batch entry), one thread.
    if args.rollout_batch > 0:
        try:
            from mujoco import rollout as mj_rollout
        except ImportError:
            mj_rollout = None
        if mj_rollout is not None:
            try:
                nb, nstep = args.rollout_batch, args.steps * substeps
                ctrl = np.stack([np.repeat(action_targets(np.random.default_rng(args.seed + 100 + b), q_arm, lo, hi,
                                                          args.steps, control_dt, 0.0), substeps, axis=0)
                                 for b in range(nb)])
                init = np.tile(start_full, (nb, 1))
                warm = np.tile(start_warm, (nb, 1))
                state_out = np.empty((nb, nstep, start_full.size))
                sens_out = np.empty((nb, nstep, m.nsensordata))
                rd = mujoco.MjData(m)
                if hasattr(mj_rollout, "Rollout"):
                    pool = mj_rollout.Rollout(nthread=0)  # no pool: runs on the calling thread
                    call = lambda: pool.rollout(m, rd, init, ctrl, initial_warmstart=warm,
                                                state=state_out, sensordata=sens_out)
                else:
                    call = lambda: mj_rollout.rollout(m, rd, init, ctrl, initial_warmstart=warm,
                                                      state=state_out, sensordata=sens_out)
                call()  # warm-up
                rrates = []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    call()
                    rrates.append(nb * args.steps / (time.perf_counter() - t0))
                result["rollout_env_steps_per_s"] = round(statistics.median(rrates), 2)
                result["rollout_physics_steps_per_s"] = round(statistics.median(rrates) * substeps, 2)
                result["rollout_batch"] = nb
                result["rollout_threads"] = 1
                result["rollout_env_steps_per_s_all"] = [round(r, 2) for r in rrates]
                result["rollout_diverged"] = not bool(np.all(np.isfinite(state_out[:, -1])))
            except Exception as err:  # optional measurement: report and carry on
                result["rollout_error"] = f"{type(err).__name__}: {err}"
        else:
            result["rollout_error"] = "mujoco.rollout not available in this version"

    if not args.json:
        print(f"MuJoCo {mujoco.__version__}, {args.integrator}, dt = {args.dt:.6g} s x {substeps} substeps "
              f"(control dt {control_dt:.6g} s); nq {m.nq}, nv {m.nv}, nu {m.nu}, {m.npair} contact pairs")
        print(f"env steps/s (median of {args.repeats} x {args.steps}): {env_rate:,.0f}  "
              f"= {env_rate * substeps:,.0f} physics steps/s ({1e6 / (env_rate * substeps):.2f} us/step); "
              f"mean ncon {ncon_mean:.2f}, max {ncon_max}")
        if "rollout_env_steps_per_s" in result:
            print(f"mujoco.rollout, {result['rollout_batch']} states, 1 thread: "
                  f"{result['rollout_env_steps_per_s']:,.0f} env steps/s")
        elif "rollout_error" in result:
            print(f"mujoco.rollout skipped: {result['rollout_error']}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
