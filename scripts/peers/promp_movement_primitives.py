#!/usr/bin/env python3
"""Peer comparison: our ProMP fit (`tcpromp encode`) against dfki-ric/movement_primitives' ProMP.

Same trajectories, same basis settings (K normalised Gaussians per joint, centres linspace(0, 1, K),
variance h = -1 / (8 K^2 ln 0.7) -- the rule both libraries use), same ridge coefficient.
Prints the fit times and the per-step marginals (mean and standard deviation) side by side.

Usage:
    python3 promp_movement_primitives.py --tcpromp PATH/TO/tcpromp [--n-demos 100] [--seed 1]
Needs: pip install movement-primitives  (numpy comes with it). The Rust test suite never runs this.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from movement_primitives.promp import ProMP

# The seeded trajectories of the Python test suite (crates/tcpromp-py/tests/helpers.py).
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..",
                                "crates", "tcpromp-py", "tests"))
from helpers import demonstrations  # noqa: E402

N_STEPS = 30
N_DOFS = 7
N_BASIS = 35
OVERLAP = 0.7
RIDGE = 1e-8             # tcpromp's default ridge coefficient (movement_primitives' default is 1e-12)
COV_REGULARIZATION = 1e-8  # tcpromp's default epsilon I added to the weight covariance


def write_csvs(directory, s, demos, duration=2.0):
    for i, y in enumerate(demos):
        with open(os.path.join(directory, "demo%03d.csv" % i), "w") as f:
            f.write("t," + ",".join("q%d" % (d + 1) for d in range(N_DOFS)) + "\n")
            for t, row in zip(s * duration, y):
                f.write("%.17g," % t + ",".join("%.17g" % v for v in row) + "\n")


def basis(phase):
    """Normalised activations, K x n_steps, the same rule as both implementations."""
    centers = np.linspace(0.0, 1.0, N_BASIS)
    h = -1.0 / (8.0 * N_BASIS ** 2 * np.log(OVERLAP))
    b = np.exp(-(phase[None, :] - centers[:, None]) ** 2 / (2.0 * h))
    return b / b.sum(axis=0)


def our_marginals(path, phase):
    """μ_t and σ_t of a tcpromp ProMP file: Ψᵀμ_w and sqrt(diag(ΨᵀΣ_wΨ) + Σ_n)."""
    with open(path) as f:
        p = json.load(f)
    k = p["basis"]["n_basis"]
    psi = basis(phase)  # K x T
    w_mean = np.array(p["w_mean"])
    w_cov = np.array(p["w_cov"])
    noise = np.array(p["noise_var"])
    mu = np.zeros((len(phase), N_DOFS))
    sd = np.zeros((len(phase), N_DOFS))
    for d in range(N_DOFS):
        blk = slice(d * k, (d + 1) * k)
        mu[:, d] = psi.T @ w_mean[blk]
        sd[:, d] = np.sqrt(np.einsum("kt,kl,lt->t", psi, w_cov[blk, blk], psi) + noise[d])
    return mu, sd


def peer_ridge(s, demos):
    """movement_primitives' ridge weights per demonstration, then mean and MLE covariance + εI."""
    promp = ProMP(n_dims=N_DOFS, n_weights_per_dim=N_BASIS)
    t0 = time.perf_counter()
    w = np.array([promp.weights(s.copy(), y, lmbda=RIDGE) for y in demos])
    mean = w.mean(axis=0)
    cov = np.cov(w, rowvar=False, bias=True) + COV_REGULARIZATION * np.eye(w.shape[1])
    promp.from_weight_distribution(mean, cov)
    elapsed = time.perf_counter() - t0
    return promp, elapsed


def peer_em(s, demos, n_iter):
    """movement_primitives' own learning procedure (EM of Lazaric & Ghavamzadeh 2010)."""
    promp = ProMP(n_dims=N_DOFS, n_weights_per_dim=N_BASIS)
    t0 = time.perf_counter()
    promp.imitate([s.copy() for _ in demos], demos, n_iter=n_iter)
    return promp, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tcpromp", required=True, help="path of the tcpromp binary")
    ap.add_argument("--n-demos", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--skip-em", action="store_true", help="skip the (slow) EM fit")
    ap.add_argument("--em-iter", type=int, default=1000,
                    help="EM iteration cap (movement_primitives' default 1000)")
    args = ap.parse_args()
    s, demos = demonstrations(args.n_demos, args.seed, N_STEPS, N_DOFS)
    demos = list(demos)
    with tempfile.TemporaryDirectory() as tmp:
        demo_dir = os.path.join(tmp, "demos")
        os.mkdir(demo_dir)
        write_csvs(demo_dir, s, demos)
        out = os.path.join(tmp, "promp.json")
        t0 = time.perf_counter()
        subprocess.run([args.tcpromp, "encode", "--trajectories", demo_dir, "--out", out,
                        "--n-basis", str(N_BASIS), "--n-steps", str(N_STEPS),
                        "--ridge", repr(RIDGE), "--cov-regularization", repr(COV_REGULARIZATION)],
                       check=True, stdout=subprocess.DEVNULL)
        ours_cli = time.perf_counter() - t0
        mu_ours, sd_ours = our_marginals(out, s)
    ridge, t_ridge = peer_ridge(s, demos)
    mu_r, sd_r = ridge.mean_trajectory(s.copy()), np.sqrt(ridge.var_trajectory(s.copy()))
    print("%d demonstrations x %d steps x %d joints, K = %d, overlap %.1f, ridge %g, eps %g"
          % (args.n_demos, N_STEPS, N_DOFS, N_BASIS, OVERLAP, RIDGE, COV_REGULARIZATION))
    print("time: tcpromp encode (whole CLI run: start-up, %d CSV reads, fit, JSON write) %.1f ms"
          % (args.n_demos, 1e3 * ours_cli))
    print("time: movement_primitives ridge weights + mean/cov (in-process)              %.1f ms"
          % (1e3 * t_ridge))
    if not args.skip_em:
        em, t_em = peer_em(s, demos, args.em_iter)
        mu_e, sd_e = em.mean_trajectory(s.copy()), np.sqrt(em.var_trajectory(s.copy()))
        print("time: movement_primitives imitate (EM, its default learning, <= %d iter.)     %.1f ms"
              % (args.em_iter, 1e3 * t_em))
    print("(the fit alone in tcpromp is measured by `cargo bench -p tcpromp --bench promp`)")
    print()
    print("max |Δμ| ours vs peer ridge: %.3e rad; max |Δσ|: %.3e rad (σ_peer has no Σ_n: ours adds %.0e rad²)"
          % (np.abs(mu_ours - mu_r).max(), np.abs(sd_ours - sd_r).max(), 1e-8))
    if not args.skip_em:
        print("max |Δμ| ours vs peer EM:    %.3e rad; max |Δσ|: %.3e rad"
              % (np.abs(mu_ours - mu_e).max(), np.abs(sd_ours - sd_e).max()))
    print()
    head = "step  joint  mu_ours     mu_peer     sd_ours     sd_peer"
    if not args.skip_em:
        head += "     mu_peer_em  sd_peer_em"
    print(head)
    for t in range(0, N_STEPS, 3):
        for d in (0, 3, 6):
            line = "%4d  %5d  %+.6f  %+.6f  %.6f  %.6f" % (t, d + 1, mu_ours[t, d], mu_r[t, d],
                                                          sd_ours[t, d], sd_r[t, d])
            if not args.skip_em:
                line += "  %+.6f  %.6f" % (mu_e[t, d], sd_e[t, d])
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
