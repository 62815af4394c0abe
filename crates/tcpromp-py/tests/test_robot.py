"""fk / ik / ik_path against `tcpromp fk --json`, `tcpromp ik --json`, `tcpromp ik-path`."""
import numpy as np
import pytest

import tcpromp
from helpers import nums

HOME = np.array([0.0, -0.247, 0.0, 0.909, 0.0, 1.15644, 0.0])
Q = np.array([0.1, 0.2, -0.1, 1.0, 0.05, 1.0, 0.3])


def quat_wxyz(r):
    """Quaternion (w >= 0) of a rotation matrix, independent of the library."""
    w = np.sqrt(max(0.0, 1 + r[0, 0] + r[1, 1] + r[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1 + r[0, 0] - r[1, 1] - r[2, 2])) / 2, r[2, 1] - r[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1 - r[0, 0] + r[1, 1] - r[2, 2])) / 2, r[0, 2] - r[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1 - r[0, 0] - r[1, 1] + r[2, 2])) / 2, r[1, 0] - r[0, 1])
    return np.array([w, x, y, z])


def test_fk_equals_cli(cli_json):
    out = cli_json("fk", "--q", nums(Q), "--json")
    t = tcpromp.fk(Q)
    assert t.shape == (4, 4) and t.dtype == np.float64
    np.testing.assert_allclose(t[:3, 3], out["tool"]["position"], atol=1e-12)
    np.testing.assert_allclose(quat_wxyz(t[:3, :3]), out["tool"]["quaternion_wxyz"], atol=1e-9)
    links = tcpromp.Robot.xarm7().link_poses(Q)
    assert list(links) == [l["name"] for l in out["links"]]
    for l in out["links"]:
        np.testing.assert_allclose(links[l["name"]][:3, 3], l["position"], atol=1e-12)


def test_fk_batch_and_lists():
    qs = np.stack([HOME, Q])
    batch = tcpromp.fk(qs)
    assert batch.shape == (2, 4, 4)
    np.testing.assert_array_equal(batch[1], tcpromp.fk(Q))
    np.testing.assert_array_equal(tcpromp.fk(list(Q)), tcpromp.fk(Q))
    flange = tcpromp.Robot("xarm7-flange")
    # The gripper's tool point is 0.172 m beyond the flange along the flange's z axis.
    t, f = tcpromp.fk(Q), flange.fk(Q)
    np.testing.assert_allclose(t[:3, 3], f[:3, 3] + 0.172 * f[:3, 2], atol=1e-9)


@pytest.mark.parametrize("q, message", [
    ([0.0, 1.0], "has 2 values, expected 7"),
    ([0, 0, 0, 0, 0, 0, float("nan")], "not finite"),
    ([0, 0, 0, 10.0, 0, 0, 0], "outside its limits"),
    ("abc", "not an array of numbers"),
])
def test_fk_bad_input(q, message):
    with pytest.raises(ValueError, match=message):
        tcpromp.fk(q)


def test_robot_properties():
    r = tcpromp.Robot.xarm7()
    assert r.n_dofs == 7 and r.joint_names == [f"joint{i}" for i in range(1, 8)]
    assert r.limits.shape == (7, 2) and np.all(r.limits[:, 0] < r.limits[:, 1])
    np.testing.assert_allclose(r.home, HOME)
    with pytest.raises(ValueError, match="not a built-in robot"):
        tcpromp.Robot("ur5")
    with pytest.raises(FileNotFoundError):
        tcpromp.Robot.from_urdf("/nonexistent/robot.urdf")


def test_from_urdf(tmp_path):
    urdf = tmp_path / "two.urdf"
    urdf.write_text("""<robot name="two">
  <link name="base"/><link name="a"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.5"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="tip"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>""")
    r = tcpromp.Robot.from_urdf(str(urdf))
    assert r.n_dofs == 2 and r.joint_names == ["j1", "j2"]
    t = r.fk([np.pi / 2, 0.0])
    np.testing.assert_allclose(t[:3, 3], [0.0, 1.0, 0.5], atol=1e-12)
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ValueError, match="bad.urdf"):
        tcpromp.Robot.from_urdf(bad)


def test_ik_equals_cli(cli_json):
    pose = [0.4, 0.05, 0.25, 0.0, 1.0, 0.0, 0.0]
    out = cli_json("ik", "--pose", nums(pose), "--json")
    assert out["status"] == "converged"
    q = tcpromp.ik(pose)
    np.testing.assert_array_equal(q, out["q"])
    # The 4 x 4 form of the same pose reaches the same configuration.
    t = np.eye(4)
    t[:3, :3] = np.diag([1.0, -1.0, -1.0])
    t[:3, 3] = pose[:3]
    np.testing.assert_allclose(tcpromp.fk(tcpromp.ik(t))[:3, 3], pose[:3], atol=1e-5)
    qp = tcpromp.ik([0.4, 0.1, 0.3], position_only=True)
    np.testing.assert_allclose(tcpromp.fk(qp)[:3, 3], [0.4, 0.1, 0.3], atol=1e-5)


def test_ik_no_solution(cli):
    cli("ik", "--pose", "3,0,0,0,1,0,0", "--restarts", "2", expect=1)
    with pytest.raises(tcpromp.NoSolution, match="did not converge") as e:
        tcpromp.ik([3.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0], restarts=2)
    assert e.value.q.shape == (7,) and e.value.report["status"] != "converged"


@pytest.mark.parametrize("pose, message", [
    ([0.4, 0.0, 0.2, 0.0, 2.0, 0.0, 0.0], "norm"),
    ([0.4, 0.0], "got 2 numbers"),
    ([1e6, 0.0, 0.2], "beyond"),
    (np.ones((4, 4)), "not a rigid transform"),
])
def test_ik_bad_input(pose, message):
    with pytest.raises(ValueError, match=message):
        tcpromp.ik(pose)


@pytest.mark.parametrize("ik", [tcpromp.ik, tcpromp.ik_path])
def test_ik_keywords(ik):
    # The keyword options are keyword-only and typed, as in the signature help() shows.
    assert "position_only=False, restarts=20, seed=0" in ik.__text_signature__
    with pytest.raises(TypeError, match="unexpected keyword argument 'restart'"):
        ik([0.4, 0.1, 0.3], restart=2)
    with pytest.raises(TypeError, match="'restarts' must be a non-negative int"):
        ik([0.4, 0.1, 0.3], restarts=-1)
    with pytest.raises(TypeError, match="'position_only' must be a bool"):
        ik([0.4, 0.1, 0.3], position_only="yes")
    with pytest.raises(TypeError):
        ik([0.4, 0.1, 0.3], None, True)


def test_ik_path_equals_cli(cli, tmp_path, root):
    poses = root / "scenes" / "single_obstacle_above_tool.csv"
    out = tmp_path / "joints.csv"
    cli("ik-path", "--poses", poses, "--out", out)
    tr = tcpromp.ik_path(str(poses))
    assert tr.to_csv() == out.read_text()
