"""load_demo / generalize against `tcpromp generalize`."""
import numpy as np
import pytest

import tcpromp
from helpers import nums

START, END, VIA = [0.25, 0.0, 0.10], [0.55, 0.0, 0.10], (15, [0.40, 0.0, 0.30])


@pytest.mark.parametrize("variant", ["paper", "exact"])
def test_generalize_equals_cli(cli, tmp_path, demo_path, variant):
    out = tmp_path / "g.csv"
    cli("generalize", "--demo", demo_path, "--start", nums(START), "--end", nums(END),
        "--via", f"{VIA[0]}," + nums(VIA[1]), "--variant", variant, "--out", out)
    g = tcpromp.generalize(str(demo_path), START, END, via=[VIA], variant=variant)
    assert g.to_csv() == out.read_text()
    assert g.positions.shape == (30, 3) and g.orientations.shape == (30, 4)
    np.testing.assert_allclose(g.positions[0], START, atol=1e-12)
    np.testing.assert_allclose(g.positions[-1], END, atol=1e-12)
    if variant == "exact":
        np.testing.assert_allclose(g.positions[VIA[0]], VIA[1], atol=1e-12)


def test_generalize_from_array_and_trajectory(demo_path):
    raw = tcpromp.load_demo(str(demo_path))
    a = raw.to_array()
    assert a.shape[1] == 8 and a.shape[0] == len(raw)
    from_path = tcpromp.generalize(str(demo_path), START, END, steps=40)
    from_array = tcpromp.generalize(a, START, END, steps=40)
    from_traj = tcpromp.generalize(raw, START, END, steps=40)
    assert from_path.to_csv() == from_array.to_csv() == from_traj.to_csv()
    assert len(from_path) == 40
    prepared = tcpromp.load_demo(str(demo_path), steps=30)
    assert len(prepared) == 30


def test_generalize_bad_input(demo_path, tmp_path):
    with pytest.raises(ValueError, match="variant"):
        tcpromp.generalize(str(demo_path), START, END, variant="straight")
    with pytest.raises(ValueError, match="via #1: STEP 30"):
        tcpromp.generalize(str(demo_path), START, END, via=[(30, [0.4, 0, 0.3])])
    with pytest.raises(ValueError, match="start: expected x, y, z"):
        tcpromp.generalize(str(demo_path), [0.1, 0.2], END)
    with pytest.raises(ValueError, match="end: value 3"):
        tcpromp.generalize(str(demo_path), START, [0.5, 0.0, float("nan")])
    with pytest.raises(ValueError, match="norm"):
        tcpromp.generalize(str(demo_path), START, END, start_orientation=[1, 1, 0, 0])
    with pytest.raises(FileNotFoundError, match="missing.csv"):
        tcpromp.generalize(str(tmp_path / "missing.csv"), START, END)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n0.1,0,x,0,1,0,0,0\n")
    with pytest.raises(ValueError, match="bad.csv:3"):
        tcpromp.generalize(str(bad), START, END)
    with pytest.raises(ValueError, match="columns"):
        tcpromp.generalize(np.zeros((20, 5)), START, END)
