"""MCAP logs with ROS 2 messages: demonstrations, executed plans and planner traces.

Files open in Foxglove and in ROS 2 tooling (``ros2`` profile, ``cdr`` messages,
``ros2msg`` schemas, rosbag2's ``offered_qos_profiles``). A needle trial's 3D frames are in
metres at 1 mm per screen pixel (frame ``map``, y up); arm logs are in metres and radians.
See the README's "Logs (MCAP)" section for the topics.

Arrays: a needle trial is ``(n, 6)`` float64 with columns ``t_ms, x, y, w, movement,
rotation`` (as :mod:`skillplan.needle`); arm poses are ``[x, y, z, qx, qy, qz, qw]``.

Errors: ``ValueError`` for a file that is not an MCAP log we read (its message names the
file and the channel or schema at fault), ``OSError`` for files that cannot be opened. A
damaged file (cut short, a chunk failing its CRC) is read up to the damage, with a
``UserWarning`` that says how much was lost.
"""

from __future__ import annotations

import os
import warnings
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from . import _native

__all__ = [
    "M_PER_PX",
    "channels",
    "convert",
    "read_demonstrations",
    "write_arm_demonstration",
    "write_arm_demonstrations",
    "write_arm_steps",
    "write_needle_trial",
]

PathLike = Union[str, "os.PathLike[str]"]

#: Metres per screen pixel in a needle log's 3D frames.
M_PER_PX = 0.001


def _warn(w: Optional[str]) -> None:
    if w:
        warnings.warn(w, UserWarning, stacklevel=3)


def write_needle_trial(
    path: PathLike, level, trial: Any, labels: Optional[Sequence[str]] = None
) -> Dict[str, int]:
    """Writes a Needle Master trial (with its level) as an MCAP log.

    Parameters
    ----------
    path : path
        The ``.mcap`` file to write.
    level : skillplan.needle.Level or path
        The trial's level.
    trial : array-like, shape (n, 6)
        The rows ``t_ms, x, y, w, movement, rotation``.
    labels : sequence of str, optional
        The active action of every row (as :func:`skillplan.needle.plan` reports them);
        by default each row's action comes from the predicates, as segmentation labels
        demonstrations.

    Returns
    -------
    dict
        ``messages``, ``steps`` and ``bytes`` written.
    """
    from .needle import _as_level, _as_rows

    lv = _as_level(level)
    rows = _as_rows(trial)
    if labels is not None:
        labels = [str(s) for s in labels]
    return dict(_native.record_write_needle_trial(os.fspath(path), lv.native, rows, labels))


def write_arm_demonstration(
    path: PathLike, task: str, seed: int = 0, index: int = 0
) -> Dict[str, int]:
    """Runs the scripted demonstrator for demonstration ``index`` of ``task``
    (``"assembly"`` or ``"workshop"``) from ``seed`` -- the same demonstration as
    ``skillplan.arm.demonstrate(task, n, seed)[index]`` -- and writes it as an MCAP log
    with the robot's URDF, joint states, every link's transform, the scene's markers,
    the active skill and the features. Returns ``messages``, ``steps`` and ``bytes``."""
    from ._checks import check_int

    return dict(
        _native.record_write_arm_demonstration(
            os.fspath(path), task, check_int(seed, "seed", 0), check_int(index, "index", 0)
        )
    )


def write_arm_demonstrations(
    out_dir: PathLike, task: str, n: int = 4, seed: int = 0
) -> List[str]:
    """Writes ``n`` scripted demonstrations of ``task`` to ``out_dir`` as
    ``<task>_<seed>_<i>.mcap``; returns the paths."""
    from ._checks import check_int

    n = check_int(n, "n", 1)
    os.makedirs(os.fspath(out_dir), exist_ok=True)
    paths = []
    for i in range(n):
        p = os.path.join(os.fspath(out_dir), f"{task}_{seed}_{i}.mcap")
        write_arm_demonstration(p, task, seed, i)
        paths.append(p)
    return paths


def write_arm_steps(
    path: PathLike,
    task: str,
    objects: Sequence[Sequence[str]],
    time: Any,
    q: Any,
    ee: Any,
    gripper_closed: Any,
    object_poses: Any,
    predicates: Any = None,
    labels: Optional[Sequence[str]] = None,
) -> Dict[str, int]:
    """Writes arm steps given as arrays as an MCAP log (the topics of
    :func:`write_arm_demonstration`); the inverse of :func:`read_demonstrations` for arm
    files.

    Parameters
    ----------
    path : path
        The ``.mcap`` file.
    task : {"assembly", "workshop"}
        The task (its robot: WAM or UR5).
    objects : sequence of (name, kind)
        The workcell's objects, kinds ``link``, ``node``, ``sander``, ``vise``.
    time : array-like, shape (n,)
        Seconds.
    q : array-like, shape (n, dof)
        Joint values.
    ee : array-like, shape (n, 7)
        Grasp frame poses ``[x, y, z, qx, qy, qz, qw]`` in the base frame.
    gripper_closed : array-like of bool, shape (n,)
        Gripper command.
    object_poses : array-like, shape (n, k, 7)
        Object poses; row 0 is the workcell's start.
    predicates : array-like of bool, shape (n, 7), optional
        The demonstrator's predicates (``read_demonstrations(...)["predicate_names"]``
        order); omit for a planned run.
    labels : sequence of str, optional
        The skill of every step; by default the segmentation of ``predicates``.
    """
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    b = lambda a: np.ascontiguousarray(a, dtype=bool)  # noqa: E731
    return dict(
        _native.record_write_arm_steps(
            os.fspath(path), task, [(str(n), str(k)) for n, k in objects],
            f(time), f(q), f(ee), b(gripper_closed), f(object_poses),
            None if predicates is None else b(predicates),
            None if labels is None else [str(s) for s in labels],
        )
    )  # fmt: skip


def channels(path: PathLike) -> Dict[str, Any]:
    """The channels of an MCAP log: ``channels`` (list of ``(topic, schema,
    schema_encoding, message_encoding, n_messages)``), ``profile`` and ``warning`` (how
    much a damaged file lost, or ``None``)."""
    return dict(_native.record_channels(os.fspath(path)))


def _read_one(path: str) -> Dict[str, Any]:
    topics = {c[0] for c in _native.record_channels(path)["channels"]}
    if "/arm/step" in topics:
        d = dict(_native.record_read_arm(path))
        d["kind"] = "arm"
    else:
        from .needle import Level

        d = dict(_native.record_read_needle(path))
        d["kind"] = "needle"
        d["level"] = Level(d["level"])
    d["path"] = path
    _warn(d.get("warning"))
    return d


def read_demonstrations(path: PathLike) -> List[Dict[str, Any]]:
    """Reads the demonstrations of an MCAP file, or of every ``.mcap`` file in a folder
    (by name).

    Returns
    -------
    list of dict
        One per file, ``kind`` ``"needle"`` or ``"arm"``, ``path`` and ``warning``.
        Needle: ``level`` (:class:`skillplan.needle.Level`), ``trial`` (``(n, 6)``
        float64, bit for bit as written), ``labels`` (action per row),
        ``steps_expected``. Arm: ``task``, ``urdf``, ``objects`` (``(name, kind)``),
        ``time`` ``(n,)``, ``q`` ``(n, dof)``, ``ee`` ``(n, 7)``, ``gripper_closed``
        ``(n,)``, ``object_poses`` ``(n, k, 7)``, ``predicates`` ``(n, 7)`` bool,
        ``predicate_names``, ``labels``.

    Raises
    ------
    ValueError
        Not an MCAP log, a missing required channel, another schema on it (naming the
        file and the channel), or a folder without ``.mcap`` files.
    """
    p = os.fspath(path)
    if os.path.isdir(p):
        files = sorted(
            os.path.join(p, f) for f in os.listdir(p) if f.lower().endswith(".mcap")
        )
        if not files:
            raise ValueError(f"{p}: the folder holds no .mcap file")
        return [_read_one(f) for f in files]
    return [_read_one(p)]


def convert(input: PathLike, output: PathLike, level: Optional[PathLike] = None) -> Dict[str, Any]:
    """Converts a trial between the game's CSV and MCAP, by the files' extensions.

    ``.csv`` to ``.mcap`` needs ``level`` (the trial's level file); ``.mcap`` to ``.csv``
    writes the rows bit for bit and, when ``level`` is given, the level stored in the log
    to that file. Returns ``steps`` and ``warning``.
    """
    r = dict(
        _native.record_convert(
            os.fspath(input), os.fspath(output), None if level is None else os.fspath(level)
        )
    )
    _warn(r.get("warning"))
    return r
