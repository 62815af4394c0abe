"""Scene and check against `tcpromp scene --json` / `tcpromp check --json`."""
import json

import numpy as np
import pytest

import tcpromp

SCENE = {
    "name": "single_obstacle",
    "robot": "xarm7",
    "table": {"position": [0.0, -0.4, 0.0], "quaternion_wxyz": [1.0, 0.0, 0.0, 0.0]},
    "obstacles": [{"type": "cylinder", "x": 0.40, "y": 0.0, "z_min": 0.0, "z_max": 0.20,
                   "radius": 0.03623}],
    "walls": [{"frame": "table", "axis": "y", "min": 0.1, "max": 0.7},
              {"frame": "table", "axis": "z", "min": 0.01, "max": 0.575}],
    "start": {"position": [0.25, 0.0, 0.10], "quaternion_wxyz": [0.0, 1.0, 0.0, 0.0]},
    "end": {"position": np.array([0.55, 0.0, 0.10]), "quaternion_wxyz": (0.0, 1.0, 0.0, 0.0)},
}


def test_load_and_from_dict(scene_path, cli):
    s = tcpromp.Scene.load(str(scene_path))
    d = tcpromp.Scene.from_dict(SCENE)
    assert s.to_dict() == d.to_dict()
    assert s.name == "single_obstacle" and s.source == str(scene_path)
    np.testing.assert_array_equal(s.start, [0.25, 0.0, 0.10])
    assert s.robot().n_dofs == 7
    assert json.loads(cli("scene", scene_path, "--json").stdout) == s.to_dict()
    t = tcpromp.Scene.from_toml(scene_path.read_text())
    assert t.to_dict() == s.to_dict()


@pytest.mark.parametrize("change, message", [
    (lambda d: d["obstacles"][0].update(radius=-1.0), "radius"),
    (lambda d: d["obstacles"][0].update(radius=float("nan")), "radius|NaN|finite"),
    (lambda d: d.update(colour="red"), "colour"),
    (lambda d: d["start"].update(quaternion_wxyz=[0.0, 2.0, 0.0, 0.0]), "quaternion|norm"),
    (lambda d: d["obstacles"][0].update(x=object()), "obstacles\\[0\\].x"),
])
def test_scene_bad_input(change, message):
    d = json.loads(json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v)
                               for k, v in SCENE.items()}, default=list))
    d["end"]["position"] = list(d["end"]["position"])
    change(d)
    with pytest.raises(ValueError, match=message):
        tcpromp.Scene.from_dict(d)


def test_scene_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        tcpromp.Scene.load(str(tmp_path / "nope.toml"))
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nrobot = "xarm7"\n[[obstacles]]\ntype = "cylinder"\nx = \n')
    with pytest.raises(ValueError, match="bad.toml:5"):
        tcpromp.Scene.load(str(bad))


def test_check_equals_cli(cli_json, root, scene_path):
    joints = root / "scenes" / "single_obstacle_above_joints.csv"
    theirs = cli_json("check", "--scene", scene_path, "--trajectory", joints, "--json")
    s = tcpromp.Scene.load(str(scene_path))
    tr = tcpromp.JointTrajectory.load(str(joints))
    report = tcpromp.check(s, tr)
    assert report.to_dict() == theirs
    assert report.clear and bool(report) and report.violations == []
    assert report.min_clearance_m == min(p["min_clearance_m"] for p in theirs["obstacle_clearances"])
    # The same from an array with its times.
    again = tcpromp.check(s, tr.q, tr.times)
    assert again.to_dict() == theirs


def test_check_not_clear_equals_cli(cli, tmp_path, root, scene_path):
    joints = tcpromp.JointTrajectory.load(str(root / "scenes" / "single_obstacle_above_joints.csv"))
    q = joints.q.copy()
    # A straight joint-space line from start to end sweeps through the bottle.
    q[:] = np.linspace(q[0], q[-1], len(q))
    f = tmp_path / "line.csv"
    f.write_text(tcpromp.JointTrajectory(q, joints.times).to_csv())
    r = cli("check", "--scene", scene_path, "--trajectory", f, "--json", expect=1)
    report = tcpromp.check(tcpromp.Scene.load(str(scene_path)), q, joints.times)
    assert not report.clear and report.violations
    assert report.to_dict() == json.loads(r.stdout)


def test_check_bad_input(scene_path):
    s = tcpromp.Scene.load(str(scene_path))
    with pytest.raises(ValueError, match="has 6 values, expected 7"):
        tcpromp.check(s, np.zeros((10, 6)))
    with pytest.raises(ValueError, match="not finite"):
        tcpromp.check(s, np.full((10, 7), np.nan))
    with pytest.raises(ValueError, match="at least 10 per step"):
        tcpromp.check(s, np.zeros((10, 7)), sub_steps=2)
    with pytest.raises(ValueError, match="increase"):
        tcpromp.check(s, np.zeros((3, 7)), times=[0.0, 0.0, 1.0])
    no_end = dict(SCENE)
    no_end.pop("end")
    with pytest.raises(ValueError, match="end"):
        tcpromp.check(tcpromp.Scene.from_dict(no_end), np.zeros((10, 7)))
