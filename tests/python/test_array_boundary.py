"""Every public callable that takes arrays refuses bad ones with a ValueError naming the
argument.

The test walks the public API: the package ``skillplan`` and its public submodules (the
names in their ``__all__``; classes with their constructors, methods, class and static
methods), and the native module ``skillplan._native`` through its stub ``_native.pyi``,
which is checked against the built module (the same callables, the same parameter names).
A native parameter takes an array when the stub annotates it with one (``_F64``); a
Python parameter when it is named as one (``ARRAY_PARAMS``: the stub's array parameters
are all named so, and a Python parameter annotated as an ndarray must be too), unless
``NOT_ARRAY`` says why not. Every callable found must have an entry in ``CASES``, a valid
example call, so that a new array-taking function without one fails here.

For each entry and each of its arrays the test checks that the valid call works and that
NaN, +inf, -inf, a wrong shape and a wrong dtype (complex, object, str, bool) each raise a
ValueError whose message names the argument. The policy (``skillplan._checks``): the
package's functions take any array-like of real numbers in any memory layout (a strided
view, a Fortran-ordered array, float32, a list) and make it C-contiguous float64, as
scikit-learn does, so those must work too; the native module takes C-contiguous float64
numpy arrays only, so there those are refused as well.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import json
import pkgutil
import re
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Callable, Dict, Iterator, List, Optional, Tuple

import numpy as np
import pytest

import skillplan
from skillplan import GaussianMixture, SkillModel, Standardizer, _native, arm, cem, needle, record

# --- What the walk finds ------------------------------------------------------------------

#: Parameter names that mean an array in the Python API (see the module docstring).
ARRAY_PARAMS = {
    "X", "x", "sample_weight", "resp_init", "weights", "means", "covariances", "mean",
    "scale", "cov", "param_scale", "q", "q0", "qs", "target", "point", "out", "trajectory",
    "trajectories", "time", "gripper", "objects", "poses", "scene", "rows", "trial", "start",
    "demonstrations", "demos", "targets",
}  # fmt: skip

#: Parameters named as arrays that take something else.
NOT_ARRAY = {
    ("skillplan.arm.in_collision", "scene"): "a Scene",
    ("skillplan.arm.colliding_pairs", "scene"): "a Scene",
    ("skillplan.arm.distance", "scene"): "a Scene",
    ("skillplan.arm.execute", "scene"): "a Scene",
    ("skillplan.arm.plot_trial", "trial"): "a TrialResult",
    ("skillplan._native.cem_optimize", "evaluate"): "a callable (the arrays it gets are ours)",
}

#: Result records: frozen dataclasses the package fills and returns, whose constructors are
#: not an entry point (their fields are not checked).
RECORDS = {
    "skillplan.cem.CemResult",
    "skillplan.arm.SkillResult",
    "skillplan.arm.TrialResult",
    "skillplan.needle.Gate",
    "skillplan.needle.Surface",
}

_STUB = Path(skillplan.__file__).with_name("_native.pyi")
_ARRAY_ANNOTATION = re.compile(r"_F64|_I64|ndarray|NDArray")


def _public_modules() -> List[Any]:
    names = sorted(
        m.name for m in pkgutil.iter_modules(skillplan.__path__) if not m.name.startswith("_")
    )
    return [skillplan] + [importlib.import_module(f"skillplan.{n}") for n in names]


def _routines(cls: type) -> Iterator[Tuple[str, Callable]]:
    """The constructor and the public methods of a class of the package (its bases of the
    package included)."""
    seen = set()
    for klass in cls.__mro__:
        if not klass.__module__.startswith("skillplan"):
            continue
        for name, attr in vars(klass).items():
            if name in seen or (name.startswith("_") and name != "__init__"):
                continue
            fn = attr.__func__ if isinstance(attr, (classmethod, staticmethod)) else attr
            if inspect.isfunction(fn):
                seen.add(name)
                yield name, fn


def python_callables() -> Dict[str, Callable]:
    """Qualified name -> function of every public callable of the Python API, each once
    (under the first module that exports it)."""
    out: Dict[str, Callable] = {}
    seen = set()
    for mod in _public_modules():
        names = getattr(mod, "__all__", None) or [n for n in vars(mod) if not n.startswith("_")]
        for name in names:
            obj = getattr(mod, name)
            qual = f"{mod.__name__}.{name}"
            if inspect.isclass(obj):
                if (
                    id(obj) in seen
                    or not obj.__module__.startswith("skillplan")
                    or issubclass(obj, BaseException)
                ):
                    continue
                seen.add(id(obj))
                if qual in RECORDS:
                    continue
                for mname, fn in _routines(obj):
                    out[f"{qual}.{mname}"] = fn
            elif inspect.isfunction(obj) and id(obj) not in seen:
                seen.add(id(obj))
                out[qual] = obj
    return out


def _params(fn: Callable) -> List[inspect.Parameter]:
    ps = list(inspect.signature(fn).parameters.values())
    if ps and ps[0].name in ("self", "cls"):
        ps = ps[1:]
    return [p for p in ps if p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def python_array_params() -> Dict[str, List[str]]:
    """Qualified name -> its array parameters, for the array-taking callables."""
    out = {}
    for qual, fn in python_callables().items():
        names = [
            p.name
            for p in _params(fn)
            if p.name in ARRAY_PARAMS and (qual, p.name) not in NOT_ARRAY
        ]
        if names:
            out[qual] = names
    return out


@dataclass
class StubCallable:
    qual: str  # skillplan._native.[Class.]name
    params: List[Tuple[str, str]]  # (name, annotation)
    is_init: bool = False


def stub_callables() -> Dict[str, StubCallable]:
    tree = ast.parse(_STUB.read_text(encoding="utf-8"))

    def params(f: ast.FunctionDef) -> List[Tuple[str, str]]:
        a = f.args
        every = a.posonlyargs + a.args + a.kwonlyargs
        return [
            (p.arg, ast.unparse(p.annotation) if p.annotation else "")
            for p in every
            if p.arg not in ("self", "cls")
        ]

    def is_property(f: ast.FunctionDef) -> bool:
        return any(ast.unparse(d) == "property" for d in f.decorator_list)

    out = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            out[f"skillplan._native.{node.name}"] = StubCallable(
                f"skillplan._native.{node.name}", params(node)
            )
        elif isinstance(node, ast.ClassDef):
            for f in node.body:
                if not isinstance(f, ast.FunctionDef) or is_property(f):
                    continue
                if f.name.startswith("_") and f.name != "__init__":
                    continue
                qual = f"skillplan._native.{node.name}.{f.name}"
                out[qual] = StubCallable(qual, params(f), is_init=f.name == "__init__")
    return out


def native_array_params() -> Dict[str, List[str]]:
    out = {}
    for qual, c in stub_callables().items():
        names = [
            n for n, ann in c.params if _ARRAY_ANNOTATION.search(ann) and (qual, n) not in NOT_ARRAY
        ]
        if names:
            out[qual] = names
    return out


def _runtime_native() -> Dict[str, Optional[Callable]]:
    """Qualified name -> object of every public callable of the built native module
    (``None`` for a class whose constructor the stub may or may not give)."""
    out: Dict[str, Optional[Callable]] = {}
    for name, obj in vars(_native).items():
        if name.startswith("_"):
            continue
        if inspect.isclass(obj):
            if issubclass(obj, BaseException):
                continue
            for mname, attr in vars(obj).items():
                if not mname.startswith("_"):
                    fn = attr.__func__ if isinstance(attr, staticmethod) else attr
                    if inspect.isroutine(fn):
                        out[f"skillplan._native.{name}.{mname}"] = getattr(obj, mname)
        elif inspect.isroutine(obj):
            out[f"skillplan._native.{name}"] = obj
    return out


# --- The table of valid calls -------------------------------------------------------------


@dataclass
class Arg:
    """One array argument of a valid call."""

    value: np.ndarray
    #: How the array is passed (e.g. inside a list).
    wrap: Callable[[Any], Any] = lambda a: a
    kind: str = "float"  # or "bool"
    #: An output buffer: its values are not read, and it is taken as it is (never copied).
    output: bool = False
    #: A longer last axis is valid too (the number of features of data to fit).
    free_last: bool = False
    #: float32 passes (not for mixture weights, which must sum to one within 1e-9).
    float32: bool = True


@dataclass
class Case:
    """A valid call: ``call(**{name: arg.wrap(arg.value)})``."""

    call: Callable[..., Any]
    arrays: Dict[str, Arg]
    #: The native module: C-contiguous float64 numpy arrays only.
    strict: bool = False


def _world(tmp: Path) -> SimpleNamespace:
    w = SimpleNamespace(tmp=tmp)
    rng = np.random.default_rng(0)
    w.X = np.vstack([rng.normal(-3, 1, (15, 3)), rng.normal(3, 1, (15, 3))])
    w.names = ["a", "b", "c"]
    w.gm = GaussianMixture(2, random_state=0).fit(w.X)
    w.resp = np.zeros((30, 2))
    w.resp[:15, 0] = w.resp[15:, 1] = 1.0
    w.skill = SkillModel.fit("reach", w.names, w.X, 1)
    w.std = w.skill.standardizer
    # Needle Master: a random level and a scripted trial of it.
    w.level = needle.random_level(0)
    w.start = np.array(needle.random_start())
    w.trial = needle.demonstrate(w.level, 0, start=w.start)
    w.needle_skills = needle.learn(demonstrations=[(w.level, [w.trial])], n_components=1, n_init=1)
    # Arms: the UR5 of the workshop task and a scripted demonstration of it.
    w.robot = arm.Robot.ur5()
    w.q = np.array([0.3, -1.2, 1.5, -1.0, -1.4, 0.2, 0.02])  # away from singularities
    w.pose = w.robot.fk(w.q, "grasp_link")
    w.point = np.array([0.0, 0.0, 0.05])
    w.point_pose = w.pose.copy()
    w.point_pose[:3, 3] += w.pose[:3, :3] @ w.point
    w.task = arm.Task.builtin("workshop")
    w.recs = arm.demonstrations(w.task, n=2, seed=11)
    w.arm_skills = arm.learn(w.task, w.recs, n_components=1)
    w.scene = arm.Scene.random(w.task, 0)
    w.poses = np.stack([p for _, _, p in w.scene.objects])
    w.placements = np.array([[0.45, -0.15, 0.0], [0.45, 0.2, 0.3]])
    rec = w.recs[0]
    w.rec = (rec.time, rec.q, rec.gripper, rec.objects)
    w.traj = np.ascontiguousarray(rec.q[:4])
    w.planner = arm.PlannerConfig(n_samples=2, n_iter=1)
    return w


def _rollout(X: np.ndarray):
    return -np.sum(X**2, axis=1), np.ones(len(X), bool)


def _evaluate(X: np.ndarray):
    ll = -np.sum(X**2, axis=1)
    return ll, ll.copy(), np.zeros(len(X)), [None] * len(X)


_FIT = dict(max_iter=5, tol=1e-3, reg_covar=1e-6, n_init=1, seed=0, init="kmeans")


def _cases(w: SimpleNamespace) -> Dict[str, List[Case]]:
    X, gm, skill, robot, q = w.X, w.gm, w.skill, w.robot, w.q
    nat_gm, nat_skill, nat_robot = gm._native, skill._native, robot.native
    level, trial = w.level, w.trial
    t, rq, rg, ro = w.rec
    qs = np.stack([q, 0.5 * q, 0.2 * q])
    links = np.zeros((robot.n_links, 4, 4))
    one = lambda x: {"X": Arg(x)}  # noqa: E731
    onex = lambda x: {"x": Arg(x)}  # noqa: E731 - the natives' name
    demos = lambda a: [(level, [a])]  # noqa: E731
    native_demos = lambda a: [(level.native, [a])]  # noqa: E731
    recs = [r.native for r in w.recs]
    fit_arrays = lambda x="X": {  # noqa: E731
        x: Arg(X, free_last=True),
        "sample_weight": Arg(np.ones(30)),
        "resp_init": Arg(w.resp),
    }
    mixture = lambda: {  # noqa: E731
        "weights": Arg(gm.weights_, float32=False),
        "means": Arg(gm.means_),
        "covariances": Arg(gm.covariances_),
    }
    C = Case
    py: Dict[str, List[Case]] = {
        # The estimators.
        "skillplan.GaussianMixture.fit": [
            C(lambda X, sample_weight, resp_init: GaussianMixture(2, max_iter=5).fit(
                X, sample_weight=sample_weight, resp_init=resp_init), fit_arrays())
        ],
        "skillplan.GaussianMixture.fit_predict": [
            C(lambda X, sample_weight, resp_init: GaussianMixture(2, max_iter=5).fit_predict(
                X, sample_weight=sample_weight, resp_init=resp_init), fit_arrays())
        ],
        "skillplan.GaussianMixture.from_parameters": [
            C(GaussianMixture.from_parameters, mixture())
        ],
        "skillplan.GaussianMixture.score_samples": [C(lambda X: gm.score_samples(X), one(X))],
        "skillplan.GaussianMixture.score": [C(lambda X: gm.score(X), one(X))],
        "skillplan.GaussianMixture.predict_proba": [C(lambda X: gm.predict_proba(X), one(X))],
        "skillplan.GaussianMixture.predict": [C(lambda X: gm.predict(X), one(X))],
        "skillplan.GaussianMixture.bic": [C(lambda X: gm.bic(X), one(X))],
        "skillplan.GaussianMixture.aic": [C(lambda X: gm.aic(X), one(X))],
        "skillplan.SkillModel.fit": [
            C(lambda X: SkillModel.fit("reach", w.names, X, 1), {"X": Arg(X)})
        ],
        "skillplan.SkillModel.log_pdf": [C(lambda x: skill.log_pdf(x), {"x": Arg(X[0].copy())})],
        "skillplan.SkillModel.score_samples": [C(lambda X: skill.score_samples(X), one(X))],
        "skillplan.Standardizer.__init__": [
            C(Standardizer, {"mean": Arg(np.zeros(3)), "scale": Arg(np.ones(3))})
        ],
        "skillplan.Standardizer.transform": [C(lambda X: w.std.transform(X), one(X))],
        "skillplan.cem.optimize": [
            C(lambda mean, cov, param_scale: cem.optimize(
                _rollout, mean, cov, param_scale=param_scale, n_samples=8, n_iter=2),
              {"mean": Arg(np.zeros(2)), "cov": Arg(np.eye(2)), "param_scale": Arg(np.ones(2))})
        ],
        # Needle Master.
        "skillplan.needle.save_trial": [
            C(lambda rows: needle.save_trial(w.tmp / "t.csv", rows), {"rows": Arg(trial)})
        ],
        "skillplan.needle.trial_to_text": [C(needle.trial_to_text, {"rows": Arg(trial)})],
        "skillplan.needle.replay": [C(lambda trial: needle.replay(level, trial), {"trial": Arg(trial)})],
        "skillplan.needle.segment": [C(lambda trial: needle.segment(level, trial), {"trial": Arg(trial)})],
        "skillplan.needle.features": [
            C(lambda trial: needle.features(level, trial), {"trial": Arg(trial)})
        ],
        "skillplan.needle.demonstrate": [
            C(lambda start: needle.demonstrate(level, 0, start=start), {"start": Arg(w.start)})
        ],
        "skillplan.needle.plan": [
            C(lambda start: needle.plan(level, w.needle_skills, "naive", start=start),
              {"start": Arg(w.start)}),
            C(lambda start: needle.plan(level, w.needle_skills, "naive", start=start),
              {"start": Arg(trial)}),
        ],
        "skillplan.needle.render": [
            C(lambda trajectories: needle.render(level, trajectories),
              {"trajectories": Arg(trial, wrap=lambda a: [a])})
        ],
        "skillplan.needle.training_steps": [
            C(needle.training_steps, {"demonstrations": Arg(trial, wrap=demos)})
        ],
        "skillplan.needle.learn": [
            C(lambda demonstrations: needle.learn(
                demonstrations=demonstrations, n_components=1, n_init=1),
              {"demonstrations": Arg(trial, wrap=demos)})
        ],
        "skillplan.record.write_needle_trial": [
            C(lambda trial: record.write_needle_trial(w.tmp / "t.mcap", level, trial),
              {"trial": Arg(trial)})
        ],
        # Arms.
        "skillplan.arm.Robot.fk": [
            C(lambda q: robot.fk(q), {"q": Arg(q)}),
            C(lambda q: robot.fk(q, "grasp_link"), {"q": Arg(q)}),
            C(lambda q, out: robot.fk(q, out=out), {"q": Arg(q), "out": Arg(links, output=True)}),
        ],
        "skillplan.arm.Robot.jacobian": [
            C(lambda q, point: robot.jacobian(q, "grasp_link", point),
              {"q": Arg(q), "point": Arg(w.point)})
        ],
        "skillplan.arm.Robot.ik": [
            C(lambda target, q0: robot.ik("grasp_link", target, q0),
              {"target": Arg(w.pose), "q0": Arg(q)}),
            # point is one of ik's keywords (**config), not in its signature.
            C(lambda point: robot.ik("grasp_link", w.point_pose, q, point=point),
              {"point": Arg(w.point)}),
        ],
        "skillplan.arm.Robot.ik_path": [
            C(lambda targets, q0: robot.ik_path("grasp_link", targets, q0),
              {"targets": Arg(np.stack([w.pose, w.pose])), "q0": Arg(q)}),
            C(lambda point: robot.ik_path("grasp_link", w.point_pose[None], q, point=point),
              {"point": Arg(w.point)}),
        ],
        "skillplan.arm.Robot.fk_batch": [C(lambda qs: robot.fk_batch(qs, "grasp_link"), {"qs": Arg(qs)})],
        "skillplan.arm.in_collision": [C(lambda q: arm.in_collision(robot, q, w.scene), {"q": Arg(q)})],
        "skillplan.arm.colliding_pairs": [
            C(lambda q: arm.colliding_pairs(robot, q, w.scene), {"q": Arg(q)})
        ],
        "skillplan.arm.distance": [C(lambda q: arm.distance(robot, q, w.scene), {"q": Arg(q)})],
        "skillplan.arm.execute": [
            C(lambda trajectory, gripper: arm.execute(robot, w.scene, trajectory, gripper, 0.05),
              {"trajectory": Arg(w.traj), "gripper": Arg(np.zeros(4, bool), kind="bool")})
        ],
        "skillplan.arm.Scene.from_task": [
            C(lambda poses: arm.Scene.from_task(w.task, poses), {"poses": Arg(w.poses)}),
            C(lambda poses: arm.Scene.from_task(w.task, poses), {"poses": Arg(w.placements)}),
        ],
        "skillplan.arm.Recording.from_arrays": [
            C(lambda time, q, gripper, objects: arm.Recording.from_arrays(
                w.task, time, q, gripper, objects),
              {"time": Arg(t), "q": Arg(rq), "gripper": Arg(rg, kind="bool"), "objects": Arg(ro)})
        ],
        "skillplan.arm.plan": [
            C(lambda scene: arm.plan(w.task, w.arm_skills, w.recs, 0, scene=scene, config=w.planner),
              {"scene": Arg(w.poses)})
        ],
        "skillplan.arm.run": [
            C(lambda scene: arm.run(w.task, w.arm_skills, w.recs, 0, scene=scene,
                                    config=w.planner, trace=False),
              {"scene": Arg(w.poses)})
        ],
    }  # fmt: skip
    N = lambda call, arrays: Case(call, arrays, strict=True)  # noqa: E731
    NG, NS, NR = _native.NativeGaussianMixture, _native.NativeSkillModel, _native.NativeRobot
    nat: Dict[str, List[Case]] = {
        "skillplan._native.NativeGaussianMixture.__init__": [N(NG, mixture())],
        "skillplan._native.NativeGaussianMixture.fit": [
            N(lambda x, sample_weight, resp_init: NG.fit(
                x, 2, sample_weight=sample_weight, resp_init=resp_init, **_FIT), fit_arrays("x"))
        ],
        "skillplan._native.NativeGaussianMixture.score_samples": [N(nat_gm.score_samples, onex(X))],
        "skillplan._native.NativeGaussianMixture.score": [N(nat_gm.score, onex(X))],
        "skillplan._native.NativeGaussianMixture.predict_proba": [N(nat_gm.predict_proba, onex(X))],
        "skillplan._native.NativeGaussianMixture.predict": [N(nat_gm.predict, onex(X))],
        "skillplan._native.NativeGaussianMixture.bic": [N(nat_gm.bic, onex(X))],
        "skillplan._native.NativeSkillModel.__init__": [
            N(lambda mean, scale: NS("reach", w.names, mean, scale, nat_skill.gmm),
              {"mean": Arg(w.std.mean), "scale": Arg(w.std.scale)})
        ],
        "skillplan._native.NativeSkillModel.fit": [
            N(lambda x: NS.fit("reach", w.names, x, 1, **_FIT), onex(X))
        ],
        "skillplan._native.NativeSkillModel.fit_by_bic": [
            N(lambda x: NS.fit_by_bic("reach", w.names, x, [1, 2], **_FIT), onex(X))
        ],
        "skillplan._native.NativeSkillModel.log_pdf": [N(nat_skill.log_pdf, {"x": Arg(X[0].copy())})],
        "skillplan._native.NativeSkillModel.score_samples": [N(nat_skill.score_samples, onex(X))],
        "skillplan._native.cem_optimize": [
            N(lambda mean, cov: _native.cem_optimize(
                _evaluate, 2, json.dumps({"n_samples": 8, "n_iter": 2}), mean=mean, cov=cov),
              {"mean": Arg(np.zeros(2)), "cov": Arg(np.eye(2))})
        ],
        "skillplan._native.save_trial": [
            N(lambda rows: _native.save_trial(str(w.tmp / "n.csv"), rows), {"rows": Arg(trial)})
        ],
        "skillplan._native.trial_to_text": [N(_native.trial_to_text, {"rows": Arg(trial)})],
        "skillplan._native.replay": [
            N(lambda rows: _native.replay(level.native, rows), {"rows": Arg(trial)})
        ],
        "skillplan._native.needle_segment": [
            N(lambda rows: _native.needle_segment(level.native, rows), {"rows": Arg(trial)})
        ],
        "skillplan._native.needle_features": [
            N(lambda rows: _native.needle_features(level.native, rows), {"rows": Arg(trial)})
        ],
        "skillplan._native.needle_learn": [
            N(lambda demos: _native.needle_learn(demos, n_components=1, n_init=1),
              {"demos": Arg(trial, wrap=native_demos)})
        ],
        "skillplan._native.record_write_needle_trial": [
            N(lambda rows: _native.record_write_needle_trial(str(w.tmp / "n.mcap"), level.native, rows),
              {"rows": Arg(trial)})
        ],
        "skillplan._native.NativeRobot.fk": [N(nat_robot.fk, {"q": Arg(q)})],
        "skillplan._native.NativeRobot.fk_into": [
            N(nat_robot.fk_into, {"q": Arg(q), "out": Arg(links, output=True)})
        ],
        "skillplan._native.NativeRobot.fk_link": [
            N(lambda q: nat_robot.fk_link(q, "grasp_link"), {"q": Arg(q)})
        ],
        "skillplan._native.NativeRobot.jacobian": [
            N(lambda q: nat_robot.jacobian(q, "grasp_link"), {"q": Arg(q)})
        ],
        "skillplan._native.NativeRobot.ik": [
            N(lambda target, q0: nat_robot.ik("grasp_link", target, q0),
              {"target": Arg(w.pose), "q0": Arg(q)})
        ],
        "skillplan._native.NativeRobot.ik_path": [
            N(lambda targets, q0: nat_robot.ik_path("grasp_link", targets, q0),
              {"targets": Arg(np.stack([w.pose, w.pose])), "q0": Arg(q)})
        ],
        "skillplan._native.NativeRobot.fk_batch": [
            N(lambda qs: nat_robot.fk_batch(qs, "grasp_link"), {"qs": Arg(qs)})
        ],
        "skillplan._native.in_collision": [
            N(lambda q: _native.in_collision(nat_robot, q, w.scene.native), {"q": Arg(q)})
        ],
        "skillplan._native.colliding_pairs": [
            N(lambda q: _native.colliding_pairs(nat_robot, q, w.scene.native), {"q": Arg(q)})
        ],
        "skillplan._native.distance": [
            N(lambda q: _native.distance(nat_robot, q, w.scene.native), {"q": Arg(q)})
        ],
        "skillplan._native.execute": [
            N(lambda trajectory: _native.execute(
                nat_robot, w.scene.native, trajectory, [False] * 4, 0.05),
              {"trajectory": Arg(w.traj)})
        ],
        "skillplan._native.NativeScene.from_task": [
            N(lambda poses: _native.NativeScene.from_task(w.task.native, poses),
              {"poses": Arg(w.poses[0].copy(), wrap=lambda a: [a, w.poses[1]])})
        ],
        "skillplan._native.NativeRecording.from_arrays": [
            N(lambda time, q, objects: _native.NativeRecording.from_arrays(
                w.task.native, time, q, rg.tolist(), objects),
              {"time": Arg(t), "q": Arg(rq), "objects": Arg(ro)})
        ],
        "skillplan._native.plan_task": [
            N(lambda scene: _native.plan_task(
                w.task.native, w.arm_skills._native, recs, 0, scene=scene, n_samples=2, n_iter=1),
              {"scene": Arg(w.poses)})
        ],
        "skillplan._native.run_trial": [
            N(lambda scene: _native.run_trial(
                w.task.native, w.arm_skills._native, recs, 0, scene=scene, n_samples=2, n_iter=1),
              {"scene": Arg(w.poses)})
        ],
    }  # fmt: skip
    return {**py, **nat}


#: The entries of the table (its keys, known without building the data).
CASE_NAMES = sorted(
    """
    skillplan.GaussianMixture.fit skillplan.GaussianMixture.fit_predict
    skillplan.GaussianMixture.from_parameters skillplan.GaussianMixture.score_samples
    skillplan.GaussianMixture.score skillplan.GaussianMixture.predict_proba
    skillplan.GaussianMixture.predict skillplan.GaussianMixture.bic skillplan.GaussianMixture.aic
    skillplan.SkillModel.fit skillplan.SkillModel.log_pdf skillplan.SkillModel.score_samples
    skillplan.Standardizer.__init__ skillplan.Standardizer.transform skillplan.cem.optimize
    skillplan.needle.save_trial skillplan.needle.trial_to_text skillplan.needle.replay
    skillplan.needle.segment skillplan.needle.features skillplan.needle.demonstrate
    skillplan.needle.plan skillplan.needle.render skillplan.needle.training_steps
    skillplan.needle.learn skillplan.record.write_needle_trial skillplan.arm.Robot.fk
    skillplan.arm.Robot.jacobian skillplan.arm.Robot.ik skillplan.arm.Robot.ik_path
    skillplan.arm.Robot.fk_batch
    skillplan.arm.in_collision skillplan.arm.colliding_pairs skillplan.arm.distance
    skillplan.arm.execute skillplan.arm.Scene.from_task skillplan.arm.Recording.from_arrays
    skillplan.arm.plan skillplan.arm.run
    skillplan._native.NativeGaussianMixture.__init__ skillplan._native.NativeGaussianMixture.fit
    skillplan._native.NativeGaussianMixture.score_samples
    skillplan._native.NativeGaussianMixture.score
    skillplan._native.NativeGaussianMixture.predict_proba
    skillplan._native.NativeGaussianMixture.predict skillplan._native.NativeGaussianMixture.bic
    skillplan._native.NativeSkillModel.__init__ skillplan._native.NativeSkillModel.fit
    skillplan._native.NativeSkillModel.fit_by_bic skillplan._native.NativeSkillModel.log_pdf
    skillplan._native.NativeSkillModel.score_samples skillplan._native.cem_optimize
    skillplan._native.save_trial skillplan._native.trial_to_text skillplan._native.replay
    skillplan._native.needle_segment skillplan._native.needle_features
    skillplan._native.needle_learn skillplan._native.record_write_needle_trial
    skillplan._native.NativeRobot.fk skillplan._native.NativeRobot.fk_into
    skillplan._native.NativeRobot.fk_link skillplan._native.NativeRobot.jacobian
    skillplan._native.NativeRobot.ik skillplan._native.NativeRobot.ik_path
    skillplan._native.NativeRobot.fk_batch
    skillplan._native.in_collision skillplan._native.colliding_pairs skillplan._native.distance
    skillplan._native.execute skillplan._native.NativeScene.from_task
    skillplan._native.NativeRecording.from_arrays skillplan._native.plan_task
    skillplan._native.run_trial
    """.split()
)


@pytest.fixture(scope="module")
def cases(tmp_path_factory) -> Dict[str, List[Case]]:
    return _cases(_world(tmp_path_factory.mktemp("boundary")))


# --- Variants of a valid array ------------------------------------------------------------


def _strided(a: np.ndarray) -> np.ndarray:
    v = np.repeat(a, 2, axis=-1)[..., ::2]
    assert not v.flags.c_contiguous and np.array_equal(v, a)
    return v


def bad_variants(arg: Arg, strict: bool) -> Iterator[Tuple[str, Any]]:
    """(label, array) pairs that must be refused."""
    a = arg.value
    if arg.kind == "float" and not arg.output:
        for label, v in (("NaN", np.nan), ("inf", np.inf), ("-inf", -np.inf)):
            b = a.copy()
            b.flat[a.size // 2] = v
            yield label, b
    yield "an extra axis", a[np.newaxis]
    yield "one axis fewer", a[0] if a.ndim > 1 else np.asarray(a[0])
    if not arg.free_last:
        yield "a longer last axis", np.concatenate([a, a[..., -1:]], axis=-1)
    if arg.kind == "float":
        dtypes = [np.complex128, object, str, np.bool_]
        if strict or arg.output:
            dtypes += [np.float32, np.int64]
    else:
        dtypes = [np.float64, np.int64, object, str]
    for dt in dtypes:
        yield f"dtype {np.dtype(dt)}", a.astype(dt)
    if strict or arg.output:
        yield "a strided view", _strided(a)
        if a.ndim >= 2:
            f = np.asfortranarray(a)
            assert not f.flags.c_contiguous
            yield "a Fortran-ordered array", f
    if strict:
        yield "a list", a.tolist()


def good_variants(arg: Arg, strict: bool) -> Iterator[Tuple[str, Any]]:
    """(label, array) pairs the package's functions convert (and the natives refuse)."""
    if strict or arg.output:
        return
    a = arg.value
    yield "a strided view", _strided(a)
    if a.ndim >= 2:
        yield "a Fortran-ordered array", np.asfortranarray(a)
    if arg.kind == "float" and arg.float32:
        yield "float32", a.astype(np.float32)
    yield "a list", a.tolist()


def names_argument(message: str, name: str) -> bool:
    pattern = "[xX]" if name in ("x", "X") else re.escape(name)
    return re.search(rf"(?<!\w){pattern}(?!\w)", message) is not None


# --- Tests --------------------------------------------------------------------------------


def test_the_stub_is_the_native_module():
    """The stub lists every public callable of the built module and nothing else, with the
    same parameter names (so discovery by its annotations sees the real module)."""
    stub = stub_callables()
    runtime = _runtime_native()
    inits = {q for q, c in stub.items() if c.is_init}
    assert sorted(set(runtime) - set(stub)) == [], "native callables missing from the stub"
    assert sorted(set(stub) - set(runtime) - inits) == [], "stub entries the module lacks"
    for qual, c in stub.items():
        if c.is_init:
            obj = getattr(_native, qual.split(".")[2])
        else:
            obj = runtime[qual]
        got = [p.name for p in _params(obj)]
        assert got == [n for n, _ in c.params], qual


def test_array_parameters_follow_one_naming():
    """The stub's array parameters are named as ARRAY_PARAMS says; a Python parameter
    annotated as an ndarray is named so too; NOT_ARRAY and RECORDS name real things."""
    stub_names = {n for names in native_array_params().values() for n in names}
    assert stub_names <= ARRAY_PARAMS, stub_names - ARRAY_PARAMS
    found = python_callables()
    for qual, fn in found.items():
        for p in _params(fn):
            ann = p.annotation if isinstance(p.annotation, str) else repr(p.annotation)
            if _ARRAY_ANNOTATION.search(ann):
                assert p.name in ARRAY_PARAMS or (qual, p.name) in NOT_ARRAY, (qual, p.name)
    stub = stub_callables()
    for qual, name in NOT_ARRAY:
        params = (
            [n for n, _ in stub[qual].params] if qual in stub else [p.name for p in _params(found[qual])]
        )
        assert name in params, (qual, name)
    for qual in RECORDS:
        mod, cls = qual.rsplit(".", 1)
        obj = getattr(importlib.import_module(mod), cls)
        assert obj.__dataclass_params__.frozen, qual


def test_every_array_taking_callable_has_a_valid_call(cases):
    discovered = {**python_array_params(), **native_array_params()}
    assert sorted(set(discovered) - set(cases)) == [], "array-taking callables without a case"
    assert sorted(set(cases) - set(discovered)) == [], "cases of callables not found"
    assert sorted(cases) == CASE_NAMES
    for qual, names in discovered.items():
        covered = {n for c in cases[qual] for n in c.arrays}
        assert set(names) <= covered, (qual, set(names) - covered)


@pytest.mark.parametrize("qual", CASE_NAMES)
def test_bad_arrays_raise_value_errors_naming_the_argument(cases, qual):
    if qual == "skillplan.needle.render":
        pytest.importorskip("matplotlib")
    problems = []
    for case in cases[qual]:
        kwargs = {n: arg.wrap(arg.value) for n, arg in case.arrays.items()}
        case.call(**kwargs)  # the valid call works
        for name, arg in case.arrays.items():
            for label, bad in bad_variants(arg, case.strict):
                try:
                    case.call(**{**kwargs, name: arg.wrap(bad)})
                except ValueError as e:
                    if not names_argument(str(e), name):
                        problems.append(f"{name} as {label}: the message does not name it: {e}")
                except (KeyboardInterrupt, SystemExit):
                    raise
                except BaseException as e:  # noqa: BLE001 - a TypeError, a PanicException...
                    problems.append(f"{name} as {label}: {type(e).__name__}: {e}")
                else:
                    problems.append(f"{name} as {label}: accepted")
            for label, good in good_variants(arg, case.strict):
                try:
                    case.call(**{**kwargs, name: arg.wrap(good)})
                except Exception as e:  # noqa: BLE001
                    problems.append(f"{name} as {label} (converted): {type(e).__name__}: {e}")
    assert not problems, f"{qual}:\n" + "\n".join(problems)


def test_integers_float64_cannot_hold_exactly_are_refused():
    """The public layer converts int arrays to float64, which is exact up to 2**53; beyond,
    the conversion would change what the user gave, so it is a ValueError naming the
    argument (2**53 itself is taken)."""
    import skillplan

    x = np.arange(30, dtype=np.int64).reshape(10, 3)
    x[0, 0] = 2**53
    skillplan.GaussianMixture(n_components=1).fit(x)
    for v in (2**53 + 1, -(2**53) - 1, np.iinfo(np.int64).min):
        x[0, 0] = v
        with pytest.raises(ValueError, match=rf"X holds the integer {v},"):
            skillplan.GaussianMixture(n_components=1).fit(x)
    u = np.full((4, 2), 2**63, dtype=np.uint64)
    with pytest.raises(ValueError, match="beyond 2\\*\\*53"):
        skillplan.GaussianMixture(n_components=1).fit(u)
