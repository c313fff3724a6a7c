"""Reference values of the Franka Panda (fingers fixed) for armbus' tests, from pinocchio.

    python -m venv /tmp/pyenv && /tmp/pyenv/bin/pip install pin==4.1.0 example-robot-data==6.0.0
    /tmp/pyenv/bin/python tests/data/panda/generate.py > tests/data/panda/panda_reference.json

panda.urdf is example-robot-data 6.0.0's panda_description/urdf/panda.urdf, unmodified
(LICENSE.panda_description). The laws are evaluated here with numpy from pinocchio's M, J, J̇q̇
(explicit inverses), independently of armbus' implementation.
"""
import json
import os
import sys

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
URDF = os.path.join(HERE, "panda.urdf")
TIP = "panda_hand_tcp"
FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]

full = pin.buildModelFromUrdf(URDF)
lock = [full.getJointId(n) for n in FINGERS]
model = pin.buildReducedModel(full, lock, pin.neutral(full))
model.gravity.linear = np.array([0.0, 0.0, -9.81])
data = model.createData()
fid = model.getFrameId(TIP)
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def terms(q, qd):
    pin.forwardKinematics(model, data, q, qd, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, q)
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    g = pin.computeGeneralizedGravity(model, data, q)
    cqd = pin.rnea(model, data, q, qd, np.zeros(model.nv)) - g
    J = pin.getFrameJacobian(model, data, fid, LWA)
    pin.forwardKinematics(model, data, q, qd, np.zeros(model.nv))
    a = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
    jdqd = np.concatenate([a.linear, a.angular])
    T = data.oMf[fid]
    return M, cqd, g, J, jdqd, T.translation.copy(), T.rotation.copy()


q_ref = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])
_, _, _, _, _, p_ref, R_ref = terms(q_ref, np.zeros(7))
K = 200.0 * np.eye(6)
B = 80.0 * np.eye(6)
Kj = 20.0 * np.eye(7)
Bj = 2.0 * np.eye(7)
f = np.array([0.0, 0.0, 20.0, 0.0, 0.0, 0.0])

rng = np.random.default_rng(20261213)
cases = [("home_rest", q_ref.copy(), np.zeros(7))]
lo, hi = model.lowerPositionLimit, model.upperPositionLimit
for k in range(6):
    q = lo + (hi - lo) * (0.15 + 0.7 * rng.random(7))
    qd = rng.uniform(-1.0, 1.0, 7)
    cases.append((f"random_{k}", q, qd))

out = []
for name, q, qd in cases:
    M, cqd, g, J, jdqd, p, R = terms(q, qd)
    Minv = np.linalg.inv(M)
    Lam = np.linalg.inv(J @ Minv @ J.T)
    Jp = J.T @ np.linalg.inv(J @ J.T)
    N = np.eye(7) - Jp @ J
    NM = np.eye(7) - Minv @ J.T @ Lam @ J
    x = np.concatenate([p - p_ref, pin.log3(R @ R_ref.T)])
    fs = B @ (J @ qd) + K @ x
    ts = Bj @ qd + Kj @ (q - q_ref)
    eq19 = -M @ Jp @ J @ Minv @ J.T @ fs - M @ Jp @ jdqd - M @ N @ Minv @ ts
    eq20 = -J.T @ fs - J.T @ Lam @ jdqd - NM.T @ ts
    tau = rng.uniform(-5.0, 5.0, 7)
    qdd = pin.aba(model, data, q, qd, tau)
    out.append({
        "name": name, "q": q.tolist(), "qd": qd.tolist(),
        "tip_position": p.tolist(), "tip_rotation": R.tolist(),
        "M": M.tolist(), "Cqd": cqd.tolist(), "g": g.tolist(), "J": J.tolist(), "Jdot_qd": jdqd.tolist(),
        "Lambda": Lam.tolist(), "tau_test": tau.tolist(), "qdd_aba": qdd.tolist(),
        "pose_error": x.tolist(), "u": {"eq19": eq19.tolist(), "eq20": eq20.tolist()},
    })

json.dump({
    "meta": {
        "generator": f"tests/data/panda/generate.py (pinocchio {pin.__version__})",
        "urdf": "panda.urdf (example-robot-data 6.0.0), fingers panda_finger_joint1/2 locked at 0",
        "tip": TIP,
        "gravity": [0.0, 0.0, -9.81],
        "frames": "as dynamics_reference.json of the default arm: J LOCAL_WORLD_ALIGNED at the tip, linear rows first; Jdot_qd classical",
        "controller_inputs": "q_ref = home, x_ref = its tip pose; K = 200 I6, B = 80 I6, Kj = 20 I7, Bj = 2 I7; f* = B J qd + K x~, tau* = Bj qd + Kj (q - q_ref)",
        "qdd_aba": "pinocchio ABA with tau_test and gravity; the URDF's joint damping/friction are not in pinocchio's model",
        "seed": 20261213,
    },
    "q_ref": q_ref.tolist(), "p_ref": p_ref.tolist(), "R_ref": R_ref.tolist(),
    "cases": out,
}, sys.stdout, indent=1)
