"""`simtwin deploy` against a family of MuJoCo Baxter stand-ins over ROS 1 (not part of `cargo test`).

Each member is the stand-in of `mujoco_deploy.py` with another gripper, sensor or handle, in the
ways real grippers differ:

- `baxter`: MuJoCo's pads hold the bar by friction (no-slip pass), Baxter's noisy wrench estimate
  with a standing bias, the model's handle (the stand-in of the README's tables);
- `radius15-tared`: the gripper holds the bar only if it closes with the bar's axis within 1.5 cm of
  the point between the pads (the pads pass through it otherwise), and a tared wrist sensor: no bias,
  no noise (the stand-in of the report that the -6 cm case cycled on);
- `slip`: a friction grasp that can slip: no no-slip pass, pad friction 0.4;
- `thin`, `thick`: the handle's radius x0.8 and x1.25, Baxter's sensor;
- `radius10-noisy`: holds within 1.0 cm only, Baxter's sensor with twice its noise and a 5 N bias.

The module's rules were chosen looking at `baxter` and `radius15-tared` (DESIGN); the others are
reported only (REPORT). One case per (member, offset, episode, with/without the module), each a MuJoCo
node and a deploy over a real master on a free loopback port.

    ~/venv-mj/bin/python tests/external/deploy_family.py --twin RUN/twin --members slip,thin,thick \\
        --offsets-cm=-8,-6,-4,-2,0,2,4,6,8 --episodes 1 --seed 901
"""

import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import mujoco_deploy as mdp  # noqa: E402

MEMBERS = {
    "baxter": {},
    "radius15-tared": {"grasp": "radius", "grasp_radius": 0.015, "force_bias": 0.0, "wrench_noise": 0.0},
    "slip": {"noslip": 0, "pad_friction": 0.4},
    "thin": {"handle_scale": 0.8},
    "thick": {"handle_scale": 1.25},
    "radius10-noisy": {"grasp": "radius", "grasp_radius": 0.010, "force_bias": 5.0, "wrench_noise": 2 * mdp.NOISE["wrench"]},
}
DESIGN = ["baxter", "radius15-tared"]
REPORT = ["slip", "thin", "thick", "radius10-noisy"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--twin", required=True, help="the Twin-Net")
    ap.add_argument("--run", help="a training run whose SAC policy deploy runs (default: the demonstration)")
    ap.add_argument("--members", default=",".join(REPORT))
    ap.add_argument("--offsets-cm", default="-8,-6,-4,-2,0,2,4,6,8")
    ap.add_argument("--across-cm", default="0", help="sideways offsets, each with every offset along the axis")
    ap.add_argument("--yaw-deg", default="0", help="the cabinet's yaws about its base, each with every offset above")
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=900)
    ap.add_argument("--only-module", action="store_true")
    ap.add_argument("--json-out", help="append every case as a JSON line to this file")
    args = ap.parse_args()
    rows = []
    with mdp.harness("simtwin-deploy-family-") as (work, msgs, start, env):
        for name in args.members.split(","):
            case_args = argparse.Namespace(run=args.run, twin=args.twin, member=MEMBERS[name])
            os.makedirs(os.path.join(work, name), exist_ok=True)
            for offset, across, yaw in mdp.placements(args):
                for episode in range(args.episodes):
                    for with_module in ([True] if args.only_module else [False, True]):
                        case_args.seed = args.seed
                        r = mdp.run_case(case_args, os.path.join(work, name), env, start, msgs, offset, with_module, episode,
                                         across, yaw)
                        r["member"] = name
                        rows.append(r)
                        print(json.dumps(r), flush=True)
                        if args.json_out:
                            with open(args.json_out, "a") as f:
                                f.write(json.dumps(r) + "\n")
    summarize(rows)
    print(f"data in {work}")


def same_place(a, b):
    return all(a.get(k, 0.0) == b.get(k, 0.0) for k in ("offset", "across", "yaw_deg"))


def summarize(rows):
    for name in dict.fromkeys(r["member"] for r in rows):
        sel = [r for r in rows if r["member"] == name]
        role = "design" if name in DESIGN else "report"
        print(f"{name} ({role}):")
        for with_module in [False, True]:
            mine = [r for r in sel if r["module"] == with_module]
            if mine:
                print(f"  {'with' if with_module else 'without'} the module: {mdp.by_placement(mine)}")
        est = [r["estimate"] for r in sel if r["module"] and r.get("estimate")]
        lost = [r for r in sel if r["module"] and not r["success"]
                and any(o["success"] and not o["module"] and same_place(o, r) and o["episode"] == r["episode"] for o in sel)]
        print(f"  truth inside the estimate: {sum(e['truth_allowed'] for e in est)}/{len(est)}; "
              f"nominal model handed back: {sum(e['gave_up'] is not None for e in est)}; lost to the module: {len(lost)}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--summarize":
        summarize([json.loads(line) for f in sys.argv[2:] for line in open(f)])
    else:
        main()
