#!/usr/bin/env python3
"""tcpromp from Python, end to end on the paper's single-obstacle scene.

Load a demonstration, generalise it through three via-points above the bottle, solve each by
trajectory IK, fit a joint-space ProMP, optimise it for the scene (Algorithm 1, then the sampling
verification), adapt online (Algorithm 2, each result through the ground-truth check), and plot
the joint means +- 2 sigma of the ProMP before and after the optimisation, with the adapted
trajectory, to a PNG.

Usage (from the repository root, after `pip install ./crates/tcpromp-py matplotlib`):
    python examples/python/quickstart.py [--out docs/python_quickstart.png]
"""
import argparse
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import tcpromp  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "python_quickstart.png"))
    args = ap.parse_args()

    scene = tcpromp.Scene.load(str(ROOT / "scenes" / "single_obstacle.toml"))
    demo = tcpromp.load_demo(str(ROOT / "data" / "demos" / "above.csv"))
    print(f"demonstration: {len(demo)} samples over {demo.times[-1] - demo.times[0]:.2f} s")

    # Generalise to the scene's start and end through via-points above the bottle, then IK.
    joint_trajectories = []
    for z in (0.26, 0.30, 0.34):
        tool = tcpromp.generalize(demo, scene.start, scene.end, via=[(15, [0.40, 0.0, z])],
                                  variant="exact")
        joint_trajectories.append(tcpromp.ik_path(tool).q)
    promp = tcpromp.ProMP.from_trajectories(joint_trajectories, n_basis=35)
    print(f"fitted {promp}")

    # Algorithm 1; the verdict is the sampling verification, not the optimiser's estimate.
    optimized, report = tcpromp.optimize(promp, scene)
    print(f"optimised: {len(report.feature_steps)} feature steps, range kept "
          f"{100 * report.range_kept:.1f} %, estimate (moment matching) "
          f"{'all feasible' if report.estimated_all_feasible else 'not all feasible'}; "
          f"sampling verification {'passed' if report.passed else 'FAILED: ' + report.shortfalls}")

    # Algorithm 2 from the scene alone (its own offline plan from the built-in demonstrations).
    try:
        adapted, result = tcpromp.adapt(scene, seed=0)
    except tcpromp.NoSolution as e:
        print(f"adapt: {e}")
        adapted = None
    else:
        check = tcpromp.check(scene, adapted)
        mode = result["segments"][0]["mode"]
        print(f"adapted ({mode}): {len(adapted)} steps, ground-truth check "
              f"{'clear' if check.clear else 'NOT clear'}, min clearance "
              f"{check.min_clearance_m:.4f} m")

    mu0, sd0 = promp.marginals()
    mu1, sd1 = optimized.marginals()
    phase = np.linspace(0.0, 1.0, promp.n_steps)
    fig, axes = plt.subplots(2, 4, figsize=(14, 6.5), sharex=True)
    for d, ax in enumerate(axes.flat[:promp.n_dofs]):
        ax.fill_between(phase, mu0[:, d] - 2 * sd0[:, d], mu0[:, d] + 2 * sd0[:, d],
                        color="tab:blue", alpha=0.25, label="fitted ProMP, mean ± 2σ")
        ax.plot(phase, mu0[:, d], color="tab:blue")
        ax.fill_between(phase, mu1[:, d] - 2 * sd1[:, d], mu1[:, d] + 2 * sd1[:, d],
                        color="tab:orange", alpha=0.35, label="optimised ProMP, mean ± 2σ")
        ax.plot(phase, mu1[:, d], color="tab:orange")
        if adapted is not None:
            t = np.linspace(0.0, 1.0, len(adapted))
            ax.plot(t, adapted.q[:, d], "k--", lw=1.2, label="Algorithm 2 (its own plan), checked clear")
        ax.set_title(promp.dof_names[d] + " (" + tcpromp.Robot.xarm7().joint_names[d] + ")")
        ax.set_ylabel("rad")
        ax.grid(alpha=0.3)
    axes.flat[-1].axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    axes.flat[-1].legend(handles, labels, loc="center")
    for ax in axes[-1]:
        ax.set_xlabel("phase")
    verdict = "passed" if report.passed else "failed"
    fig.suptitle(f"single_obstacle: joint ProMP before/after Algorithm 1 (sampling verification "
                 f"{verdict}) and Algorithm 2's trajectory")
    fig.tight_layout()
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
