"""ProMP against `tcpromp encode` / `tcpromp sample`, and against movement_primitives."""
import json
import time

import numpy as np
import pytest

import tcpromp
from helpers import demonstrations

N_STEPS, N_DOFS, K = 30, 7, 35


def write_csvs(directory, demos):
    directory.mkdir()
    for i, y in enumerate(demos):
        lines = ["t," + ",".join(f"q{d + 1}" for d in range(y.shape[1]))]
        for t, row in zip(np.linspace(0.0, 2.0, len(y)), y):
            lines.append(",".join(repr(float(v)) for v in [t, *row]))
        (directory / f"demo{i:03d}.csv").write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def demos():
    return demonstrations(12, 3, N_STEPS, N_DOFS)[1]


def test_fit_equals_cli_encode(cli, tmp_path, demos):
    write_csvs(tmp_path / "d", demos)
    out = tmp_path / "p.json"
    cli("encode", "--trajectories", tmp_path / "d", "--out", out, "--quiet")
    ours = tcpromp.ProMP.from_trajectories(demos, n_basis=K, n_steps=N_STEPS)
    theirs = json.loads(out.read_text())
    mine = json.loads(ours.to_json())
    assert mine.keys() == theirs.keys()
    for key in ("w_mean", "w_cov", "noise_var"):
        np.testing.assert_allclose(np.array(mine[key]), np.array(theirs[key]), rtol=0, atol=1e-12)
    # Without n_steps the rows are used as they are: the same fit for T = 30 rows.
    same = tcpromp.ProMP.from_trajectories(list(demos), n_basis=K)
    np.testing.assert_allclose(same.w_mean, ours.w_mean, atol=1e-12)


def test_marginals_sampling_json(cli, tmp_path, demos):
    p = tcpromp.ProMP.from_trajectories(demos)
    assert (p.n_dofs, p.n_weights_per_dim, p.n_steps, p.n_demos) == (7, 35, 30, 12)
    mu, sd = p.marginals()
    assert mu.shape == sd.shape == (30, 7) and np.all(sd > 0)
    np.testing.assert_allclose(mu, p.mean_trajectory(), atol=1e-12)
    np.testing.assert_allclose(p.var_trajectory(), sd ** 2, rtol=1e-12)
    assert p.n_dims == 7 and p.mean_trajectory(50).shape == (50, 7)
    # The ProMP reproduces the data's per-step mean and spread (ridge fit, K > T); at step 0,
    # where every demonstration starts at 0, σ is the floor sqrt(Σ_n + ε ΨᵀΨ) ≈ 1.3e-4 rad.
    np.testing.assert_allclose(mu, demos.mean(axis=0), atol=1e-6)
    np.testing.assert_allclose(sd, demos.std(axis=0), atol=2e-4)
    np.testing.assert_allclose(sd[1:], demos.std(axis=0)[1:], rtol=1e-3)
    s = p.sample_trajectories(500, seed=4)
    assert s.shape == (500, 30, 7)
    np.testing.assert_array_equal(s, p.sample_trajectories(500, seed=4))
    assert not np.array_equal(s, p.sample_trajectories(500, seed=5))
    # Sample moments against the marginals: 500 samples, SE of a mean is sd / 22.
    assert np.all(np.abs(s.mean(axis=0) - mu) < 5 * sd / np.sqrt(500))
    back = tcpromp.ProMP.from_json(p.to_json())
    np.testing.assert_array_equal(back.w_cov, p.w_cov)
    f = tmp_path / "p.json"
    p.save(str(f))
    # The CLI's sampler with the same seed draws the same trajectories.
    cli("sample", "--promp", f, "--n", "2", "--seed", "9", "--mean", "--out", tmp_path / "s")
    s9 = p.sample_trajectories(2, seed=9)
    for k in range(2):
        rows = np.loadtxt(tmp_path / "s" / f"sample_{k:03d}.csv", delimiter=",", skiprows=1)
        np.testing.assert_allclose(rows[:, 1:], s9[k], atol=1e-12)
    mean = np.loadtxt(tmp_path / "s" / "mean.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(mean[:, 1:], p.mean_trajectory(), atol=1e-12)
    assert tcpromp.ProMP.load(str(f)).n_demos == 12
    c = p.condition(0.5, mu[15] + 0.01, np.zeros(7))
    np.testing.assert_allclose(c.mean_trajectory(31)[15], mu[15] + 0.01, atol=1e-6)


def test_promp_bad_input(demos, tmp_path):
    with pytest.raises(ValueError, match="none given"):
        tcpromp.ProMP.from_trajectories([])
    bad = demos.copy()
    bad[2, 5, 3] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        tcpromp.ProMP.from_trajectories(bad)
    with pytest.raises(ValueError):
        tcpromp.ProMP.from_trajectories([demos[0], demos[1][:, :3]])
    with pytest.raises(ValueError, match="n_basis|basis"):
        tcpromp.ProMP.from_trajectories(demos, n_basis=0)
    with pytest.raises(ValueError, match="ridge"):
        tcpromp.ProMP.from_trajectories(demos, ridge=-1.0)
    with pytest.raises(ValueError, match="<string>"):
        tcpromp.ProMP.from_json("{not json")
    with pytest.raises(ValueError, match="2-D"):
        tcpromp.ProMP.from_trajectories([np.zeros(5)])
    with pytest.raises(FileNotFoundError):
        tcpromp.ProMP.load(str(tmp_path / "none.json"))
    p = tcpromp.ProMP.from_trajectories(demos)
    with pytest.raises(ValueError, match="sample in batches"):
        p.sample_trajectories(10 ** 9)
    with pytest.raises(ValueError, match="n_steps 1"):
        p.mean_trajectory(1)
    with pytest.raises(ValueError, match="phase"):
        p.condition(1.5, np.zeros(7), np.zeros(7))


def test_marginals_agree_with_movement_primitives(demos):
    mp = pytest.importorskip(
        "movement_primitives.promp",
        reason="movement_primitives is not installed (pip install movement_primitives)")
    s = np.linspace(0.0, 1.0, N_STEPS)
    ridge, eps = 1e-8, 1e-8  # tcpromp's defaults (movement_primitives' ridge default is 1e-12)
    peer = mp.ProMP(n_dims=N_DOFS, n_weights_per_dim=K)
    w = np.array([peer.weights(s.copy(), y, lmbda=ridge) for y in demos])
    peer.from_weight_distribution(w.mean(axis=0),
                                  np.cov(w, rowvar=False, bias=True) + eps * np.eye(w.shape[1]))
    ours = tcpromp.ProMP.from_trajectories(demos, n_basis=K, ridge=ridge, cov_regularization=eps)
    mu, sd = ours.marginals()
    # Ours adds the observation noise Σ_n to σ²; movement_primitives' var_trajectory has none.
    sd_no_noise = np.sqrt(np.maximum(sd ** 2 - ours.noise_var, 0.0))
    np.testing.assert_allclose(mu, peer.mean_trajectory(s.copy()), atol=1e-7)
    np.testing.assert_allclose(sd_no_noise, np.sqrt(peer.var_trajectory(s.copy())), atol=1e-4)
