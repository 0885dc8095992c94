"""Independent check of `simtwin dynamics` against Pinocchio (not part of `cargo test`).

    python3 -m venv venv && venv/bin/pip install pin numpy
    cargo build --release && venv/bin/python tests/external/pinocchio_dynamics.py

Draws 200 random states of the Baxter asset and prints the worst relative error (max |ours - ref| over
max |ref|) of the mass matrix, bias, gravity, qdd and link poses.
"""
import os
import json, subprocess, numpy as np, pinocchio as pin, sys
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.path.join(ROOT, "target/release/simtwin")
urdf = os.path.join(ROOT, "assets/baxter/baxter.urdf")
model = pin.buildModelFromUrdf(urdf)
data = model.createData()
names = [model.names[i] for i in range(1, model.njoints)]
out = subprocess.run([BIN,"dynamics","--joints"],capture_output=True,text=True).stdout.split()
assert names == out, (names, out)
rng = np.random.default_rng(0)
lines=[]; states=[]
for k in range(200):
    q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
    qd = rng.uniform(-2,2,model.nv); tau = rng.uniform(-5,5,model.nv)
    states.append((q,qd,tau)); lines.append(json.dumps({"q":q.tolist(),"qd":qd.tolist(),"tau":tau.tolist()}))
res = subprocess.run([BIN,"dynamics"],input="\n".join(lines),capture_output=True,text=True).stdout.strip().split("\n")
worst = {}
def rel(a,b):
    return np.max(np.abs(a-b))/max(np.max(np.abs(b)),1e-12)
for (q,qd,tau),line in zip(states,res):
    d=json.loads(line)
    M = pin.crba(model,data,q); M = np.triu(M)+np.triu(M,1).T
    b = pin.rnea(model,data,q,qd,np.zeros(model.nv))
    g = pin.computeGeneralizedGravity(model,data,q)
    qdd = pin.aba(model,data,q,qd,tau)
    pin.framesForwardKinematics(model,data,q)
    errs = {"M":rel(np.array(d["mass_matrix"]),M),"bias":rel(np.array(d["bias"]),b),"gravity":rel(np.array(d["gravity"]),g),"qdd":rel(np.array(d["qdd"]),qdd)}
    pe=0
    for name,p in d["link_poses"].items():
        fid = model.getFrameId(name, pin.FrameType.BODY)
        T = data.oMf[fid]
        pe=max(pe,np.max(np.abs(np.array(p["p"])-T.translation)))
        qw = pin.Quaternion(T.rotation); qq=np.array([qw.w,qw.x,qw.y,qw.z]); 
        if qq[0]<0: qq=-qq
        pe=max(pe,np.max(np.abs(np.array(p["quat_wxyz"])-qq)))
    errs["poses"]=pe
    for k,v in errs.items(): worst[k]=max(worst.get(k,0),v)
print("pinocchio", pin.__version__, "worst relative (max-abs / max|ref|) over 200 states:", worst)
