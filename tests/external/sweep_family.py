"""Diagnose on excitation sweeps from a family of robots that differ in structure: servo laws, wrench
conventions and engines (not part of `cargo test`).

Every member plays the sweep protocol of `mujoco_sweep.py` (the project's Baxter and cabinet, 2 s at
rest, 8 s of band-limited multi-sine, 2 s at rest, commands at 100 Hz on Baxter's topics, its sensor
noise) and hides the same cases: nothing (two sweeps) and 8 arm effects at two magnitudes, the `held`
cases of `mujoco_sweep.py` with their seeds. Members differ in how the robot is built:

| member | split | engine | servo | efforts | wrench |
|---|---|---|---|---|---|
| mj-filtered-baxter | dev | MuJoCo | PD, derivative on the velocity low-passed at 20 Hz, cogging | per-joint scale and offset | Baxter's estimate from the efforts |
| mj-pd-zoh-tared | dev | MuJoCo | PD, derivative on the measurement, commands held between ticks | as applied | external-only (tared): zero in free space |
| mj-pd-zoh-tared-after | dev | MuJoCo | as mj-pd-zoh-tared, each sample taken after its command acted for its tick | as applied | external-only (tared) |
| mj-ff-interp-wrist | dev (held until the interpolation was modelled) | MuJoCo | PD, derivative on the error with the command's rate fed forward, commands interpolated over each tick | as applied | wrist sensor carrying the gripper's load, untared |
| mj-pid-ratelimit-none | dev (held until the integral and the rate limit were modelled) | MuJoCo | PID (integral clamped), target rate-limited to 0.45 rad/s | as applied | none: not measured (CSV with empty wrench cells; the bag has no endpoint_state) |
| pybullet-pd-baxter | held | PyBullet 3.2.7 | PyBullet's own PD_CONTROL, Bullet's multibody and link damping | as applied | Baxter's estimate from the efforts |
| mj-pid-interp-filtered-wrist | held | MuJoCo | PID (integral 0.8 kp, clamped at a tenth of the limit), derivative on the velocity low-passed at 12 Hz, commands interpolated | per-joint scale and offset | wrist sensor carrying the gripper's load, untared |

Members are split by structure, not by seed: settings of `simtwin diagnose` may be chosen on the `dev`
members; the `held` members' servo laws, wrench conventions and engine are none of the dev ones, and
their figures are the ones to report. `mj-filtered-baxter` is `mujoco_sweep.py`'s own robot (its
simulation code is called). See `family_mujoco.py` and `family_pybullet.py` for each structure.

    ~/venv-mj/bin/pip install mujoco rosbags numpy pybullet==3.2.7
    cargo build --release
    ~/venv-mj/bin/python tests/external/sweep_family.py --out beds held            # every held member
    ~/venv-mj/bin/python tests/external/sweep_family.py --out beds mj-pd-zoh-tared  # one member
    ~/venv-mj/bin/python tests/external/sweep_family.py --out beds mj-pd-zoh-tared:none delay-30ms
    DIAGNOSE_ARGS=--wrench-from-sensor ~/venv-mj/bin/python tests/external/sweep_family.py --out beds dev
    ~/venv-mj/bin/python tests/external/sweep_family.py --out beds --simulate-only all

`--out DIR` keeps the recordings (`DIR/<member>/<case>.bag` and `.csv`) and `DIR/<member>/cases.json`
(the structure and each case's hidden effect, seed and expected answer); a later run on the same DIR
diagnoses them again without simulating (`--resimulate` forces it). Reports go to
`DIR/<member>/<tag>/<case>/report.json`, the tag being `--tag` or DIAGNOSE_ARGS. `--format csv|bag`
picks the file diagnose reads (default: the bag, the CSV for a member without a wrench). SIMTWIN=path
runs another build of the binary, DIAGNOSE_ARGS adds diagnose options.

It prints one line per case (named first, its parameter against the hidden value, the verdict) and a
summary per member: hidden effect named first, parameter within 20%, clean recordings that name no
effect (and, as `mujoco_sweep.py` counts them, also not called "within noise").
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import mujoco_diagnose as md  # noqa: E402
import mujoco_sweep as ms  # noqa: E402

bc = md.bc
EXTRA = os.environ.get("DIAGNOSE_ARGS", "").split()

MEMBERS = {
    "mj-filtered-baxter": {"split": "dev", "engine": "mujoco_sweep"},
    "mj-pd-zoh-tared": {
        "split": "dev", "engine": "mujoco",
        "structure": {"deriv": "measurement", "vel_filter_hz": None, "ki": None, "interp": "zoh", "rate_limit": None,
                      "cogging": False, "effort_cal": False, "wrench": "tared"},
    },
    "mj-pd-zoh-tared-after": {
        "split": "dev", "engine": "mujoco",
        "structure": {"deriv": "measurement", "vel_filter_hz": None, "ki": None, "interp": "zoh", "rate_limit": None,
                      "cogging": False, "effort_cal": False, "wrench": "tared", "sample": "after"},
    },
    "mj-ff-interp-wrist": {
        "split": "dev", "engine": "mujoco",
        "structure": {"deriv": "error_ff", "vel_filter_hz": None, "ki": None, "interp": "linear", "rate_limit": None,
                      "cogging": False, "effort_cal": False, "wrench": "wrist_tool"},
    },
    "mj-pid-ratelimit-none": {
        "split": "dev", "engine": "mujoco",
        "structure": {"deriv": "measurement", "vel_filter_hz": None,
                      # The integral's time constant 0.5 s; it may hold at most a fifth of the torque limit.
                      "ki": [2.0 * k for k in bc.ARM_KP], "ki_limit": [0.2 * f for f in bc.ARM_FMAX],
                      "interp": "zoh", "rate_limit": 0.45, "cogging": False, "effort_cal": False, "wrench": "none"},
    },
    "pybullet-pd-baxter": {"split": "held", "engine": "pybullet"},
    # Added after the structure stage learnt interpolation, integral terms and rate limits from the
    # two members above: their terms in a combination and at values none of them has, with a velocity
    # filter and the effort calibration of mj-filtered-baxter.
    "mj-pid-interp-filtered-wrist": {
        "split": "held", "engine": "mujoco",
        "structure": {"deriv": "measurement", "vel_filter_hz": 12.0,
                      # The integral's time constant 1.25 s; it may hold a tenth of the torque limit.
                      "ki": [0.8 * k for k in bc.ARM_KP], "ki_limit": [0.1 * f for f in bc.ARM_FMAX],
                      "interp": "linear", "rate_limit": None, "cogging": False, "effort_cal": True,
                      "wrench": "wrist_tool"},
    },
}
# The cases: mujoco_sweep.py's held set (two clean sweeps, 8 effects at two magnitudes), its seeds.
CASES = ms.SETS["held"]
JOINTS = bc.ARM_JOINTS + [bc.FINGER_JOINT]
WRENCH = ["fx", "fy", "fz", "tx", "ty", "tz"]


def simulate(member, name):
    (hidden, want), seed = CASES[name]
    spec = MEMBERS[member]
    t, cmds = ms.sweep(seed)
    if spec["engine"] == "mujoco_sweep":
        samples, clear = ms.simulate(md.build(hidden), hidden, t, cmds, seed)
    elif spec["engine"] == "mujoco":
        import family_mujoco
        samples, clear = family_mujoco.simulate(family_mujoco.build(hidden), hidden, t, cmds, seed, spec["structure"])
    elif spec["engine"] == "pybullet":
        import family_pybullet
        samples, clear = family_pybullet.simulate(hidden, t, cmds, seed)
    else:
        raise ValueError(spec["engine"])
    return t, cmds, samples, clear


def typestore():
    """ROS 1 types and bag connections for Baxter's topics, from the message definitions in msg/ (so
    that recordings can be written without the binary)."""
    import glob
    from types import SimpleNamespace
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    types = {}
    for f in sorted(glob.glob(os.path.join(md.ROOT, "msg", "baxter_core_msgs", "msg", "*.msg"))):
        types.update(get_types_from_msg(open(f).read(), "baxter_core_msgs/msg/" + os.path.basename(f)[:-4]))
    store.register(types)
    conns = []
    for topic, msgtype in (("/robot/joint_states", "sensor_msgs/msg/JointState"),
                           ("/robot/limb/right/joint_command", "baxter_core_msgs/msg/JointCommand"),
                           ("/robot/limb/right/endpoint_state", "baxter_core_msgs/msg/EndpointState")):
        msgdef, digest = store.generate_msgdef(msgtype)
        conns.append(SimpleNamespace(topic=topic, msgtype=msgtype, msgdef=SimpleNamespace(data=msgdef), digest=digest))
    return store, conns


def write_csv(path, samples, cmds):
    """The CSV `simtwin diagnose --measured` reads: empty wrench cells where the robot has no wrench."""
    cols = (["t"] + [f"cmd.{j}" for j in bc.ARM_JOINTS] + [f"q.{j}" for j in JOINTS] + [f"qd.{j}" for j in JOINTS]
            + [f"tau.{j}" for j in JOINTS] + WRENCH)
    f = lambda x: f"{float(x):.9g}"
    with open(path, "w") as out:
        out.write(",".join(cols) + "\n")
        for s, c in zip(samples, cmds):
            w = ["" for _ in WRENCH] if s["wrench"] is None else [f(x) for x in s["wrench"]]
            row = ([f"{s['t'] / 1e9:.3f}"] + [f(x) for x in c] + [f(x) for x in s["position"]] + [f(x) for x in s["velocity"]]
                   + [f(x) for x in s["effort"]] + w)
            out.write(",".join(row) + "\n")


def prepare(out, members, names, resimulate):
    """Simulates what `out` lacks; returns {member: cases.json content}."""
    store, conns = typestore()
    index = {}
    for member in members:
        folder = os.path.join(out, member)
        os.makedirs(folder, exist_ok=True)
        path = os.path.join(folder, "cases.json")
        spec = MEMBERS[member]
        meta = json.load(open(path)) if os.path.exists(path) else {}
        meta.update({"member": member, "split": spec["split"], "engine": spec["engine"],
                     "structure": spec.get("structure"), "cases": meta.get("cases", {})})
        for name in names:
            bag, csv = os.path.join(folder, f"{name}.bag"), os.path.join(folder, f"{name}.csv")
            if not resimulate and name in meta["cases"] and os.path.exists(bag) and os.path.exists(csv):
                continue
            (hidden, want), seed = CASES[name]
            t, cmds, samples, clear = simulate(member, name)
            ms.write_bag(bag, store, conns, samples, cmds)
            write_csv(csv, samples, cmds)
            meta["cases"][name] = {"seed": seed, "hidden": hidden, "want": want, "clearance_m": round(float(clear), 4),
                                   "wrench_measured": samples[0]["wrench"] is not None}
            json.dump(meta, open(path, "w"), indent=1)
            print(f"simulated {member}:{name} (clearance {clear:.3f} m)", flush=True)
        index[member] = meta
    return index


def diagnose(out, member, meta, names, tag, fmt):
    folder = os.path.join(out, member)
    rows = []
    for name in names:
        case = meta["cases"][name]
        want = tuple(case["want"]) if case["want"] is not None else None
        if want is not None and want[0] == "force_sensor_bias" and not case["wrench_measured"]:
            # A bias of a wrench nobody measured is in no channel: the recording is a clean one.
            want = None
        use = fmt or ("bag" if case["wrench_measured"] else "csv")
        rep_dir = os.path.join(folder, tag, name)
        run = subprocess.run([md.BIN, "diagnose", "--measured", os.path.join(folder, f"{name}.{use}"), "--out", rep_dir] + EXTRA,
                             capture_output=True, text=True)
        if run.returncode != 0:
            print(json.dumps({"member": member, "case": name, "ERROR": run.stderr.strip().splitlines()[-1:]}), flush=True)
            rows.append({"case": name, "clean": want is None, "first": False, "within": None, "no_effect": False, "ok": False})
            continue
        rep = json.load(open(os.path.join(rep_dir, "report.json")))
        ok, within = ms.judge(rep, want)
        found = [(e["name"], e.get("joint"), {k: round(v, 4) for k, v in e["params"].items()}) for e in rep["effects"]]
        first = found[0] if found else None
        got = None
        if want is not None and first is not None and want[2] in first[2]:
            got = first[2][want[2]]
        base = max(v / rep["noise"][k] for k, v in rep["gap_before"].items() if rep["noise"][k] > 0)
        row = {"case": name, "clean": want is None, "first": bool(ok) if want is not None else None,
               "within": bool(within) if within is not None else None, "no_effect": not rep["effects"], "ok": ok}
        rows.append(row)
        print(json.dumps({"member": member, "case": name, "named_first": first, "hidden": want,
                          "param": None if want is None else {"got": got, "hidden": want[3]},
                          "ok": ok, "within_20%": within, "outcome": rep["verdict"]["outcome"],
                          "nuisances": rep.get("nuisances"), "baseline_worst_x_noise": round(base, 1),
                          "seconds": rep["seconds"], "statement": rep["verdict"]["statement"]}), flush=True)
    hid = [r for r in rows if not r["clean"]]
    clean = [r for r in rows if r["clean"]]
    summary = {"member": member, "split": meta["split"], "tag": tag, "diagnose_args": EXTRA,
               "named_first": sum(bool(r["first"]) for r in hid), "within_20%": sum(bool(r["within"]) for r in hid),
               "effects": len(hid), "clean_no_effect": sum(r["no_effect"] for r in clean),
               "clean_no_effect_not_within_noise": sum(bool(r["ok"]) for r in clean), "clean": len(clean)}
    json.dump({"summary": summary, "rows": rows}, open(os.path.join(folder, tag, "summary.json"), "w"), indent=1)
    print(f"\n{member} ({meta['split']}): hidden effect named first {summary['named_first']} of {len(hid)}, "
          f"parameter within 20% {summary['within_20%']} of {len(hid)}; clean recordings naming no effect "
          f"{summary['clean_no_effect']} of {len(clean)} (and not 'within noise': "
          f"{summary['clean_no_effect_not_within_noise']}); reports in {os.path.join(folder, tag)}\n", flush=True)
    return summary


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="folder for the recordings and reports (kept; default: a new temporary folder)")
    ap.add_argument("--tag", help="name of the reports' subfolder (default: from DIAGNOSE_ARGS)")
    ap.add_argument("--format", choices=["bag", "csv"], help="the file diagnose reads (default: bag; csv without a wrench)")
    ap.add_argument("--simulate-only", action="store_true")
    ap.add_argument("--resimulate", action="store_true", help="simulate again even where the recording exists")
    ap.add_argument("select", nargs="*", help="dev, held, all, member names, or member:case (then case names)")
    a = ap.parse_args()
    members, names = [], []
    for s in a.select or ["all"]:
        if s in ("dev", "held", "all"):
            members += [m for m, v in MEMBERS.items() if s == "all" or v["split"] == s]
        elif s in MEMBERS:
            members.append(s)
        elif ":" in s and s.split(":")[0] in MEMBERS:
            members.append(s.split(":")[0])
            names.append(s.split(":")[1])
        elif s in CASES:
            names.append(s)
        else:
            ap.error(f"{s}: not a split, member or case (members: {', '.join(MEMBERS)}; cases: {', '.join(CASES)})")
    members = list(dict.fromkeys(members))
    names = list(dict.fromkeys(names)) or list(CASES)
    out = a.out or tempfile.mkdtemp(prefix="simtwin-family-")
    os.makedirs(out, exist_ok=True)
    tag = a.tag or (re.sub(r"[^A-Za-z0-9_.-]+", "_", "_".join(x.lstrip("-") for x in EXTRA)) or "default")
    index = prepare(out, members, names, a.resimulate)
    if a.simulate_only:
        print(f"recordings in {out}")
        return
    summaries = [diagnose(out, m, index[m], names, tag, a.format) for m in members]
    for s in summaries:
        print(f"{s['member']:24s} {s['split']:5s} named first {s['named_first']:2d}/{s['effects']}, "
              f"within 20% {s['within_20%']:2d}/{s['effects']}, clean no effect {s['clean_no_effect']}/{s['clean']}")
    print(f"data and reports in {out}")


if __name__ == "__main__":
    main()
