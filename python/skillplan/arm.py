"""Arm workcells: robot models from URDF, kinematics, collision checking and execution.

Units are metres and radians. Poses are ``(4, 4)`` homogeneous transforms in the robot's
base frame (its root link); FK of all links is ``(n_links, 4, 4)`` in the order of
:attr:`Robot.link_names` (topological: every parent before its children). A configuration
``q`` is a float64 array of :attr:`Robot.dof` entries in the order of :attr:`Robot.q_names`
(movable joints that are not mimics; a mimic joint follows ``multiplier * q[j] + offset``);
batches are ``(m, dof)``, one configuration per row. A link is given by name or by index.
Jacobians are ``(6, dof)``: the linear velocity rows first, then the angular ones, both in
the base frame (Pinocchio's ``LOCAL_WORLD_ALIGNED`` convention).

The shipped robots (``assets/robots``): :meth:`Robot.ur5` (a UR5 with a parallel-jaw gripper,
7 dof: six arm joints and the jaw) and :meth:`Robot.wam7` (a 7-DOF Barrett WAM with a
two-finger hand, 8 dof); both name their gripping frame ``grasp_link``.

A :class:`Scene` is a task's scene: the table of a :class:`Task` spec and its objects (their
shapes, physics and mates from the spec) at given poses or resting on the table, or at the
random placements of a seed; :func:`in_collision`, :func:`colliding_pairs` and
:func:`distance` check a configuration against it, :func:`execute` runs a trajectory in its
physics world.

Tasks are data (:class:`Task`, a TOML or JSON spec; the shipped ``assembly`` and
``workshop``): demonstrations are :class:`Recording` of a task (from numpy arrays, from an
MCAP log as ROS 2 records it, or the scripted :func:`demonstrations` of a shipped task);
:func:`learn` learns a skill model per skill of the chain through the spec; :func:`plan`
plans the chain in the spec's kinematic world; :func:`run` plans and executes one trial in
the rapier physics, skill after skill, and returns a typed :class:`TrialResult`;
:func:`trials` runs many and :func:`summarize` totals them. The planner's settings are one
:class:`PlannerConfig`::

    task = Task.builtin("workshop")
    recordings = demonstrations(task)            # or Recording.from_mcap(task, path), ...
    skills = learn(task, recordings)
    trial = run(task, skills, recordings, seed=1000, config=PlannerConfig(beta=0.0))

Errors: bad arguments (a wrong ``q`` length, a NaN, an unknown link name, a malformed URDF,
IK that does not converge, a recording of another task) raise ``ValueError`` naming the
problem; a missing file raises ``FileNotFoundError``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import warnings
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._checks import as_bool_array, as_float_array, check_int, check_seed
from ._checks import check_flag as _flag
from ._progress import progress_bar

__all__ = [
    "BUILTIN_DEMONSTRATIONS",
    "FIGURE_PLANNER",
    "SEARCH_STARTS",
    "TASKS",
    "PlannerConfig",
    "Recording",
    "Robot",
    "Scene",
    "SkillResult",
    "Task",
    "TrialResult",
    "colliding_pairs",
    "demonstrations",
    "distance",
    "execute",
    "in_collision",
    "learn",
    "plan",
    "plot_trial",
    "robots_dir",
    "run",
    "summarize",
    "trials",
]

PathLike = Union[str, "os.PathLike[str]"]
Link = Union[str, int]

_IK_KEYS = (
    "max_iterations",
    "restarts",
    "position_tolerance",
    "angle_tolerance",
    "damping",
    "max_step",
    "null_space_gain",
    "point",
    "seed",
)


def _ik_settings(config: Dict[str, Any]) -> Dict[str, Any]:
    """The keyword arguments of the native IK from :meth:`Robot.ik`'s ``config``, checked."""
    unknown = sorted(set(config) - set(_IK_KEYS))
    if unknown:
        raise ValueError(
            f"unknown IK setting(s) {', '.join(unknown)}; known: {', '.join(_IK_KEYS)}"
        )
    kw: Dict[str, Any] = {}
    for key in ("max_iterations", "restarts"):
        if key in config:
            kw[key] = check_int(config[key], key, 1 if key == "max_iterations" else 0)
    for key in ("position_tolerance", "angle_tolerance", "damping", "max_step",
                "null_space_gain"):
        if key in config:
            kw[key] = float(config[key])
    if "point" in config:
        kw["point"] = _point(config["point"])
    if "seed" in config:
        kw["seed"] = check_seed(config["seed"])
    return kw


def _nonfinite_key(value: Any, key: str = "") -> Optional[str]:
    """The key path of the first NaN or infinite number in plain data, if any."""
    if isinstance(value, float) and not math.isfinite(value):
        return key or "(the document)"
    if isinstance(value, Mapping):
        for k, v in value.items():
            found = _nonfinite_key(v, f"{key}.{k}" if key else str(k))
            if found:
                return found
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            found = _nonfinite_key(v, f"{key}[{i}]")
            if found:
                return found
    elif isinstance(value, np.ndarray):
        return _nonfinite_key(value.tolist(), key)
    return None


def _plain(value: Any) -> Any:
    """Numpy scalars and arrays as Python numbers and lists (for JSON)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not task-spec data")


class Task:
    """A manipulation task as data: robot, objects, predicates, skills and their chain.

    A task is one document (TOML or JSON, schema 1; the shipped ones are in
    ``assets/tasks``) that is also plain Python data: :meth:`load` reads a file,
    :meth:`from_dict` a dict of the same shape, :meth:`to_dict` gives that dict back
    unchanged. Reading checks everything: unknown keys, objects, predicates, skills or
    features a part names but nobody declares, symmetries that are not groups of rotations,
    a home configuration of the wrong length, a chain whose first skill cannot start. Every
    error is a ``ValueError`` that names the file (``<dict>`` for a dict) and the key path,
    e.g. ``<dict>: skills[2].object: unknown object 'nod' (declared: link, node)``; a
    missing file is a ``FileNotFoundError``.

    >>> task = Task.builtin("workshop")
    >>> task.chain
    ['APPROACH', 'GRASP', 'LIFT']
    >>> d = task.to_dict(); d["objects"][0]["mass"] = 1.2
    >>> Task.from_dict(d).to_dict()["objects"][0]["mass"]
    1.2
    """

    def __init__(self, native: "_native.NativeTaskSpec"):
        self._native = native

    @classmethod
    def load(cls, path: PathLike) -> "Task":
        """Reads a ``.toml`` or ``.json`` task file (relative paths in it are resolved
        against its folder)."""
        return cls(_native.NativeTaskSpec.load(os.fspath(path)))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], origin: str = "<dict>") -> "Task":
        """A task from plain data (the shape of the TOML document); ``origin`` names it in
        errors. Relative paths in it are resolved against ``origin``'s folder (the current
        folder for the default ``"<dict>"``)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{origin}: a task is a dict, not {type(data).__name__}")
        bad = _nonfinite_key(data)
        if bad:
            raise ValueError(f"{origin}: {bad}: NaN and infinite numbers are not task data")
        try:
            text = json.dumps(data, default=_plain, allow_nan=False)
        except TypeError as e:
            raise ValueError(f"{origin}: {e}") from None
        return cls(_native.NativeTaskSpec.from_json(text, origin))

    @classmethod
    def builtin(cls, name: str) -> "Task":
        """A shipped task: ``assembly`` or ``workshop``."""
        return cls(_native.NativeTaskSpec.builtin(name))

    @staticmethod
    def builtin_names() -> List[str]:
        """The names of the shipped tasks."""
        return list(_native.NativeTaskSpec.builtin_names())

    def to_dict(self) -> Dict[str, Any]:
        """The document as plain data (what :meth:`from_dict` reads back)."""
        return json.loads(self._native.to_json())

    @property
    def native(self) -> "_native.NativeTaskSpec":
        """The native spec."""
        return self._native

    @property
    def name(self) -> str:
        """The task's name."""
        return self._native.name

    @property
    def path(self) -> str:
        """The file it was read from (``<dict>``, ``<builtin:NAME>`` otherwise)."""
        return self._native.path

    @property
    def chain(self) -> List[str]:
        """The skills, in the order they run."""
        return list(self._native.chain)

    @property
    def objects(self) -> List[str]:
        """Object names, in scene order."""
        return list(self._native.object_names)

    @property
    def skills(self) -> List[str]:
        """Skill names, as declared."""
        return list(self._native.skill_names)

    @property
    def predicates(self) -> List[str]:
        """Predicate names."""
        return list(self._native.predicate_names)

    def feature_names(self, skill: str) -> List[str]:
        """The feature columns of ``skill``'s model."""
        return list(self._native.feature_names(skill))

    def __repr__(self) -> str:
        return f"Task({self.name!r}, objects={self.objects}, chain={self.chain})"


def robots_dir() -> str:
    """The folder of the shipped robot descriptions (``assets/robots``)."""
    return os.fspath(_native.robots_dir())


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


# The natives check the sizes and the values, naming the same argument and the entry.
def _vector(q: Any, what: str) -> np.ndarray:
    return as_float_array(q, what, 1, finite=False)


_F64 = np.dtype(np.float64)


def _fast_vector(q: Any, what: str) -> np.ndarray:
    """As :func:`_vector`; a float64 C-contiguous array goes to Rust as it is (it checks the
    same things, at a fraction of the cost: FK of one configuration takes a microsecond)."""
    if type(q) is np.ndarray and q.dtype is _F64 and q.flags.c_contiguous:
        return q
    return _vector(q, what)


def _matrix(x: Any, what: str) -> np.ndarray:
    return as_float_array(x, what, 2, finite=False)


def _point(p: Any, what: str = "point") -> Tuple[float, float, float]:
    a = as_float_array(p, what, 1)
    if a.shape != (3,):
        raise ValueError(f"{what} must have 3 coordinates, got {a.size}")
    return (float(a[0]), float(a[1]), float(a[2]))


def _link(link: Any) -> Link:
    if isinstance(link, str):
        return link
    if isinstance(link, (int, np.integer)) and not isinstance(link, bool):
        if link < 0:
            raise ValueError(f"link index must be >= 0, got {link}")
        return int(link)
    raise ValueError(f"link must be a link name (str) or index (int), got {link!r}")


class Robot:
    """A robot model loaded from URDF (immutable; safe to share between threads).

    Load one with :meth:`from_urdf`, :meth:`from_urdf_string`, :meth:`ur5` or :meth:`wam7`.
    Supported: revolute, continuous, prismatic and fixed joints, ``<mimic>`` joints; collision
    geometry of boxes, cylinders, capsules, spheres and STL, OBJ and COLLADA meshes (visual
    elements are ignored). ``package://pkg/...`` paths resolve to ``<package_root>/pkg/...``
    without ROS.

    What third-party files bend and other URDF readers accept (a revolute or prismatic joint
    without ``<limit>``, read as unbounded; a ``<mimic>`` of a joint the file does not have,
    ignored; ``package:///`` with three slashes; a ``<texture/>`` without a file name) is read,
    listed in :attr:`warnings` and reported with :func:`warnings.warn` when loading.
    """

    __slots__ = ("_native", "_lower", "_upper", "_velocity")

    def __init__(self, native: "_native.NativeRobot"):
        if not isinstance(native, _native.NativeRobot):
            raise TypeError(
                "Robot is made by Robot.from_urdf, Robot.from_urdf_string, Robot.ur5 or "
                f"Robot.wam7, not from {type(native).__name__}"
            )
        self._native = native
        self._lower = _readonly(native.lower)
        self._upper = _readonly(native.upper)
        self._velocity = _readonly(native.velocity_limits)

    @classmethod
    def from_urdf(cls, path: PathLike, package_root: Optional[PathLike] = None) -> "Robot":
        """Reads a URDF file (plain URDF, no xacro)."""
        root = None if package_root is None else os.fspath(package_root)
        return cls._warned(_native.NativeRobot.from_urdf_file(os.fspath(path), root))

    @classmethod
    def from_urdf_string(
        cls,
        xml: str,
        base_dir: Optional[PathLike] = None,
        package_root: Optional[PathLike] = None,
    ) -> "Robot":
        """Parses a URDF document; relative mesh paths resolve against ``base_dir``
        (default the working directory). Errors name the document ``<string>``."""
        if not isinstance(xml, str):
            raise ValueError(f"xml must be a str, got {type(xml).__name__}")
        base = "." if base_dir is None else os.fspath(base_dir)
        root = None if package_root is None else os.fspath(package_root)
        return cls._warned(_native.NativeRobot.from_urdf_str(xml, base, root))

    @classmethod
    def _warned(cls, native: "_native.NativeRobot") -> "Robot":
        """The robot, each of its load warnings issued as a ``UserWarning`` (at the caller of
        ``from_urdf``/``from_urdf_string``)."""
        for w in native.warnings:
            warnings.warn(f"{os.fspath(native.source)}: {w}", UserWarning, stacklevel=3)
        return cls(native)

    @classmethod
    def ur5(cls) -> "Robot":
        """The shipped UR5 with a parallel-jaw gripper (``assets/robots/ur5.urdf``, built into
        the extension)."""
        return cls(_native.NativeRobot.shipped("ur5"))

    @classmethod
    def wam7(cls) -> "Robot":
        """The shipped 7-DOF Barrett WAM with a two-finger hand (``assets/robots/wam7.urdf``,
        built into the extension)."""
        return cls(_native.NativeRobot.shipped("wam7"))

    @property
    def native(self) -> "_native.NativeRobot":
        """The native robot."""
        return self._native

    @property
    def name(self) -> str:
        """The URDF ``<robot name>``."""
        return self._native.name

    @property
    def source(self) -> str:
        """The file it was read from (``<string>`` for a string)."""
        return os.fspath(self._native.source)

    @property
    def warnings(self) -> List[str]:
        """What loading tolerated rather than read exactly, one sentence each naming the
        joint, link or mesh (empty for a file read as written)."""
        return list(self._native.warnings)

    @property
    def dof(self) -> int:
        """Degrees of freedom: the length of ``q``."""
        return self._native.dof

    @property
    def n_links(self) -> int:
        """Number of links (the first axis of :meth:`fk`)."""
        return self._native.num_links

    @property
    def link_names(self) -> List[str]:
        """Link names in topological order."""
        return self._native.link_names

    @property
    def parents(self) -> List[Optional[int]]:
        """Parent link index of each link (``None`` for the root)."""
        return self._native.parents

    @property
    def q_names(self) -> List[str]:
        """Names of the joints driven by the entries of ``q``, in order."""
        return self._native.q_names

    joint_names = q_names

    @property
    def link_joint_names(self) -> List[Optional[str]]:
        """Name of the joint above each link (``None`` for the root)."""
        return self._native.link_joint_names

    @property
    def mimics(self) -> Dict[str, Tuple[str, float, float]]:
        """Mimic joints: ``{joint: (followed joint, multiplier, offset)}``."""
        names, joints = self.q_names, self.link_joint_names
        out = {}
        for (k, m, c), j in zip(self._native.link_q, joints):
            if k is not None and j is not None and j != names[k]:
                out[j] = (names[k], m, c)
        return out

    @property
    def lower(self) -> np.ndarray:
        """Lower position limits ``(dof,)`` (``-inf`` for continuous joints)."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """Upper position limits ``(dof,)`` (``inf`` for continuous joints)."""
        return self._upper

    @property
    def velocity_limits(self) -> np.ndarray:
        """Velocity limits ``(dof,)``."""
        return self._velocity

    def link_index(self, name: str) -> int:
        """Index of a link by name (``ValueError`` for an unknown name)."""
        return self._native.link_index(name)

    def fk(self, q: Any, link: Optional[Link] = None, *, out: Optional[np.ndarray] = None) -> np.ndarray:
        """Forward kinematics: poses of all links ``(n_links, 4, 4)``, or of ``link``
        ``(4, 4)``. With ``out`` (a C-contiguous float64 ``(n_links, 4, 4)`` array) the poses
        of all links are written into it and it is returned: nothing is allocated."""
        if link is None and type(q) is np.ndarray:
            # The hot call, straight to Rust, which checks q and out as the path below does;
            # anything it refuses goes that path, which converts q or names the error.
            try:
                if out is None:
                    return self._native.fk(q)
                self._native.fk_into(q, out)
                return out
            except ValueError:
                pass
        q = _fast_vector(q, "q")
        if out is not None:
            if link is not None:
                raise ValueError("out= fills the poses of all links; give no link")
            # The native call checks out's type, dtype, shape, layout and writeability.
            self._native.fk_into(q, out)
            return out
        if link is None:
            return self._native.fk(q)
        return self._native.fk_link(q, link if isinstance(link, str) else _link(link))

    def jacobian(self, q: Any, link: Link, point: Optional[Sequence[float]] = None) -> np.ndarray:
        """Geometric Jacobian ``(6, dof)`` of ``link``'s frame origin (or of ``point``, given
        in the link frame): rows 0-2 the linear velocity, rows 3-5 the angular velocity, both
        in the base frame, per unit of each ``q`` entry."""
        if point is None and type(q) is np.ndarray and type(link) is str:
            try:  # the hot call straight to Rust, as in fk
                return self._native.jacobian(q, link, None)
            except ValueError:
                pass
        q = _fast_vector(q, "q")
        p = None if point is None else _point(point)
        return self._native.jacobian(q, link if isinstance(link, str) else _link(link), p)

    def ik(self, link: Link, target: Any, q0: Any = None, **config: Any) -> Dict[str, Any]:
        """Inverse kinematics: joint values that bring ``link`` (or ``config['point']`` of
        it) to ``target`` ``(4, 4)``, by damped least squares from ``q0`` (default
        mid-range), then from seeded random restarts.

        ``config``: ``max_iterations`` (100 per attempt), ``restarts`` (20),
        ``position_tolerance`` (1e-6 m), ``angle_tolerance`` (1e-6 rad), ``damping`` (1e-2),
        ``max_step`` (0.5 per joint and step), ``null_space_gain`` (0.1; pull toward
        mid-range for redundant chains), ``point`` (3 coordinates in the link frame),
        ``seed`` (0).

        Returns ``{"q", "position_error", "angle_error", "iterations", "restarts"}``;
        raises ``ValueError`` when no attempt converges (the message gives the best errors).
        """
        t = _matrix(target, "target")
        q = None if q0 is None else _vector(q0, "q0")
        return self._native.ik(_link(link), t, q, **_ik_settings(config))

    def ik_path(self, link: Link, targets: Any, q0: Any = None, **config: Any) -> Dict[str, Any]:
        """Inverse kinematics along a path: each of ``targets`` ``(n, 4, 4)`` solved from the
        previous one's solution (the first from ``q0``, default mid-range), as a planner
        asks for the waypoints of a motion. Every step's answer is bit for bit what
        :meth:`ik` gives from the same start; a step that starts where the last one ended
        reuses that one's Jacobian, so a path of small steps costs about half as much as
        calling :meth:`ik` for each.

        ``config``: as :meth:`ik` (a path of small steps wants ``restarts=0`` and the
        tolerance it needs).

        Returns ``{"q": (n, dof), "position_error": (n,), "angle_error": (n,),
        "iterations": (n,), "restarts": (n,)}``; raises ``ValueError`` naming the first
        target no attempt converges for.
        """
        t = _float_array(targets, "targets", 3, "(n, 4, 4)")
        q = None if q0 is None else _vector(q0, "q0")
        return self._native.ik_path(_link(link), t, q, **_ik_settings(config))

    def fk_batch(self, qs: Any, link: Link) -> np.ndarray:
        """Poses of ``link`` for each row of ``qs`` ``(m, dof)``: ``(m, 4, 4)``, computed in
        parallel in Rust with the GIL released (the result does not depend on the thread
        count)."""
        return self._native.fk_batch(_matrix(qs, "qs"), _link(link))

    def self_collision_pairs(self) -> List[Tuple[str, str]]:
        """The link pairs tested for self-collision (adjacent, rigidly joined, mimic-driven
        and always-colliding pairs are left out)."""
        names = self.link_names
        return [(names[a], names[b]) for a, b in self._native.self_collision_pairs()]

    def __repr__(self) -> str:
        return f"Robot(name={self.name!r}, dof={self.dof}, links={self.n_links})"


class Scene:
    """A task's scene: the table of a :class:`Task` (its ``[scene]``; the shipped tasks':
    1.2 x 1.0 x 0.04, top at ``z = 0`` of the robot's base frame, centred at ``x = 0.35``)
    and the task's objects, with their shapes, physics and mates from the spec, at given
    poses.

    Make one with :meth:`from_task` (poses or ``(x, y, yaw)`` placements on the table),
    :meth:`random` (the spec's placement ranges: the scene of a trial's seed) or
    :meth:`empty` (the table alone). For collision checking its obstacles are the table and
    the objects (:attr:`obstacle_names`); :func:`execute` runs a trajectory in its physics.
    """

    __slots__ = ("_native",)

    def __init__(self, native: "_native.NativeScene"):
        if not isinstance(native, _native.NativeScene):
            raise TypeError(
                "Scene is made by Scene.from_task, Scene.random or Scene.empty, "
                f"not from {type(native).__name__}"
            )
        self._native = native

    @classmethod
    def from_task(cls, task: Union["Task", str], poses: Any) -> "Scene":
        """The scene of ``task`` (a :class:`Task` or a shipped task's name) with its objects
        at ``poses``, in the order of :attr:`Task.objects`: ``(n_objects, 4, 4)`` poses (e.g.
        a trial's :attr:`TrialResult.scene`), ``(n_objects, 3)`` placements ``(x, y, yaw)``
        (the object resting upright on the table at ``(x, y)``, turned by ``yaw`` about the
        vertical), or a dict name -> either (one entry per object). Each object's kind in
        :attr:`objects` is its spec class.

        :func:`execute` in such a scene takes the grasping links, the objects' locks and
        damping and the failure thresholds from the spec and needs the task's robot."""
        task = _spec(task)
        return cls(_native.NativeScene.from_task(task.native, _placements(task, poses)))

    @classmethod
    def random(cls, task: Union["Task", str], seed: int = 0) -> "Scene":
        """The random scene of ``task`` (a :class:`Task` or a shipped task's name) for
        ``seed``: each object at a uniform ``(x, y, yaw)`` within its spec's ``placement``
        ranges, resting on the table, footprints kept apart by the scene's ``clearance``
        (``ValueError`` for an object without ``placement`` or when 1000 draws all overlap).
        It is the scene :func:`run` draws for the same seed."""
        task = _spec(task)
        return cls(_native.NativeScene.random(task.native, _seed(seed, "seed")))

    @classmethod
    def empty(cls) -> "Scene":
        """The table alone: a spec's default table (1.2 x 1.0 x 0.04, top at ``z = 0``,
        centred at ``x = 0.35``), no objects, no task; for collision checks (:func:`execute`
        refuses it: it has no task to take a hand from)."""
        return cls(_native.NativeScene.empty())

    @property
    def native(self) -> "_native.NativeScene":
        """The native scene."""
        return self._native

    @property
    def task(self) -> Optional[str]:
        """The name of the task whose scene this is (``None`` for :meth:`empty`)."""
        return self._native.task

    @property
    def objects(self) -> List[Tuple[str, str, np.ndarray]]:
        """``[(name, kind (the spec class), pose (4, 4)), ...]``."""
        return [(n, k, _readonly(p)) for n, k, p in self._native.objects]

    @property
    def object_names(self) -> List[str]:
        """The objects' names, in order."""
        return [n for n, _, _ in self._native.objects]

    @property
    def obstacle_names(self) -> List[str]:
        """The collision obstacles: ``table``, then the objects."""
        return self._native.obstacle_names

    @property
    def table(self) -> Tuple[np.ndarray, Tuple[float, float, float]]:
        """The table: the pose ``(4, 4)`` of its box's centre and its size ``(x, y,
        thickness)``."""
        pose, size = self._native.table
        return _readonly(pose), tuple(float(v) for v in size)  # type: ignore[return-value]

    def pose(self, name: str) -> np.ndarray:
        """The pose ``(4, 4)`` of the named object."""
        for n, _, p in self._native.objects:
            if n == name:
                return _readonly(p)
        raise ValueError(f"the scene has no object '{name}' (it has {', '.join(self.object_names)})")

    def __repr__(self) -> str:
        task = "" if self.task is None else f"{self.task!r}, "
        return f"Scene({task}objects={self.object_names})"


def _placement(name: str, value: Any, what: str) -> Any:
    """One object's entry of :meth:`Scene.from_task`: a (4, 4) float64 pose or an ``(x, y,
    yaw)`` tuple; the native checks the values (finite, a rigid transform)."""
    a = as_float_array(value, what, None, finite=False)
    if a.shape == (4, 4):
        return a
    if a.shape == (3,):
        return tuple(float(v) for v in a)
    raise ValueError(
        f"{what}: the pose of {name!r} must be a (4, 4) pose or (x, y, yaw), got shape {a.shape}"
    )


def _placements(task: Task, poses: Any) -> List[Any]:
    """``poses`` of :meth:`Scene.from_task` as one entry per object of ``task``."""
    names = task.objects
    n = len(names)

    def bad(got: str) -> ValueError:
        return ValueError(
            f"poses must be ({n}, 4, 4) poses or ({n}, 3) (x, y, yaw) placements "
            f"(the task's objects: {', '.join(names)}), got {got}"
        )

    if poses is None:
        raise bad("None")
    if isinstance(poses, Scene):
        poses = {o: p for o, _, p in poses.objects}
    if isinstance(poses, Mapping):
        missing = [o for o in names if o not in poses]
        extra = [k for k in poses if k not in names]
        if missing or extra:
            raise ValueError(
                f"poses must give a pose for each object of {task.name!r} ({', '.join(names)}); "
                + (f"missing {missing}" if missing else f"unknown {extra}")
            )
        return [_placement(o, poses[o], f"poses[{o!r}]") for o in names]
    if isinstance(poses, np.ndarray):
        a = as_float_array(poses, "poses", (2, 3), finite=False)
        if a.shape not in ((n, 4, 4), (n, 3)):
            raise bad(f"shape {a.shape}")
        return [_placement(o, v, f"poses[{i}]") for i, (o, v) in enumerate(zip(names, a))]
    try:
        entries = list(poses)
    except TypeError:
        raise bad(type(poses).__name__) from None
    if len(entries) != n:
        raise bad(f"{len(entries)} entries")
    return [_placement(o, v, f"poses[{i}]") for i, (o, v) in enumerate(zip(names, entries))]


def _scene(scene: Optional[Scene]) -> Optional["_native.NativeScene"]:
    if scene is None:
        return None
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a Scene or None, got {type(scene).__name__}")
    return scene.native


def _robot(robot: Robot) -> "_native.NativeRobot":
    if not isinstance(robot, Robot):
        raise ValueError(f"robot must be a Robot, got {type(robot).__name__}")
    return robot.native


def in_collision(robot: Robot, q: Any, scene: Optional[Scene] = None) -> bool:
    """Whether the robot at ``q`` touches the scene or itself (touching counts).
    ``scene=None`` checks self-collision only. Links that never move (the base) are not
    tested against the scene."""
    return _native.in_collision(_robot(robot), _vector(q, "q"), _scene(scene))


def colliding_pairs(
    robot: Robot, q: Any, scene: Optional[Scene] = None
) -> List[Tuple[str, str, str]]:
    """Every colliding pair at ``q``: ``(link, other, kind)`` with ``kind`` ``"obstacle"``
    (``other`` an obstacle name) or ``"link"`` (self-collision)."""
    return _native.colliding_pairs(_robot(robot), _vector(q, "q"), _scene(scene))


def distance(
    robot: Robot, q: Any, scene: Optional[Scene] = None, which: str = "all"
) -> Tuple[float, Dict[str, Any]]:
    """The smallest signed distance (m) at ``q`` between a moving link and an obstacle, or
    between two links tested for self-collision; negative is the penetration depth.

    ``which``: ``"all"``, ``"scene"`` (obstacles only) or ``"self"``. Returns ``(d, pair)``
    with ``pair = {"link", "other", "other_kind" ("obstacle" | "link"), "points" (2, 3)}``,
    the closest (or deepest) points on the link and on the other body, base frame. With
    nothing to test, ``d`` is ``inf`` and the points NaN.
    """
    return _native.distance(_robot(robot), _vector(q, "q"), _scene(scene), str(which))


def _gripper(gripper: Any, steps: int) -> List[bool]:
    if isinstance(gripper, np.ndarray):
        return as_bool_array(gripper, "gripper").tolist()
    if isinstance(gripper, str):
        gripper = [gripper] * steps
    out = []
    for i, g in enumerate(gripper):
        if isinstance(g, str):
            if g not in ("open", "close"):
                raise ValueError(f"gripper step {i}: 'open' or 'close', got {g!r}")
            out.append(g == "close")
        elif isinstance(g, (bool, np.bool_, int, np.integer)) and g in (0, 1):
            out.append(bool(g))
        else:
            raise ValueError(
                f"gripper step {i}: True/1/'close' or False/0/'open', got {g!r}"
            )
    return out


#: The physics settings a task's spec gives, refused as :func:`execute` keywords.
_SPEC_SETTINGS = {
    "lock_distance": "objects[].mates[].distance",
    "lock_angle": "objects[].mates[].angle",
    "rolling_damping": "objects[].angular_damping",
}


def execute(
    robot: Robot,
    scene: Scene,
    trajectory: Any,
    gripper: Any,
    dt: float,
    **config: Any,
) -> Dict[str, Any]:
    """Runs a joint trajectory ``(steps, dof)`` in the rapier world of a task's ``scene``
    (:meth:`Scene.from_task` or :meth:`Scene.random`): the table and the spec's fixed
    objects fixed, the other objects dynamic, the robot's links kinematic, following FK of
    each row (interpolated over ``substeps`` physics steps of ``dt / substeps``).

    ``gripper`` has one command per step: ``True``/``1``/``"close"`` or
    ``False``/``0``/``"open"`` (or one string for all steps; a numpy array of commands is a
    bool array ``(steps,)``). The spec's gripper joints are driven by these commands at the
    joints' velocity limit, not by the trajectory; an object between the closing fingers
    (the spec's ``robot.gripper.fingers``) is grasped and follows the end frame; mates of the
    spec's objects lock when within their lock distance and angle.

    The objects' shapes, masses, friction, damping, which are fixed and their mates, the
    grasping links and the grasp tolerance come from the task's spec, as do the failure
    thresholds (``task.failure``); ``robot`` must be the task's robot (the spec's URDF).
    ``Scene.empty()`` has no task and is refused.

    ``config`` overrides: ``substeps`` (4), ``grasp_tolerance`` (m; the spec's
    ``robot.gripper.grasp_tolerance``), ``displacement_threshold`` (m) and ``tip_threshold``
    (rad; the spec's ``task.failure.displacement`` and ``.tilt``, by default 0.02 m and 30
    degrees), ``contact_tolerance`` (1e-3 m), ``release_grace_steps`` (25).
    ``lock_distance``, ``lock_angle`` and ``rolling_damping`` are the spec's
    (``objects[].mates[].distance`` and ``.angle``, ``objects[].angular_damping``) and
    refused here.

    Returns a dict: ``steps``; ``contacts`` (``[{"link", "other", "first_step",
    "steps"}]``, robot-to-scene contacts, not counting fingers on the object they grasp nor
    the base on the table); ``collisions`` (their number); ``contact_links``;
    ``displaced`` and ``tipped`` (objects moved or tipped without a grasp);
    ``knocked_over``; ``ever_grasped``; ``grasped`` (at the end, or ``None``); ``mated``
    (``[(male object, female object)]``); ``object_names``; ``final_poses`` ``(n_objects, 4,
    4)``; ``max_height`` ``(n_objects,)``.
    """
    known = (
        "substeps",
        "grasp_tolerance",
        "displacement_threshold",
        "tip_threshold",
        "contact_tolerance",
        "release_grace_steps",
    )
    spec_given = [k for k in _SPEC_SETTINGS if k in config]
    if spec_given:
        k = spec_given[0]
        raise ValueError(
            f"{k} comes from the task's spec ({_SPEC_SETTINGS[k]}), not from execute"
        )
    unknown = sorted(set(config) - set(known))
    if unknown:
        raise ValueError(
            f"unknown execute setting(s) {', '.join(unknown)}; known: {', '.join(known)}"
        )
    kw: Dict[str, Any] = {}
    for key, value in config.items():
        if key in ("substeps", "release_grace_steps"):
            kw[key] = check_int(value, key, 1 if key == "substeps" else 0)
        else:
            kw[key] = float(value)
    traj = _matrix(trajectory, "trajectory")
    if not isinstance(scene, Scene):
        raise ValueError(f"scene must be a Scene, got {type(scene).__name__}")
    close = _gripper(gripper, traj.shape[0])
    return _native.execute(_robot(robot), scene.native, traj, close, float(dt), **kw)


# ---------------------------------------------------------------------------------------
# Tasks from their spec: demonstrations, learning, planning and trials in the physics.

#: The shipped tasks the scripted demonstrator knows (:func:`demonstrations`):
#: ``"assembly"`` (link onto node, on the WAM) and ``"workshop"`` (sander over the vise, on
#: the UR5).
TASKS: Tuple[str, ...] = ("assembly", "workshop")

#: The scripted demonstrations the command line learns a shipped task from when given none
#: (``skillplan arm run TASK`` without ``--demos``): this many, from this seed (the defaults
#: of :func:`demonstrations`).
BUILTIN_DEMONSTRATIONS: Tuple[int, int] = (4, 11)

#: Where each skill's search starts (:attr:`PlannerConfig.search_start`): ``learned`` from
#: the demonstrations (where each skill's demonstrated segments ended, in its object's
#: frame, mapped into the scene with their spread), ``broad`` (every waypoint at the skill's
#: start pose, spread 0.15 m and 0.5 rad: knowing nothing of where a skill ends; an
#: ablation).
SEARCH_STARTS: Tuple[str, ...] = ("learned", "broad")

_U64_MAX = 2**64 - 1


def _count(value: Any, what: str, minimum: int) -> int:
    """``value`` as an int in [minimum, 2**64), the error naming ``what``."""
    v = check_int(value, what, minimum)
    if v > _U64_MAX:
        raise ValueError(f"{what} must be below 2**64, got {v}")
    return v


def _seed(value: Any, what: str) -> int:
    """``value`` as a seed in [0, 2**64), the error naming ``what``."""
    return _count(value, what, 0)


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """The arm planner's settings: the one way to give them to :func:`plan`, :func:`run`
    and :func:`trials` (``config=``). Values are checked when the config is made
    (``ValueError`` naming the field); a numeric field left ``None`` keeps the planner's
    default (60 samples, 8 iterations, alpha 0.7, beta 1).

    >>> PlannerConfig(beta=0.0, search_start="broad").as_dict()
    {'beta': 0.0, 'plan_seed': 0, 'search_start': 'broad', 'effects': True}
    """

    #: Accepted samples per iteration (>= 2).
    n_samples: Optional[int] = None
    #: Iterations per skill (>= 1).
    n_iter: Optional[int] = None
    #: Step size of the surrogate's update, in (0, 1].
    alpha: Optional[float] = None
    #: Weight of the goal term, >= 0 (0 plans each skill without the next one's model).
    beta: Optional[float] = None
    #: Seed of the planner's random streams.
    plan_seed: int = 0
    #: Where each skill's search starts: one of :data:`SEARCH_STARTS`.
    search_start: str = "learned"
    #: Reject samples whose rollout misses a skill's declared effects (``False``: an
    #: ablation, the likelihood alone chooses).
    effects: bool = True

    def __post_init__(self) -> None:
        if self.n_samples is not None:
            _count(self.n_samples, "n_samples", 2)
        if self.n_iter is not None:
            _count(self.n_iter, "n_iter", 1)
        for k in ("alpha", "beta"):
            v = getattr(self, k)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"{k} must be a number, got {v!r}")
            v = float(v)
            if k == "alpha" and not (0.0 < v <= 1.0):
                raise ValueError(f"alpha must be in (0, 1], got {v}")
            if k == "beta" and not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"beta must be finite and >= 0, got {v}")
            object.__setattr__(self, k, v)
        _seed(self.plan_seed, "plan_seed")
        if self.search_start not in SEARCH_STARTS:
            raise ValueError(
                f"search_start must be one of {list(SEARCH_STARTS)}, got {self.search_start!r}"
            )
        _flag(self.effects, "effects")

    def as_dict(self) -> Dict[str, Any]:
        """The settings, leaving out the numeric fields left at the planner's default."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    def _native(self) -> Dict[str, Any]:
        """The keywords of the natives ``run_trial`` and ``plan_task``."""
        return {
            "n_samples": None if self.n_samples is None else int(self.n_samples),
            "n_iter": None if self.n_iter is None else int(self.n_iter),
            "alpha": self.alpha,
            "beta": self.beta,
            "plan_seed": int(self.plan_seed),
            "effects": bool(self.effects),
            "start": self.search_start,
        }


#: The planner of the paper's cost figure: 30 iterations with alpha 0.75.
FIGURE_PLANNER = PlannerConfig(n_iter=30, alpha=0.75)


def _config(config: Optional[PlannerConfig]) -> PlannerConfig:
    if config is None:
        return PlannerConfig()
    if not isinstance(config, PlannerConfig):
        raise ValueError(f"config must be a PlannerConfig or None, got {type(config).__name__}")
    return config


def _library(skills: Any):
    from ._skill import SkillLibrary

    if not isinstance(skills, SkillLibrary):
        raise ValueError(
            f"skills must be a SkillLibrary (from arm.learn), got {type(skills).__name__}"
        )
    return skills._native


# ---------------------------------------------------------------------------------------
# Demonstrations as data: a user's recordings of a task spec.


def _spec(task: Any) -> Task:
    if isinstance(task, Task):
        return task
    if isinstance(task, str):
        return Task.builtin(task)
    raise ValueError(f"task must be a Task or a built-in task's name, got {type(task).__name__}")


def _float_array(x: Any, what: str, ndim: int, shape: str) -> np.ndarray:
    a = as_float_array(x, what, None, finite=False)
    if a.ndim != ndim:
        raise ValueError(f"{what} must have shape {shape}, got shape {a.shape}")
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        raise ValueError(f"{what}[{', '.join(str(int(i)) for i in bad[0])}] is not finite ({a[tuple(bad[0])]})")
    return a


class Recording:
    """A demonstration of a :class:`Task` as data: per step the time, the joint values, the
    gripper command and the object poses, and what the world did (the held object and the
    mated pairs), inferred from the task's spec where the user did not record it.

    Build one with :meth:`from_arrays` (numpy arrays) or :meth:`from_mcap` (a log as ROS 2
    records it: ``/joint_states``, objects on ``/tf``, optionally ``/gripper/command``);
    write one in that layout with :meth:`to_mcap`; learn from several with :func:`learn`.

    Arrays: ``time`` ``(n,)`` s, increasing; ``q`` ``(n, dof)`` in the order of
    :attr:`Robot.q_names` (the gripper joints included); ``gripper`` ``(n,)`` bool, ``True``
    closed; ``objects`` ``(n, n_objects, 4, 4)`` homogeneous transforms in the robot's base
    frame, in the order of :attr:`Task.objects`. An object is held from the step the command
    is closed and every finger link is within the spec's ``grasp_tolerance`` of it until the
    command opens; two objects are mated from the step a male mate of one is within its
    female partner's lock tolerances. Labels (a skill name per step) given by the user take
    precedence over the spec's segmentation.
    """

    __slots__ = ("_native", "_task")

    def __init__(self, native: "_native.NativeRecording", task: Task):
        self._native = native
        self._task = task

    @classmethod
    def from_arrays(
        cls,
        task: Union[Task, str],
        time: Any,
        q: Any,
        gripper: Any,
        objects: Any,
        labels: Optional[Sequence[str]] = None,
    ) -> "Recording":
        """A recording of ``task`` from arrays (class doc). Raises ``ValueError`` naming
        the argument (and the step) on a wrong shape or dtype, a NaN, time that does not
        increase, a pose that is not a rigid transform or a label that is not a skill."""
        task = _spec(task)
        t = _float_array(time, "time", 1, "(n,)")
        n = t.shape[0]
        qa = _float_array(q, "q", 2, "(n, dof)")
        if qa.shape[0] != n:
            raise ValueError(f"q has {qa.shape[0]} rows, time has {n} steps")
        g = as_bool_array(gripper, "gripper")
        if g.shape != (n,):
            raise ValueError(f"gripper must have shape ({n},), got {g.shape}")
        obj = _float_array(objects, "objects", 4, "(n, n_objects, 4, 4)")
        want = (n, len(task.objects), 4, 4)
        if obj.shape != want:
            raise ValueError(
                f"objects must have shape {want} (objects {', '.join(task.objects)}), got {obj.shape}"
            )
        if labels is not None:
            if isinstance(labels, str):
                raise ValueError("labels must be a sequence of skill names, one per step")
            labels = [str(x) for x in labels]
        native = _native.NativeRecording.from_arrays(task.native, t, qa, g.tolist(), obj, labels)
        return cls(native, task)

    @classmethod
    def from_mcap(
        cls, task: Union[Task, str], path: PathLike, labels: Optional[Sequence[str]] = None
    ) -> "Recording":
        """A recording of ``task`` read from the MCAP log ``path``, recorded as ROS 2 does:
        one step per ``/joint_states`` message (joints by name), each object the latest
        ``/tf`` transform at or before the step whose ``child_frame_id`` is its name (in the
        robot's base frame, or a frame ``/tf_static`` links to it), the gripper command from
        ``/gripper/command`` (``std_msgs/msg/Bool``) or else from the jaw's motion. Raises
        ``ValueError`` naming the file and topic (and the joint or object) when the log
        lacks what is needed, ``FileNotFoundError`` for a missing file."""
        task = _spec(task)
        if labels is not None:
            labels = [str(x) for x in labels]
        return cls(_native.NativeRecording.from_mcap(task.native, os.fspath(path), labels), task)

    def to_mcap(self, path: PathLike, gripper_command: bool = True, robot_links: bool = True) -> None:
        """Writes the recording to ``path`` in the layout :meth:`from_mcap` reads (plus
        ``/robot_description``; the robot's links on ``/tf`` when ``robot_links``; without
        ``/gripper/command`` when not ``gripper_command``)."""
        self._native.to_mcap(os.fspath(path), bool(gripper_command), bool(robot_links))

    @property
    def task(self) -> Task:
        """The task."""
        return self._task

    @property
    def native(self) -> "_native.NativeRecording":
        """The native recording."""
        return self._native

    def __len__(self) -> int:
        return len(self._native)

    @property
    def time(self) -> np.ndarray:
        """``(n,)`` s."""
        return self._native.time

    @property
    def q(self) -> np.ndarray:
        """``(n, dof)``."""
        return self._native.q

    @property
    def gripper(self) -> np.ndarray:
        """``(n,)`` bool, ``True`` closed."""
        return self._native.gripper

    @property
    def ee(self) -> np.ndarray:
        """``(n, 4, 4)``: the spec's end frame (FK) in the base frame."""
        return self._native.ee

    @property
    def objects(self) -> np.ndarray:
        """``(n, n_objects, 4, 4)`` in the base frame."""
        return self._native.objects

    @property
    def held(self) -> List[Optional[str]]:
        """The held object's name per step (``None`` when nothing is held)."""
        names = self._task.objects
        return [names[i] if i >= 0 else None for i in self._native.held.tolist()]

    @property
    def held_pose(self) -> np.ndarray:
        """``(n, 4, 4)``: the held object's pose in the end frame (NaN when none)."""
        return self._native.held_pose

    @property
    def mated(self) -> List[List[Tuple[str, str]]]:
        """The mated ``(male, female)`` object pairs per step."""
        names = self._task.objects
        return [[(names[a], names[b]) for a, b in step] for step in self._native.mated]

    @property
    def labels(self) -> Optional[List[str]]:
        """The user's labels, if given."""
        return self._native.labels

    @property
    def segments(self) -> List[Dict[str, Any]]:
        """``[{"name", "start", "end"}]`` (steps, end exclusive): the user's labels if given,
        else the spec's segmentation; runs shorter than 3 steps are dropped."""
        return self.segments_of(3)

    def segments_of(self, min_len: int) -> List[Dict[str, Any]]:
        """:attr:`segments` dropping runs shorter than ``min_len`` steps."""
        min_len = check_int(min_len, "min_len", 1)
        return [{"name": s, "start": a, "end": b} for s, a, b in self._native.segments(min_len)]

    def __repr__(self) -> str:
        return f"Recording(task={self._task.name!r}, steps={len(self)})"


def _recordings(task: Task, recordings: Any) -> List["_native.NativeRecording"]:
    """The native recordings of ``recordings``, each a :class:`Recording` of ``task``."""
    if isinstance(recordings, Recording):
        raise ValueError("recordings must be a list of Recording, not one Recording")
    try:
        recs = list(recordings)
    except TypeError:
        raise ValueError(
            f"recordings must be a list of Recording, got {type(recordings).__name__}"
        ) from None
    if not recs:
        raise ValueError("recordings: none given")
    for i, r in enumerate(recs):
        if not isinstance(r, Recording):
            raise ValueError(f"recordings[{i}] must be a Recording, got {type(r).__name__}")
    return [r.native for r in recs]


def learn(
    task: Union[Task, str], recordings: Sequence[Recording], seed: int = 0, n_components: int = 3
):
    """A :class:`~skillplan.SkillLibrary` with one skill model per skill of ``task``'s chain
    (a GMM of ``n_components`` components over the skill's features in the spec), learned
    from the segments of ``recordings`` (:class:`Recording`, all of ``task``; e.g. from
    :func:`demonstrations`, :meth:`Recording.from_arrays` or :meth:`Recording.from_mcap`),
    EM seeded by ``seed``."""
    from ._skill import SkillLibrary

    task = _spec(task)
    native = _native.learn_recordings(
        task.native,
        _recordings(task, recordings),
        _seed(seed, "seed"),
        _count(n_components, "n_components", 1),
    )
    return SkillLibrary._wrap(native)


def plan(
    task: Union[Task, str],
    skills,
    recordings: Sequence[Recording],
    seed: int = 1000,
    *,
    scene: Any = None,
    config: Optional[PlannerConfig] = None,
) -> Dict[str, Any]:
    """``task``'s chain planned from its spec alone on the random scene of ``seed`` (the
    spec's placement ranges) or on ``scene`` (a :class:`Scene` of the task, object poses
    ``(n_objects, 4, 4)`` or a dict name -> pose, as :func:`run` takes it): each skill with
    ``skills`` (a :class:`~skillplan.SkillLibrary`
    learned from ``recordings``, e.g. by :func:`learn`), its search started as
    ``config.search_start`` says (:class:`PlannerConfig`; by default where its segments of
    ``recordings`` ended), the next skill's model as its goal. Planned in the spec's
    kinematic world only, not executed in the physics (:func:`run` does that).

    Returns ``{"task", "seed", "completed", "failure", "skills": [{"name", "goal", "costs",
    "q" (n, dof), "gripper" (n,) bool, "ee" (n, 4, 4), "held" (the object held at the end or
    None), "done" (whether the skill's ``done`` literals hold at its end)}]}``.
    """
    task = _spec(task)
    lib = _library(skills)
    recs = _recordings(task, recordings)
    kw = _config(config)._native()
    return _native.plan_task(
        task.native, lib, recs, _seed(seed, "seed"), scene=_scene_poses(task, scene), **kw
    )


def demonstrations(
    task: Union[Task, str], n: int = BUILTIN_DEMONSTRATIONS[0], seed: int = BUILTIN_DEMONSTRATIONS[1]
) -> List[Recording]:
    """``n`` scripted demonstrations of a shipped task (``"assembly"`` or ``"workshop"``,
    :data:`TASKS`) from ``seed``, as :class:`Recording` of its spec, made through the path a
    user's arrays take (:meth:`Recording.from_arrays`): what a user's own recordings would
    be (the demonstrator is a data generator; nothing downstream knows it). The same seed
    gives the same recordings. ``Recording.to_mcap`` writes them as ROS 2 logs."""
    task = _spec(task)
    if task.name not in TASKS:
        raise ValueError(
            f"task: the scripted demonstrator knows the tasks {list(TASKS)}, not "
            f"{task.name!r}; record your own demonstrations (Recording.from_arrays / from_mcap)"
        )
    recs = _native.demonstration_recordings(
        task.native, _count(n, "n", 1), _seed(seed, "seed")
    )
    return [Recording(r, task) for r in recs]


@dataclasses.dataclass(frozen=True)
class SkillResult:
    """One skill of a :class:`TrialResult`.

    Attributes
    ----------
    name, goal : str, str or None
        The skill and the skill whose model was its goal term.
    planned : bool
        A trajectory was found (and executed).
    planned_done : bool
        Its ``done`` literals (else its ``effects``) held at the planned end.
    done : bool
        They held in the physics after it.
    costs : ndarray, shape (n_iterations,)
        The planner's cost per iteration (of the executed plan).
    rejected : dict
        Rejected samples by reason.
    plan_seconds : float
        Wall-clock planning time, retries and fallbacks included.
    steps : int
        Trajectory steps.
    attempt : (int, int)
        Which plan was executed: (retry, equivalent-frame fallback); ``(0, 0)`` the first.
    failure : str or None
        Why it was not planned or not done.
    """

    name: str
    goal: Optional[str]
    planned: bool
    planned_done: bool
    done: bool
    costs: np.ndarray
    rejected: Dict[str, int]
    plan_seconds: float
    steps: int
    attempt: Tuple[int, int]
    failure: Optional[str]

    def to_dict(self) -> Dict[str, Any]:
        """Plain JSON-able data."""
        d = dataclasses.asdict(self)
        d["costs"] = [float(c) for c in self.costs]
        d["attempt"] = list(self.attempt)
        return d


@dataclasses.dataclass(frozen=True)
class TrialResult:
    """One trial of :func:`run`: each skill planned from where the physics left the previous
    one and run in rapier.

    Attributes
    ----------
    task : str
    seed : int
        The scene's seed (ignored when a scene was given).
    success : bool
        Every skill done, the task's ``success`` literals true at the end, and by the task's
        ``failure``: no robot-scene contact, nothing displaced or tipped.
    task_done : bool
        The task's ``success`` literals at the end.
    collisions : int
        Robot-scene contact pairs in the physics.
    knocked_over : bool
    failure : str or None
        Why it failed, in words.
    plan_seconds : float
        Planning time of all skills.
    dt : float
        Seconds per trajectory step.
    object_names : list of str
    scene, final_objects : ndarray, shape (n_objects, 4, 4)
        Object poses at the start and at the end (physics).
    q : ndarray, shape (n, dof)
        The executed joint trajectory (the start first).
    gripper : ndarray, shape (n,) bool
        Gripper command per step (True closed).
    ee : ndarray, shape (n, 4, 4)
        The end frame per step (planned).
    labels : list of str
        The skill of each step.
    mated : list of (str, str)
        Locked (male, female) object pairs at the end.
    held : str or None
        The object held at the end.
    objects : ndarray of shape (n, n_objects, 4, 4), or None
        Every object's pose in the physics at each step (``None`` when run with
        ``trace=False`` and no ``mcap``).
    skills : list of SkillResult
        The skills attempted, in order (the trial stops at the first not done).
    """

    task: str
    seed: int
    success: bool
    task_done: bool
    collisions: int
    knocked_over: bool
    failure: Optional[str]
    plan_seconds: float
    dt: float
    object_names: List[str]
    scene: np.ndarray
    final_objects: np.ndarray
    q: np.ndarray
    gripper: np.ndarray
    ee: np.ndarray
    labels: List[str]
    mated: List[Tuple[str, str]]
    held: Optional[str]
    objects: Optional[np.ndarray]
    skills: List[SkillResult]

    @property
    def skills_done(self) -> int:
        """Skills done in the physics."""
        return sum(s.done for s in self.skills)

    def to_dict(self) -> Dict[str, Any]:
        """The outcome as plain JSON-able data (no trajectories): ``task``, ``seed``,
        ``success``, ``task_done``, ``collisions``, ``knocked_over``, ``failure``,
        ``plan_seconds``, ``mated``, ``held``, ``final_objects`` (name -> xyz) and
        ``skills`` (:meth:`SkillResult.to_dict`)."""
        return {
            "task": self.task,
            "seed": self.seed,
            "success": self.success,
            "task_done": self.task_done,
            "collisions": self.collisions,
            "knocked_over": self.knocked_over,
            "failure": self.failure,
            "plan_seconds": self.plan_seconds,
            "mated": [list(m) for m in self.mated],
            "held": self.held,
            "final_objects": {
                n: [float(v) for v in self.final_objects[i, :3, 3]]
                for i, n in enumerate(self.object_names)
            },
            "skills": [s.to_dict() for s in self.skills],
        }

    def recording(self, task: Union[Task, str]) -> Recording:
        """The trial as a :class:`Recording` of ``task`` (its labels the planned skills),
        e.g. to save as MCAP or to learn from; needs ``objects`` (not kept by ``run(...,
        trace=False)``)."""
        if self.objects is None:
            raise ValueError("the trial has no object poses per step: it was run with trace=False")
        n = len(self.gripper)
        return Recording.from_arrays(
            task, np.arange(n) * self.dt, self.q, self.gripper, self.objects, labels=self.labels
        )


def _scene_poses(task: Task, scene: Any) -> Optional[np.ndarray]:
    if scene is None:
        return None
    if isinstance(scene, Scene):
        names = scene.object_names
        if names != task.objects:
            raise ValueError(
                f"scene has the objects {names}, task {task.name!r} has {task.objects}"
            )
        return np.ascontiguousarray(np.stack([p for _, _, p in scene.objects]), dtype=np.float64)
    if isinstance(scene, Mapping):
        missing = [o for o in task.objects if o not in scene]
        extra = [k for k in scene if k not in task.objects]
        if missing or extra:
            raise ValueError(
                f"scene must give a pose for each object of {task.name!r} ({', '.join(task.objects)}); "
                + (f"missing {missing}" if missing else f"unknown {extra}")
            )
        poses = [as_float_array(scene[o], f"scene[{o!r}]", 2, finite=False) for o in task.objects]
        for o, p in zip(task.objects, poses):
            if p.shape != (4, 4):
                raise ValueError(f"scene[{o!r}] must be a (4, 4) pose, got shape {p.shape}")
        return np.stack(poses)
    # The native checks the shape (n_objects, 4, 4) and each pose, naming scene[i].
    return as_float_array(scene, "scene", 3, finite=False)


def _trial(out: Dict[str, Any]) -> TrialResult:
    return TrialResult(
        task=out["task"],
        seed=out["seed"],
        success=out["success"],
        task_done=out["task_done"],
        collisions=out["collisions"],
        knocked_over=out["knocked_over"],
        failure=out["failure"],
        plan_seconds=out["plan_seconds"],
        dt=out["dt"],
        object_names=list(out["object_names"]),
        scene=_readonly(np.asarray(out["scene"])),
        final_objects=_readonly(np.asarray(out["final_objects"])),
        q=_readonly(np.asarray(out["q"])),
        gripper=_readonly(np.asarray(out["gripper"], dtype=bool)),
        ee=_readonly(np.asarray(out["ee"])),
        labels=list(out["labels"]),
        mated=[tuple(m) for m in out["mated"]],
        held=out["held"],
        objects=None if "objects" not in out else _readonly(np.asarray(out["objects"])),
        skills=[
            SkillResult(
                name=s["name"],
                goal=s["goal"],
                planned=s["planned"],
                planned_done=s["planned_done"],
                done=s["done"],
                costs=_readonly(np.asarray(s["costs"], dtype=np.float64)),
                rejected=dict(s["rejected"]),
                plan_seconds=s["plan_seconds"],
                steps=s["steps"],
                attempt=tuple(s["attempt"]),
                failure=s["failure"],
            )
            for s in out["skills"]
        ],
    )


def run(
    task: Union[Task, str],
    skills,
    recordings: Sequence[Recording],
    seed: int = 1000,
    *,
    scene: Any = None,
    config: Optional[PlannerConfig] = None,
    retries: int = 0,
    closed_loop: bool = True,
    trace: bool = True,
    mcap: Optional[PathLike] = None,
) -> TrialResult:
    """One trial of ``task`` from its spec alone, in the rapier physics: the random scene of
    ``seed`` (the spec's placement ranges) or ``scene`` (object poses ``(n_objects, 4, 4)``,
    a dict name -> pose, or a :class:`Scene` with the task's objects, e.g.
    :meth:`Scene.from_task`); each skill planned with ``skills`` (learned from
    ``recordings``, e.g. by :func:`learn`), its search started where its segments of
    ``recordings`` ended (or, with ``config.search_start="broad"``, the broad ablation), the
    next skill's model as its goal term; executed in the physics at once, and the next skill
    planned from what the physics shows (``closed_loop=False`` plans from the planner's own
    kinematic world and runs the whole trajectory at the end).

    ``config``: the planner (:class:`PlannerConfig`; default ``PlannerConfig()``).
    ``retries``: a plan whose planned end misses its skill's ``done`` literals is planned
    again on fresh random streams up to this many times (0, the default, as the paper).
    ``trace`` (the default) keeps every object's pose per step (:attr:`TrialResult.objects`,
    which :meth:`TrialResult.recording` and :func:`plot_trial` use; 128 bytes per step and
    object, no measurable time); ``mcap`` (a path) writes the trial as a ROS 2 MCAP
    recording (Foxglove opens it; :meth:`Recording.from_mcap` reads it back). Bad input
    raises ``ValueError`` naming the argument.
    """
    task = _spec(task)
    lib = _library(skills)
    recs = _recordings(task, recordings)
    kw = _config(config)._native()
    out = _native.run_trial(
        task.native,
        lib,
        recs,
        _seed(seed, "seed"),
        scene=_scene_poses(task, scene),
        retries=_count(retries, "retries", 0),
        closed_loop=_flag(closed_loop, "closed_loop"),
        trace=_flag(trace, "trace") or mcap is not None,
        **kw,
    )
    result = _trial(out)
    if mcap is not None:
        result.recording(task).to_mcap(mcap)
    return result


def trials(
    task: Union[Task, str],
    skills,
    recordings: Sequence[Recording],
    seeds: Iterable[int],
    *,
    config: Optional[PlannerConfig] = None,
    retries: int = 0,
    closed_loop: bool = True,
    progress: Union[None, bool, Callable[[TrialResult], Any]] = None,
    mcap: Optional[PathLike] = None,
) -> List[TrialResult]:
    """One :func:`run` of ``task`` per seed of ``seeds`` (e.g. ``range(1000, 1020)``), in
    order, with the same ``config``, ``retries`` and ``closed_loop``; see :func:`summarize`
    for the totals.

    ``progress``: ``True`` shows a tqdm bar on stderr (trials and successes so far); a
    callable is called with each :class:`TrialResult` as it finishes. ``mcap`` (a folder,
    made if missing) receives each trial as ``<task>_<seed>.mcap`` (:func:`run`).
    """
    task = _spec(task)
    if isinstance(seeds, (int, np.integer, str, bytes)):
        raise ValueError(
            f"seeds must be a sequence of int seeds (e.g. range(1000, 1010)), got {seeds!r}"
        )
    try:
        seeds = list(seeds)
    except TypeError:
        raise ValueError(
            f"seeds must be a sequence of int seeds, got {type(seeds).__name__}"
        ) from None
    if not seeds:
        raise ValueError("seeds: none given")
    seeds = [_seed(s, f"seeds[{i}]") for i, s in enumerate(seeds)]
    config = _config(config)
    _library(skills)
    _recordings(task, recordings)
    retries = _count(retries, "retries", 0)
    closed_loop = _flag(closed_loop, "closed_loop")
    callback = None
    if callable(progress):
        callback = progress
    elif progress is not None:
        progress = _flag(progress, "progress")
    folder = None if mcap is None else os.fspath(mcap)
    if folder is not None:
        os.makedirs(folder, exist_ok=True)
    bar = progress_bar(len(seeds), progress is True, "trial")
    out: List[TrialResult] = []
    try:
        for s in seeds:
            t = run(
                task,
                skills,
                recordings,
                s,
                config=config,
                retries=retries,
                closed_loop=closed_loop,
                mcap=None if folder is None else os.path.join(folder, f"{task.name}_{s}.mcap"),
            )
            out.append(t)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(success=sum(x.success for x in out))
            if callback is not None:
                callback(t)
    finally:
        if bar is not None:
            bar.close()
    return out


def _median(values: Sequence[float]) -> Optional[float]:
    return float(np.median(values)) if len(values) else None


def _p90(values: Sequence[float]) -> Optional[float]:
    """The 90th percentile by nearest rank (the benchmark's and the README's)."""
    if not len(values):
        return None
    v = sorted(values)
    k = min(max(math.ceil(0.9 * len(v)), 1), len(v))
    return float(v[k - 1])


def summarize(trials: Sequence[TrialResult], task: Union[Task, str, None] = None) -> Dict[str, Any]:
    """The totals of ``trials`` (:class:`TrialResult`, e.g. from :func:`trials`), plain
    JSON-able data:

    ``n``, ``successes``, ``success_rate``; ``trials_with_collisions``,
    ``trials_knocked_over``; ``median_plan_seconds`` (a trial's planning time, median over
    the trials); ``median_skill_plan_seconds`` and ``p90_skill_plan_seconds`` (a skill's
    planning time over every skill of every trial; 90th percentile by nearest rank); and
    ``skills``, per skill ``{"name", "attempted", "done", "median_plan_seconds",
    "p90_plan_seconds"}`` (``None`` where no trial attempted it), in the order of ``task``'s
    chain if given, else in the order the trials ran them.
    """
    ts = list(trials)
    if not ts:
        raise ValueError("trials: none given")
    for i, t in enumerate(ts):
        if not isinstance(t, TrialResult):
            raise ValueError(f"trials[{i}] must be a TrialResult, got {type(t).__name__}")
    if task is not None:
        names = _spec(task).chain
    else:
        names = []
    for t in ts:
        for s in t.skills:
            if s.name not in names:
                names.append(s.name)
    skills = []
    for name in names:
        runs = [s for t in ts for s in t.skills if s.name == name]
        secs = [s.plan_seconds for s in runs]
        skills.append(
            {
                "name": name,
                "attempted": len(runs),
                "done": sum(bool(s.done) for s in runs),
                "median_plan_seconds": _median(secs),
                "p90_plan_seconds": _p90(secs),
            }
        )
    per_skill = [s.plan_seconds for t in ts for s in t.skills]
    ok = sum(bool(t.success) for t in ts)
    return {
        "n": len(ts),
        "successes": ok,
        "success_rate": ok / len(ts),
        "trials_with_collisions": sum(t.collisions > 0 for t in ts),
        "trials_knocked_over": sum(bool(t.knocked_over) for t in ts),
        "median_plan_seconds": _median([t.plan_seconds for t in ts]),
        "median_skill_plan_seconds": _median(per_skill),
        "p90_skill_plan_seconds": _p90(per_skill),
        "skills": skills,
    }


def plot_trial(trial: TrialResult, path: Optional[PathLike] = None):
    """One trial of :func:`run` in three panels, each coloured by skill: the end frame's path
    seen from above, with each object where it started (hollow) and ended (filled); each
    skill's cost per planner iteration; and the end frame's distance to each object's frame
    over time (s), one line style per object. The distances follow the objects as the
    physics moved them when the trial kept them (:attr:`TrialResult.objects`, ``run(...,
    trace=True)``, the default); without them they are to the objects' start poses, and the
    panel's title says so. Written to ``path`` (PNG or SVG) if given; returns the matplotlib
    ``Figure``."""
    from .needle import _import_matplotlib

    Figure, FigureCanvasAgg = _import_matplotlib()
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(15.0, 4.4), dpi=100)
    FigureCanvasAgg(fig)
    top, costs, dist = (fig.add_subplot(1, 3, i) for i in (1, 2, 3))
    xyz = trial.ee[:, :3, 3]
    n = xyz.shape[0]
    labels = np.asarray(trial.labels)
    if trial.objects is not None:
        m = min(n, trial.objects.shape[0])
        at = trial.objects[:m, :, :3, 3]
        if m < n:  # (never: a trace has a row per step) hold the last poses
            at = np.concatenate([at, np.repeat(at[-1:], n - m, axis=0)])
        where = "objects as the physics moved them"
    else:
        at = np.broadcast_to(trial.scene[:, :3, 3], (n,) + trial.scene[:, :3, 3].shape)
        where = "objects at their START poses (no trace)"
    d = np.linalg.norm(xyz[:, None, :] - at, axis=2)  # (n, n_objects)
    t = np.arange(n) * trial.dt
    styles = ("-", "--", ":", "-.")
    for k, s in enumerate(trial.skills):
        sel = np.flatnonzero(labels[:n] == s.name)
        if sel.size:
            # Join each skill's path to the step before it so that the path is unbroken.
            sel = np.concatenate([[max(sel[0] - 1, 0)], sel])
            top.plot(xyz[sel, 0], xyz[sel, 1], color=f"C{k}", label=s.name, lw=1.5)
            for j in range(d.shape[1]):
                dist.plot(t[sel], d[sel, j], color=f"C{k}", ls=styles[j % len(styles)], lw=1.4)
        if s.costs.size:
            costs.plot(range(1, s.costs.size + 1), s.costs, marker=".", color=f"C{k}", label=s.name)
    for i, name in enumerate(trial.object_names):
        a, b = trial.scene[i, :3, 3], trial.final_objects[i, :3, 3]
        top.plot(a[0], a[1], "s", mfc="none", mec="k", ms=9)
        top.plot(b[0], b[1], "s", color="0.4", ms=6)
        top.annotate(name, (b[0], b[1]), textcoords="offset points", xytext=(6, 6))
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    verdict = "success" if trial.success else f"failure: {trial.failure}"
    top.set_title(f"{trial.task}, seed {trial.seed}: {verdict}"[:70], fontsize=9)
    top.legend(fontsize=7, loc="best")
    costs.set_xlabel("iteration")
    costs.set_yscale("symlog")
    costs.set_ylabel("cost (symlog)")
    costs.set_title("planner cost per iteration", fontsize=9)
    dist.set_xlabel("time (s)")
    dist.set_ylabel("distance (m)")
    dist.margins(x=0.01, y=0.04)  # a held object's distance near 0 stays in view
    dist.set_title(f"end frame to each object's frame\n({where})", fontsize=9)
    dist.legend(
        [Line2D([], [], color="k", ls=styles[j % len(styles)]) for j in range(d.shape[1])],
        trial.object_names,
        fontsize=7,
        loc="best",
    )
    fig.tight_layout()
    if path is not None:
        fig.savefig(os.fspath(path))
    return fig
