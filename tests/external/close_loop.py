"""From a robot that fails to one that opens the drawer: the whole loop against a MuJoCo Baxter over ROS
whose robot hides effects that the twin's model lacks (not part of `cargo test`).

For every case, on a fresh ROS master, with the stand-in of `mujoco_deploy.py` (its own contact
model, servos, gravity compensation and wrench estimate) and the cabinet at its nominal place:

1. before: `simtwin deploy --policy demo` (or `--run RUN`, a learned policy) with the nominal model,
   with the Twin module and without;
2. `simtwin excite --play ros` on the robot, recording its session.bag;
3. `simtwin diagnose --measured session.bag`, which writes the corrected `model.toml`;
4. after: `simtwin deploy --config model.toml`, with the module and without.

It prints the successes before and after with Wilson 95% intervals and the share of the gap closed,
(after - before) / (reference - before), where the reference is the clean robot's nominal success
measured in the same run (case `none`; 1 if it was not run). Cases are marked `dev` (the settings of
the loop were chosen while looking at them) or `held` (looked at only for the report).

    ~/venv-mj/bin/python tests/external/close_loop.py --twin RUN/twin --episodes 5          # every case
    ~/venv-mj/bin/python tests/external/close_loop.py --twin RUN/twin gravcomp-0.7 none     # some
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import mujoco_deploy as mdp  # noqa: E402

# name -> (effects hidden in the robot, in mujoco_diagnose.CASES' form; dev or held)
CASES = {
    "none": ({}, "dev"),
    "gravcomp-0.7": ({"gravcomp": 0.7}, "dev"),
    "payload-2.5": ({"payload": 2.5}, "dev"),
    "gravcomp-0.75": ({"gravcomp": 0.75}, "held"),
    "payload-2.0+gravcomp-0.85": ({"payload": 2.0, "gravcomp": 0.85}, "held"),
    "payload-1.5+delay-60ms": ({"payload": 1.5, "delay": 0.06}, "held"),
    "gravcomp-0.8+damping-e1": ({"gravcomp": 0.8, "damping": ("right_e1", 4.0)}, "held"),
}


def wilson(k, n, z=1.96):
    """The Wilson score interval of k successes in n (as fractions)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


def rate(rows):
    k, n = sum(r["success"] for r in rows), len(rows)
    lo, hi = wilson(k, n)
    return {"k": k, "n": n, "rate": k / n if n else float("nan"), "ci95": [round(lo, 2), round(hi, 2)]}


def excite(args, work, env, start, msgs, name, hidden):
    """Plays `simtwin excite` on the stand-in with `hidden` and returns its session.bag."""
    out = os.path.join(work, f"excite-{name}")
    result = out + ".node.json"
    node_args = ["--offset", "0.0", "--seed", str(args.seed), "--member", json.dumps(args.member),
                 "--hidden", json.dumps(hidden)]
    with mdp.stand_in(node_args, result, msgs, start, env, f"excite {name}"):
        run = subprocess.run([mdp.BIN, "excite", "--play", "ros", "--out", out], env=env, capture_output=True, text=True)
        if run.returncode != 0:
            raise RuntimeError(f"excite {name} failed: {run.stderr.strip().splitlines()[-1:]}")
    return os.path.join(out, "session.bag")


def named_effects(rep):
    """What a diagnose report named: (effect, joint, its parameters rounded)."""
    return [(e["name"], e.get("joint"), {k: round(v, 4) for k, v in e["params"].items()}) for e in rep["effects"]]


def diagnose(work, name, bag):
    """`simtwin diagnose` on the session; its corrected model.toml and what it named."""
    out = os.path.join(work, f"diagnose-{name}")
    t0 = time.monotonic()
    run = subprocess.run([mdp.BIN, "diagnose", "--measured", bag, "--out", out], capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"diagnose {name} failed: {run.stderr.strip().splitlines()[-1:]}")
    rep = json.load(open(os.path.join(out, "report.json")))
    named = named_effects(rep)
    return os.path.join(out, "model.toml"), named, rep.get("verdict"), round(time.monotonic() - t0, 1)


def deployments(args, work, env, start, msgs, hidden, config, tag):
    """`episodes` deployments with the module and as many without, with the twin's model `config`."""
    runner = argparse.Namespace(**vars(args))
    runner.hidden, runner.config = hidden, config
    rows = []
    for episode in range(args.episodes):
        for with_module in (False, True):
            sub = os.path.join(work, tag)
            os.makedirs(sub, exist_ok=True)
            r = dict(mdp.run_case(runner, sub, env, start, msgs, 0.0, with_module, episode), phase=tag)
            print(json.dumps(r), flush=True)
            rows.append(r)
    return rows


def case_row(name, rows, named, verdict):
    """One case's summary from its deployments (`rows`, tagged with their `phase`) and diagnosis."""
    hidden, role = CASES[name]
    row = {"case": name, "role": role, "hidden": hidden, "named": named, "verdict": verdict}
    for tag in ("before", "after"):
        for module in (True, False):
            sel = [r for r in rows if r["phase"] == f"{name}-{tag}" and r["module"] == module]
            key = f"{tag}_{'with' if module else 'without'}"
            row[key] = rate(sel)
            row[f"{key}_openings"] = [r["opening"] for r in sel]
            hand = sorted(r["hand_mm_p50"] for r in sel if r.get("hand_mm_p50") is not None)
            row[f"{key}_hand_mm"] = round(hand[len(hand) // 2], 1) if hand else None
            row[f"{key}_corrections"] = sum(r["corrections"] for r in sel)
    return row


def print_table(summary):
    clean = next((r for r in summary if r["case"] == "none"), None)
    print(f"\n{'case':28} {'role':5} {'named':44} {'before w/ | w/o':30} {'after w/ | w/o':30} gap closed w/ | w/o")
    for r in summary:
        closed = []
        for module in ("with", "without"):
            b, a = r[f"before_{module}"], r[f"after_{module}"]
            ref = clean[f"before_{module}"]["rate"] if clean else 1.0
            closed.append("-" if ref - b["rate"] <= 0 else f"{(a['rate'] - b['rate']) / (ref - b['rate']):.2f}")
        named = ", ".join(f"{n}{'(' + j + ')' if j else ''} {list(p.values())}" for n, j, p in r["named"]) or "nothing"
        fmt = lambda x: f"{x['k']}/{x['n']} {x['ci95']}"
        print(f"{r['case']:28} {r['role']:5} {named[:44]:44} {fmt(r['before_with'])} | {fmt(r['before_without'])}   "
              f"{fmt(r['after_with'])} | {fmt(r['after_without'])}   {' | '.join(closed)}")


def from_logs(paths):
    """The summary rebuilt from what earlier runs printed (their JSON lines), cases in order of appearance."""
    rows, diagnoses = {}, {}
    for path in paths:
        for line in open(path):
            try:
                r = json.loads(line)
            except ValueError:
                continue
            if "named" in r:
                diagnoses[r["case"]] = r
            elif "phase" in r:
                # A later log's run of the same deployment replaces an earlier one's.
                rows[(r["phase"], r["module"], r["episode"])] = r
    return [case_row(c, list(rows.values()), d["named"], d["verdict"]) for c, d in diagnoses.items()]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cases", nargs="*", help=f"cases to run (default all): {', '.join(CASES)}")
    ap.add_argument("--twin", help="the Twin-Net for the module (default: the run's)")
    ap.add_argument("--run", help="a training run whose SAC policy deploy runs (default: the demonstration)")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--seed", type=int, default=900)
    ap.add_argument("--member", default="{}", help="the stand-in's gripper, sensor and handle (JSON; MEMBER_DEFAULTS)")
    ap.add_argument("--out", help="where the summary JSON goes (default: the work folder)")
    ap.add_argument("--from-log", nargs="+", help="summarise the JSON lines earlier runs printed instead of running")
    ap.add_argument("--models", help="a folder of earlier diagnoses (diagnose-CASE/): deploy only after them, "
                                     "to measure a change of the deployment on the same corrected models")
    args = ap.parse_args()
    if args.from_log:
        summary = from_logs(args.from_log)
        print_table(summary)
        if args.out:
            os.makedirs(args.out, exist_ok=True)
            json.dump(summary, open(os.path.join(args.out, "close_loop.json"), "w"), indent=1)
        return
    args.member = json.loads(args.member)
    args.twin = args.twin or (os.path.join(args.run, "twin") if args.run else None)
    if not args.twin:
        sys.exit("give --twin (a Twin-Net) or --run (a main-job run holding one)")
    names = args.cases or list(CASES)
    summary = []
    with mdp.harness("simtwin-close-loop-") as (work, msgs, start, env):
        for name in names:
            hidden, _ = CASES[name]
            if args.models:
                rows, folder = [], os.path.join(args.models, f"diagnose-{name}")
                model, rep = os.path.join(folder, "model.toml"), json.load(open(os.path.join(folder, "report.json")))
                named = named_effects(rep)
                verdict, seconds = rep.get("verdict"), None
            else:
                rows = deployments(args, work, env, start, msgs, hidden, None, f"{name}-before")
                bag = excite(args, work, env, start, msgs, name, hidden)
                model, named, verdict, seconds = diagnose(work, name, bag)
            print(json.dumps({"case": name, "named": named, "verdict": verdict, "diagnose_s": seconds}), flush=True)
            rows += deployments(args, work, env, start, msgs, hidden, model, f"{name}-after")
            summary.append(case_row(name, rows, named, verdict))
    print_table(summary)
    path = os.path.join(args.out or work, "close_loop.json")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    json.dump(summary, open(path, "w"), indent=1)
    print(f"summary in {path}; data in {work}")


if __name__ == "__main__":
    main()
