#!/usr/bin/env python3
"""Natural frequencies and damping ratios of an elastic base with the arm joints locked.

Run by hand from the repository root after `cargo build --release -p flexbase-cli`
(needs numpy; reads the model through `flexbase inspect --json`):

    python3 tools/panda/base_modes.py models/panda_mobile_3dof.urdf \
        models/panda_mobile_3dof.overlay.toml 0,-0.785398,0,-2.356194,0,1.570796,0.785398

At the arm posture θ (rad) and x_b = 0 it takes the base block M_bb of the mass matrix,
the gravity Hessian H_g = ∂g_b/∂x_b (central differences of `gravity`, h = 1e-6) and
K_b, D_b from the overlay, and prints
- the undamped frequencies √eig(M_bb⁻¹(K_b + H_g)) / 2π (Hz; H_g < 0 softens the base),
- the modes of M_bb ẍ + D_b ẋ + (K_b + H_g) x = 0: |λ|/2π (Hz) and ζ = −Re λ / |λ|,
- α_g at this posture, ‖R⁻ᵀ H_g R⁻¹‖₂ with K_b = RᵀR (Assumption 1 needs < 1).
"""
import json
import os
import subprocess
import sys

import numpy as np

FLEXBASE = os.environ.get(
    "FLEXBASE",
    os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release", "flexbase"),
)


def inspect(urdf, overlay, q):
    out = subprocess.run(
        [FLEXBASE, "inspect", urdf, "--overlay", overlay, "--q", ",".join(map(repr, q)), "--json"],
        capture_output=True, text=True, check=True,
    )
    return json.loads(out.stdout)


def read_base(overlay):
    import tomllib  # Python ≥ 3.11

    with open(overlay, "rb") as f:
        base = tomllib.load(f)["base"]
    as_matrix = lambda v: np.diag(v) if np.ndim(v) == 1 else np.array(v)
    return as_matrix(base["stiffness"]), as_matrix(base["damping"])


def main():
    urdf, overlay, theta = sys.argv[1], sys.argv[2], [float(v) for v in sys.argv[3].split(",")]
    k, d = read_base(overlay)
    m = k.shape[0]
    q0 = [0.0] * m + theta
    m_bb = np.array(inspect(urdf, overlay, q0)["mass_matrix"])[:m, :m]
    h = 1e-6
    h_g = np.zeros((m, m))
    for i in range(m):
        qp, qm = list(q0), list(q0)
        qp[i] += h
        qm[i] -= h
        gp = np.array(inspect(urdf, overlay, qp)["gravity"][:m])
        gm = np.array(inspect(urdf, overlay, qm)["gravity"][:m])
        h_g[:, i] = (gp - gm) / (2 * h)
    h_g = (h_g + h_g.T) / 2
    print("M_bb diagonal:", np.round(np.diag(m_bb), 4))
    print("H_g diagonal:", np.round(np.diag(h_g), 2))
    r = np.linalg.cholesky(k).T
    r_inv = np.linalg.inv(r)
    print("alpha_g at this posture:", round(np.linalg.norm(r_inv.T @ h_g @ r_inv, 2), 4))
    w2 = np.sort(np.linalg.eigvals(np.linalg.solve(m_bb, k + h_g)).real)
    print("undamped frequencies (Hz):", np.round(np.sqrt(w2) / (2 * np.pi), 3))
    a = np.block([
        [np.zeros((m, m)), np.eye(m)],
        [-np.linalg.solve(m_bb, k + h_g), -np.linalg.solve(m_bb, d)],
    ])
    lam = np.linalg.eigvals(a)
    lam = sorted(lam[lam.imag > 0], key=abs)
    for l in lam:
        print(f"mode: {abs(l) / (2 * np.pi):.3f} Hz, damping ratio {-l.real / abs(l):.3f}")


if __name__ == "__main__":
    main()
