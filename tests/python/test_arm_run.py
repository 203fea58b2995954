"""Trials of a task from its spec in the physics (``arm.run``): typed results, the physics'
verdict against the spec's literals, recordings of a trial, bad input, and the
``skillplan arm run`` command."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from skillplan import arm
from skillplan.cli import main


@pytest.fixture(scope="module")
def workshop():
    task = arm.Task.builtin("workshop")
    recs = arm.demonstrations(task, n=4, seed=11)
    return task, recs, arm.learn(task, recs)


def test_demonstrations_are_recordings_of_the_spec(workshop):
    task, recs, _ = workshop
    assert len(recs) == 4 and all(isinstance(r, arm.Recording) for r in recs)
    for r in recs:
        assert [s["name"] for s in r.segments] == task.chain
    with pytest.raises(ValueError, match="own demonstrations"):
        arm.demonstrations(arm.Task.from_dict({**task.to_dict(), "name": "mine"}))


def test_a_trial_runs_in_the_physics_and_says_so_in_types(workshop, tmp_path):
    task, recs, skills = workshop
    t = arm.run(task, skills, recs, 3001, mcap=tmp_path / "t.mcap")
    assert isinstance(t, arm.TrialResult)
    assert t.success and t.task_done and t.failure is None, t.failure
    assert [s.name for s in t.skills] == task.chain
    assert all(isinstance(s, arm.SkillResult) and s.planned and s.done for s in t.skills)
    assert t.skills_done == 3 and t.collisions == 0 and not t.knocked_over
    n = len(t.gripper)
    assert t.q.shape == (n, 7) and t.ee.shape == (n, 4, 4) and len(t.labels) == n
    assert t.objects.shape == (n, 2, 4, 4)
    # The physics' end: the sander held above the vise (the spec's success literals).
    assert t.held == "sander"
    sander, vise = t.final_objects[0, :3, 3], t.final_objects[1, :3, 3]
    assert sander[2] > vise[2] + 0.05 and np.linalg.norm(sander[:2] - vise[:2]) < 0.1
    # The end frame the trial reports is the robot's FK of its joints at the start.
    robot = arm.Robot.ur5()
    np.testing.assert_allclose(robot.fk(t.q[0], "grasp_link"), t.ee[0], atol=1e-9)
    # Per skill: costs per iteration (8), steps adding up to the trajectory.
    assert all(s.costs.shape == (8,) for s in t.skills)
    assert sum(s.steps for s in t.skills) == n - 1
    d = json.loads(json.dumps(t.to_dict()))
    assert d["success"] and [s["name"] for s in d["skills"]] == task.chain
    # The MCAP recording reads back as a recording of the task, labelled by the plan.
    back = arm.Recording.from_mcap(task, tmp_path / "t.mcap")
    assert len(back) == n and back.labels == t.labels
    np.testing.assert_allclose(back.q, t.q, atol=1e-9)
    assert back.held[-1] == "sander"


def test_a_trial_on_a_given_scene_and_its_errors(workshop):
    task, recs, skills = workshop
    base = arm.run(task, skills, recs, 3002)
    named = {n: base.scene[i] for i, n in enumerate(base.object_names)}
    again = arm.run(task, skills, recs, scene=named)
    # The same scene and planner seeds give the same trial (the poses passed through 4 x 4
    # matrices, a rounding apart).
    assert again.success == base.success
    np.testing.assert_allclose(again.q, base.q, atol=1e-9)
    with pytest.raises(ValueError, match="missing"):
        arm.run(task, skills, recs, scene={"sander": base.scene[0]})
    with pytest.raises(ValueError, match=r"\(2, 4, 4\)"):
        arm.run(task, skills, recs, scene=np.eye(4)[None])
    bad = base.scene.copy()
    bad[0, 0, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        arm.run(task, skills, recs, scene=bad)
    other = arm.demonstrations("assembly", n=1)
    with pytest.raises(ValueError, match=r"recordings\[0\] is a recording of task 'assembly', not of 'workshop'"):
        arm.run(task, skills, other, 3002)
    with pytest.raises(ValueError, match="Recording"):
        arm.run(task, skills, [object()], 3002)


def test_a_task_scene_checks_collisions_runs_the_physics_and_gives_the_trial(workshop):
    task, recs, skills = workshop
    base = arm.run(task, skills, recs, 3001)
    scene = arm.Scene.from_task(task, base.scene)
    # The random scene of a seed is the one its trial drew.
    drawn = arm.Scene.random(task, 3001)
    np.testing.assert_allclose(np.stack([p for _, _, p in drawn.objects]), base.scene, atol=1e-12)
    assert scene.object_names == task.objects == ["sander", "vise"]
    assert scene.obstacle_names == ["table", "sander", "vise"]
    for i, (_, _, pose) in enumerate(scene.objects):
        np.testing.assert_allclose(pose, base.scene[i], atol=1e-12)
    robot = arm.Robot.ur5()
    assert not arm.in_collision(robot, base.q[0], scene)
    # The same trial from the Scene as from its poses.
    again = arm.run(task, skills, recs, scene=scene)
    np.testing.assert_allclose(again.q, base.q, atol=1e-9)
    # The trial's trajectory run in the physics of the task's scene grasps the sander and
    # holds it above the vise, touching nothing else.
    rep = arm.execute(robot, scene, base.q, base.gripper, base.dt)
    assert rep["grasped"] == "sander" and rep["collisions"] == 0 and not rep["knocked_over"]
    sander, vise = rep["final_poses"][0, :3, 3], rep["final_poses"][1, :3, 3]
    assert sander[2] > vise[2] + 0.05
    with pytest.raises(ValueError, match="lock_distance comes from the task's spec"):
        arm.execute(robot, scene, base.q, base.gripper, base.dt, lock_distance=0.01)
    with pytest.raises(ValueError, match="whose robot is"):
        arm.execute(arm.Robot.wam7(), scene, np.zeros((2, 8)), "open", 0.05)
    with pytest.raises(ValueError, match=r"\(2, 4, 4\)"):
        arm.Scene.from_task(task, base.scene[:1])
    with pytest.raises(ValueError, match="has the objects"):
        arm.run("assembly", skills, recs, scene=scene)


def test_a_trial_keeps_its_object_poses_and_plots_them(workshop):
    pytest.importorskip("matplotlib")
    task, recs, skills = workshop
    t = arm.run(task, skills, recs, 3001)  # trace=True, the default
    n = len(t.q)
    assert t.objects.shape == (n, 2, 4, 4)
    np.testing.assert_allclose(t.objects[0], t.scene, atol=1e-12)
    np.testing.assert_allclose(t.objects[-1], t.final_objects, atol=1e-12)
    top, costs, dist = arm.plot_trial(t).axes
    assert "physics moved them" in dist.get_title()
    assert dist.get_xlabel() == "time (s)"
    # One line per skill and object, the sander's ending at the grasp (held: it follows).
    assert len(dist.get_lines()) == len(t.skills) * 2
    held = np.linalg.norm(t.ee[-1, :3, 3] - t.objects[-1, 0, :3, 3])
    assert dist.get_lines()[-2].get_ydata()[-1] == pytest.approx(held)
    assert held < 0.2
    # Without the trace the panel uses the start poses and says so.
    untraced = dataclasses.replace(t, objects=None)
    assert "START poses" in arm.plot_trial(untraced).axes[2].get_title()
    with pytest.raises(ValueError, match="trace=False"):
        untraced.recording(task)


def test_a_trial_that_fails_says_why(workshop):
    task, recs, skills = workshop
    # A vise out of reach of the UR5: the lift cannot be planned, an honest failure.
    t0 = arm.run(task, skills, recs, 3003)
    scene = t0.scene.copy()
    scene[1, :3, 3] = [3.0, 3.0, scene[1, 2, 3]]
    t = arm.run(task, skills, recs, scene=scene)
    assert not t.success and t.failure
    last = t.skills[-1]
    assert not last.done and last.failure


def test_the_cli_runs_a_task_and_its_json_is_the_contract(workshop, tmp_path, capsys):
    assert main(["arm", "run", "workshop", "--trials", "1", "--seed", "3001", "--json",
                 "--plots", str(tmp_path), "--mcap", str(tmp_path)]) == 0  # fmt: skip
    out = json.loads(capsys.readouterr().out)
    assert out["task"] == "workshop" and out["success_rate"] == 1.0
    (t,) = out["trials"]
    assert t["seed"] == 3001 and t["success"]
    assert [s["name"] for s in t["skills"]] == ["APPROACH", "GRASP", "LIFT"]
    assert (tmp_path / "workshop_3001.png").stat().st_size > 1000
    assert (tmp_path / "workshop_3001.mcap").stat().st_size > 1000
    # A user's task file with the demonstrations as recordings in a folder.
    task, recs, _ = workshop
    demos = tmp_path / "demos"
    demos.mkdir()
    for i, r in enumerate(recs):
        r.to_mcap(demos / f"demo_{i}.mcap")
    spec = tmp_path / "mine.json"
    d = task.to_dict()
    d["name"] = "mine"
    spec.write_text(json.dumps(d))
    assert main(["arm", "run", str(spec), "--demos", str(demos), "--trials", "1",
                 "--seed", "3001"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "mine: 1 trial(s)" in text and "task success: 1/1" in text
    # No recordings there: one line naming the folder, status 2.
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["arm", "run", str(spec), "--demos", str(empty)]) == 2
    assert "no .mcap recordings" in capsys.readouterr().err
