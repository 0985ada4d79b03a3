#!/usr/bin/env python3
"""Generate golden JSON fixtures for the flexbase Rust tests using Pinocchio.

This script is run BY HAND, from the repository root, after installing
Pinocchio's Python bindings:

    pip install pin numpy
    python3 tools/golden/pinocchio.py

It (re)writes the committed fixtures in ``crates/flexbase/tests/golden/``:

* ``bench_1p3.json``  -- models/bench_1p3.urdf (fixed base)
* ``bench_6p7.json``  -- models/bench_6p7.urdf (fixed base, first 3 joints prismatic)
* ``paper.json``      -- planar vertical-plane model built programmatically
* ``controller_paper.json`` -- the paper's compliance control law on "paper",
  written directly from the equations using Pinocchio kinematics/dynamics

CI does not need Python or Pinocchio: the Rust tests only read the committed
JSON files. All random inputs come from ``numpy.random.default_rng`` with fixed
seeds, so re-running with the same Pinocchio version reproduces the files
exactly (up to floating-point differences between library builds).

Conventions (all Pinocchio's):
* joint vectors are in Pinocchio DoF order (== URDF order here, asserted);
* ``frame_rotation`` is the world rotation of the frame, row-major;
* ``jacobian`` is getFrameJacobian(..., LOCAL_WORLD_ALIGNED): 6 x nv, rows
  linear xyz then angular xyz;
* ``joint_positions`` are world translations of data.oMi[1..] (joint frames);
* ``mass_matrix`` is crba() with the upper triangle mirrored to the lower one.

The script is named pinocchio.py; running it as a script is fine, but Python
puts this directory at sys.path[0], which would shadow the real ``pinocchio``
package, so it is removed before importing.
"""

import json
import math
import os
import sys
import xml.etree.ElementTree as ET

# This file is itself called pinocchio.py: make sure `import pinocchio` gets the
# installed package, not this script.
_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path = [p for p in sys.path if os.path.abspath(p or os.getcwd()) != _HERE]

import numpy as np  # noqa: E402
import pinocchio as pin  # noqa: E402

REPO = os.path.abspath(os.path.join(_HERE, "..", ".."))
MODELS = os.path.join(REPO, "models")
OUT = os.path.join(REPO, "crates", "flexbase", "tests", "golden")
GENERATOR = "pinocchio " + pin.__version__
FRAME = "tool"
N_CASES = 8
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def flist(x):
    """numpy array / scalar -> nested lists of plain Python floats."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return float(a)
    return a.tolist()


def urdf_joint_order(path):
    """Names and types of the movable joints, in URDF file order."""
    root = ET.parse(path).getroot()
    out = []
    for j in root.findall("joint"):
        if j.get("type") != "fixed":
            out.append((j.get("name"), j.get("type")))
    return out


def joint_names(model):
    """Joint names in DoF order (excluding 'universe'); checks 1 DoF each."""
    names = []
    for jid in range(1, model.njoints):
        j = model.joints[jid]
        assert j.nq == 1 and j.nv == 1, (model.names[jid], j.shortname())
        assert j.idx_v == jid - 1 and j.idx_q == jid - 1
        names.append(model.names[jid])
    assert model.nq == model.nv == len(names)
    return names


def frame_id(model, name):
    matches = [i for i, f in enumerate(model.frames) if f.name == name]
    assert len(matches) == 1, f"frame {name!r} found {len(matches)} times"
    return matches[0]


# ---------------------------------------------------------------- models ----


def load_urdf(name):
    path = os.path.join(MODELS, name + ".urdf")
    model = pin.buildModelFromUrdf(path)
    assert np.allclose(model.gravity.linear, [0.0, 0.0, -9.81])
    names = joint_names(model)
    urdf = urdf_joint_order(path)
    assert names == [n for n, _ in urdf], (names, urdf)
    kinds = [t for _, t in urdf]
    for jid, t in enumerate(kinds, start=1):
        short = model.joints[jid].shortname()
        if t == "prismatic":
            assert "Prismatic" in short or short.startswith("JointModelP"), short
        else:
            assert t == "revolute", t
            assert "Revolute" in short or short.startswith("JointModelR"), short
    return model, names, kinds


def build_paper():
    model = pin.Model()
    model.name = "paper"
    model.gravity = pin.Motion(np.array([0.0, -9.81, 0.0]), np.zeros(3))

    def add(parent, name, placement, mass, com):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, name)
        inertia = pin.Inertia(mass, np.array(com, dtype=float), np.zeros((3, 3)))
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        model.addJointFrame(jid)
        return jid

    rz90 = pin.utils.rotate("z", math.pi / 2)
    j0 = add(0, "base_tilt", pin.SE3(rz90, np.zeros(3)), 100.0, [1.0, 0.0, 0.0])
    j1 = add(j0, "joint1", pin.SE3(np.eye(3), np.array([1.0, 0.0, 0.0])), 5.0, [0.25, 0.0, 0.0])
    j2 = add(j1, "joint2", pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0])), 5.0, [0.25, 0.0, 0.0])
    j3 = add(j2, "joint3", pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0])), 2.5, [0.2, 0.0, 0.0])
    parent_frame = model.getFrameId("joint3", pin.FrameType.JOINT)
    model.addFrame(
        pin.Frame(
            FRAME,
            j3,
            parent_frame,
            pin.SE3(np.eye(3), np.array([0.2, 0.0, 0.0])),
            pin.FrameType.OP_FRAME,
        )
    )
    assert np.allclose(model.gravity.linear, [0.0, -9.81, 0.0])
    names = joint_names(model)
    assert names == ["base_tilt", "joint1", "joint2", "joint3"], names
    return model, names, ["revolute"] * 4


# -------------------------------------------------------------- dynamics ----


def evaluate(model, data, fid, q, v, a, tau):
    nv = model.nv
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    oMf = data.oMf[fid]
    J = pin.computeFrameJacobian(model, data, q, fid, LWA)
    assert J.shape == (6, nv)
    joint_positions = [flist(data.oMi[j].translation) for j in range(1, model.njoints)]

    g = pin.computeGeneralizedGravity(model, data, q).copy()
    pe = pin.computePotentialEnergy(model, data, q)
    M = pin.crba(model, data, q).copy()
    M = np.triu(M) + np.triu(M, 1).T
    nle = pin.nonLinearEffects(model, data, q, v).copy()
    ke = pin.computeKineticEnergy(model, data, q, v)
    tau_id = pin.rnea(model, data, q, v, a).copy()
    ddq = pin.aba(model, data, q, v, tau).copy()

    # internal consistency checks
    assert np.allclose(tau_id, M @ a + nle, atol=1e-9)
    assert np.allclose(M @ ddq + nle, tau, atol=1e-8)
    assert np.allclose(pin.rnea(model, data, q, np.zeros(nv), np.zeros(nv)), g, atol=1e-10)
    assert abs(ke - 0.5 * v @ M @ v) < 1e-9

    return {
        "q": flist(q),
        "v": flist(v),
        "a": flist(a),
        "tau": flist(tau),
        "frame_position": flist(oMf.translation),
        "frame_rotation": flist(oMf.rotation),
        "jacobian": flist(J),
        "joint_positions": joint_positions,
        "gravity": flist(g),
        "potential_energy": float(pe),
        "mass_matrix": flist(M),
        "nonlinear_effects": flist(nle),
        "kinetic_energy": float(ke),
        "rnea": flist(tau_id),
        "forward_dynamics": flist(ddq),
    }


def dynamics_fixture(name, model, names, kinds, seed, armature=None):
    if armature is not None:
        # Rotor inertias on the named joints (Pinocchio's `armature`: added to M's
        # diagonal, to RNEA as armature * a, and to ABA's articulated joint inertia).
        arm = np.zeros(model.nv)
        for joint, value in armature.items():
            arm[names.index(joint)] = value
        model.armature = arm
    data = model.createData()
    fid = frame_id(model, FRAME)
    rng = np.random.default_rng(seed)
    nv = model.nv
    lo = np.array([-0.05 if k == "prismatic" else -math.pi for k in kinds])
    hi = -lo
    cases = []
    for i in range(N_CASES):
        if i == 0:
            q = v = a = tau = np.zeros(nv)
        else:
            q = rng.uniform(lo, hi)
            v = rng.uniform(-2.0, 2.0, nv)
            a = rng.uniform(-3.0, 3.0, nv)
            tau = rng.uniform(-20.0, 20.0, nv)
        cases.append(evaluate(model, data, fid, q, v, a, tau))
    doc = {
        "model": name,
        "generator": GENERATOR,
        "frame": FRAME,
        "joints": names,
        "cases": cases,
    }
    if armature is not None:
        doc["armature"] = armature
    return doc


# ------------------------------------------------------------ controller ----

K_B = 10000.0
K_D = np.diag([100.0, 100.0, 50.0])
D_D = np.diag([20.0, 20.0, 10.0])
THETA0 = np.array([-0.493617, 1.739343, 1.895866])


class Paper:
    """Task-space quantities of the paper model at q = (x_b, theta)."""

    def __init__(self, model):
        self.model = model
        self.data = model.createData()
        self.fid = frame_id(model, FRAME)

    def q(self, xb, theta):
        return np.concatenate([[xb], theta])

    def task(self, xb, theta):
        q = self.q(xb, theta)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        M = self.data.oMf[self.fid]
        R = M.rotation
        return np.array([M.translation[0], M.translation[1], math.atan2(R[1, 0], R[0, 0])])

    def error(self, xb, theta, target):
        f = self.task(xb, theta)
        e = f - target
        e[2] = math.atan2(math.sin(f[2] - target[2]), math.cos(f[2] - target[2]))
        return e

    def task_jacobian(self, xb, theta):
        J = pin.computeFrameJacobian(self.model, self.data, self.q(xb, theta), self.fid, LWA)
        Jt = J[[0, 1, 5], :]
        return Jt[:, 0], Jt[:, 1:]

    def gravity(self, xb, theta):
        g = pin.computeGeneralizedGravity(self.model, self.data, self.q(xb, theta)).copy()
        return g[0], g[1:]

    def base_step(self, x, theta, target):
        gb, _ = self.gravity(x, theta)
        Jb, _ = self.task_jacobian(x, theta)
        e = self.error(x, theta, target)
        return (-gb + Jb @ K_D @ e) / K_B

    def residual(self, x, theta, target):
        gb, _ = self.gravity(x, theta)
        Jb, _ = self.task_jacobian(x, theta)
        e = self.error(x, theta, target)
        return K_B * x + gb - Jb @ K_D @ e

    def control(self, xbar, theta, theta_dot, target):
        _, gm = self.gravity(xbar, theta)
        _, Jm = self.task_jacobian(xbar, theta)
        e = self.error(xbar, theta, target)
        tau_g = gm
        tau_k = -Jm.T @ K_D @ e
        tau_d = -Jm.T @ D_D @ Jm @ theta_dot
        return tau_g, tau_k, tau_d, e


def controller_fixture(model, seed):
    p = Paper(model)

    # sanity checks (printed, not stored)
    f0 = p.task(0.0, THETA0)
    gb0, _ = p.gravity(0.0, THETA0)
    pin.centerOfMass(model, p.data, p.q(0.0, THETA0))
    com = p.data.com[0]
    print(f"  paper sanity: f(0, theta0) = {f0}  (expect ~(-0.2369, 1.4000, ...))")
    print(f"  paper sanity: com = {com}, g_b(0, theta0) = {gb0:.3e}  (expect com_x ~ 0)")
    assert abs(f0[0] + 0.2369) < 2e-3 and abs(f0[1] - 1.4) < 5e-3, f0
    assert abs(com[0]) < 1e-3, com

    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(3):
        theta = THETA0 + rng.uniform(-0.3, 0.3, 3)
        theta_dot = rng.uniform(-1.0, 1.0, 3)
        d = np.concatenate([rng.uniform(-0.2, 0.2, 2), rng.uniform(-0.3, 0.3, 1)])
        target = f0 + d
        true_xb = rng.uniform(-0.01, 0.01)

        variants = [("proposed", n) for n in (0, 1, 3, 5, 50)]
        variants += [("reference", 0), ("ideal", 0)]
        for variant, n in variants:
            if variant == "proposed":
                x = 0.0
                for _ in range(n):
                    x = p.base_step(x, theta, target)
            elif variant == "reference":
                x = 0.0
            else:
                x = true_xb
            tau_g, tau_k, tau_d, e = p.control(x, theta, theta_dot, target)
            case = {
                "variant": variant,
                "iterations": n,
                "theta": flist(theta),
                "theta_dot": flist(theta_dot),
                "target": flist(target),
                "true_base_deflection": [float(true_xb)] if variant == "ideal" else [],
                "tau": flist(tau_g + tau_k + tau_d),
                "tau_gravity": flist(tau_g),
                "tau_stiffness": flist(tau_k),
                "tau_damping": flist(tau_d),
                "base_estimate": [float(x)],
                "task_error": flist(e),
            }
            if variant == "proposed":
                r = p.residual(x, theta, target)
                case["base_equilibrium_residual"] = float(r)
                if n == 50:
                    assert abs(r) < 1e-9, r
            cases.append(case)
    return {
        "model": "paper",
        "generator": GENERATOR,
        "stiffness": flist(np.diag(K_D)),
        "damping": flist(np.diag(D_D)),
        "base_stiffness": K_B,
        "cases": cases,
    }


# ------------------------------------------------------------------ main ----


def write(name, obj):
    os.makedirs(OUT, exist_ok=True)
    path = os.path.join(OUT, name + ".json")
    with open(path, "w") as fh:
        json.dump(obj, fh, indent=1, allow_nan=False)
        fh.write("\n")
    print(f"wrote {os.path.relpath(path, REPO)} ({os.path.getsize(path)} bytes)")


def main():
    print(GENERATOR)
    for name, seed in (("bench_1p3", 13), ("bench_6p7", 67)):
        model, names, kinds = load_urdf(name)
        write(name, dynamics_fixture(name, model, names, kinds, seed))
    # The 7-DoF arm of bench_6p7 with rotor inertias of the FR3's order (0.195 kg·m² on
    # joints 1-4, 0.074 on 5-7, as franky-sim's MJCF), the base joints without.
    model, names, kinds = load_urdf("bench_6p7")
    arm = names[6:]
    armature = {j: (0.195 if k < 4 else 0.074) for k, j in enumerate(arm)}
    write("bench_6p7_armature",
          dynamics_fixture("bench_6p7", model, names, kinds, 76, armature))
    model, names, kinds = build_paper()
    write("paper", dynamics_fixture("paper", model, names, kinds, 4))
    write("controller_paper", controller_fixture(model, 2024))


if __name__ == "__main__":
    main()
