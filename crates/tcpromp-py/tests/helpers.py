"""Small helpers of the test suite (pytest puts this folder on sys.path; bench/bench.py and
scripts/peers/promp_movement_primitives.py put it there themselves)."""
import numpy as np


def demonstrations(n, seed, n_steps=30, n_dofs=7):
    """`n` seeded smooth `n_dofs`-joint trajectories at `n_steps` uniform phases s in [0, 1]:
    (s, array of shape (n, n_steps, n_dofs))."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n_steps)
    out = []
    for _ in range(n):
        a = rng.normal(0.0, 0.1, size=(2, n_dofs))
        out.append(np.stack([0.5 * (d + 1) * s + a[0, d] * np.sin(np.pi * s) + a[1, d] * s * s
                             for d in range(n_dofs)], axis=1))
    return s, np.array(out)


def nums(values):
    """Numbers as a CLI list, every float written exactly (repr round-trips)."""
    return ",".join(repr(float(v)) for v in values)
