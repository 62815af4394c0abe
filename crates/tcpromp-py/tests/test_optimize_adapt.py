"""optimize against `tcpromp optimize --promp --scene`, adapt against `tcpromp adapt`."""
import json

import numpy as np
import pytest

import tcpromp

TIME_KEYS = {"offline_s", "plan_offline_s", "online_s", "check_s", "online_s_median",
             "check_s_median", "final_check_s", "final_check_s_median", "time_s",
             "time_optimization1_s"}


def without_times(v):
    """The record without its wall-clock times (the only values two runs may differ in): the keys
    above and every `time_*` key (the optimisation's per-part times)."""
    if isinstance(v, dict):
        return {k: without_times(x) for k, x in v.items()
                if k not in TIME_KEYS and not k.startswith("time_")}
    if isinstance(v, list):
        return [without_times(x) for x in v]
    return v


@pytest.fixture(scope="module")
def tour_promp(demo_path):
    """The README tour's ProMP: three exact via-point variations above the bottle, each by IK."""
    trajectories = []
    for z in (0.26, 0.30, 0.34):
        g = tcpromp.generalize(str(demo_path), [0.25, 0.0, 0.10], [0.55, 0.0, 0.10],
                               via=[(15, [0.40, 0.0, z])], variant="exact")
        trajectories.append(tcpromp.ik_path(g).q)
    return tcpromp.ProMP.from_trajectories(trajectories)


def test_optimize_equals_cli(cli, tmp_path, tour_promp, scene_path):
    f = tmp_path / "promp.json"
    tour_promp.save(str(f))
    out, rep = tmp_path / "opt.json", tmp_path / "report.json"
    # The tour's case: with the re-detection passes the sampling verification passes (exit 0).
    cli("optimize", "--promp", f, "--scene", scene_path, "--out", out, "--report", rep, expect=0)
    optimized, report = tcpromp.optimize(tour_promp, tcpromp.Scene.load(str(scene_path)))
    assert optimized.to_json() == out.read_text()
    theirs = json.loads(rep.read_text())
    assert without_times(report.to_dict()) == without_times(theirs)
    assert report.passed is True and report.passed == theirs["verification"]["passed"]
    assert not report.shortfalls
    assert report.feature_steps == theirs["feature_steps"]
    assert 0.0 < report.range_kept <= 1.0


def test_optimize_bad_input(tour_promp, scene_path):
    s = tcpromp.Scene.load(str(scene_path))
    with pytest.raises(ValueError, match="at least"):
        tcpromp.optimize(tour_promp, s, samples=10)
    with pytest.raises(ValueError, match="margin"):
        tcpromp.optimize(tour_promp, s, margin=float("nan"))
    six = tcpromp.ProMP.from_trajectories(np.zeros((2, 30, 6)) + np.linspace(0, 1, 30)[:, None])
    with pytest.raises(ValueError, match="dofs|joints"):
        tcpromp.optimize(six, s)


def test_adapt_equals_cli(cli, tmp_path, scene_path):
    out = tmp_path / "adapt"
    cli("adapt", "--scene", scene_path, "--out", out, "--seed", "0")
    trajectory, result = tcpromp.adapt(tcpromp.Scene.load(str(scene_path)), seed=0,
                                       plan_out=str(tmp_path / "plan.json"))
    theirs = json.loads((out / "result.json").read_text())
    assert result["success"] is True
    assert without_times(result) == without_times(theirs)
    assert trajectory.to_csv() == (out / "trajectory.csv").read_text()
    # Every success goes through the ground-truth check: the returned trajectory is clear.
    assert tcpromp.check(tcpromp.Scene.load(str(scene_path)), trajectory).clear
    # Online only, from the plan: the same trajectory for the same seed.
    again, r2 = tcpromp.adapt(tcpromp.Scene.load(str(scene_path)), seed=0,
                              plan=str(tmp_path / "plan.json"))
    assert r2["plan_reused"] is True and again.to_csv() == trajectory.to_csv()


def test_adapt_no_solution_and_bad_input(scene_path, root, tmp_path):
    s = tcpromp.Scene.load(str(scene_path))
    with pytest.raises(ValueError, match="executions"):
        tcpromp.adapt(s, executions=0)
    with pytest.raises(ValueError, match="grid"):
        tcpromp.adapt(s, grid=1)
    other = tcpromp.Scene.load(str(root / "scenes" / "three_obstacles.toml"))
    plan = tmp_path / "p.json"
    tcpromp.adapt(s, plan_out=str(plan), seed=0)
    with pytest.raises(ValueError, match="scene"):
        tcpromp.adapt(other, plan=str(plan))
    no_obstacle = tcpromp.Scene.from_dict({
        "name": "empty", "robot": "xarm7",
        "start": {"position": [0.25, 0.0, 0.10], "quaternion_wxyz": [0.0, 1.0, 0.0, 0.0]},
        "end": {"position": [0.55, 0.0, 0.10], "quaternion_wxyz": [0.0, 1.0, 0.0, 0.0]}})
    with pytest.raises(ValueError, match="obstacle"):
        tcpromp.adapt(no_obstacle)
    # An end pose no tool can reach: no safe movement.
    far = tcpromp.Scene.from_dict({
        "name": "far", "robot": "xarm7",
        "obstacles": [{"type": "cylinder", "x": 0.40, "y": 0.0, "z_min": 0.0, "z_max": 0.20,
                       "radius": 0.03623}],
        "start": {"position": [0.25, 0.0, 0.10], "quaternion_wxyz": [0.0, 1.0, 0.0, 0.0]},
        "end": {"position": [2.5, 0.0, 0.10], "quaternion_wxyz": [0.0, 1.0, 0.0, 0.0]}})
    with pytest.raises(tcpromp.NoSolution, match="out of reach") as e:
        tcpromp.adapt(far)
    assert e.value.result["success"] is False and "out of reach" in e.value.result["reason"]
    assert not isinstance(e.value, ValueError)


def test_long_calls_release_the_gil(tour_promp, scene_path):
    """A Python thread keeps running while optimize works (the GIL is released)."""
    import threading
    import time

    s = tcpromp.Scene.load(str(scene_path))
    ticks, stop = [0], threading.Event()

    def count():
        while not stop.is_set():
            ticks[0] += 1
            time.sleep(0.001)

    t = threading.Thread(target=count)
    t.start()
    t0 = time.perf_counter()
    tcpromp.optimize(tour_promp, s)
    elapsed = time.perf_counter() - t0
    stop.set()
    t.join()
    # With the GIL held the thread could not tick during the call (~1 s; up to ~1000 ticks).
    assert elapsed > 0.1 and ticks[0] >= 20, (ticks[0], elapsed)
