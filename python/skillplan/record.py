"""MCAP logs with ROS 2 messages: Needle Master trials, plans and planner traces.

Files open in Foxglove and in ROS 2 tooling (``ros2`` profile, ``cdr`` messages,
``ros2msg`` schemas, rosbag2's ``offered_qos_profiles``). A needle trial's 3D frames are in
metres at 1 mm per screen pixel (frame ``map``, y up). See the README's "Logs (MCAP)"
section for the topics.

Arm demonstrations and trials are recordings of a task spec: read and write them with
:meth:`skillplan.arm.Recording.from_mcap` and :meth:`skillplan.arm.Recording.to_mcap` (the
layout ROS 2 records: ``/joint_states``, objects on ``/tf``, ``/gripper/command``);
:func:`channels` lists any MCAP file's channels.

Arrays: a needle trial is ``(n, 6)`` float64 with columns ``t_ms, x, y, w, movement,
rotation`` (as :mod:`skillplan.needle`).

Errors: ``ValueError`` for a file that is not an MCAP log we read (its message names the
file and the channel or schema at fault), ``OSError`` for files that cannot be opened. A
damaged file (cut short, a chunk failing its CRC) is read up to the damage, with a
``UserWarning`` that says how much was lost.
"""

from __future__ import annotations

import os
import warnings
from typing import Any, Dict, List, Optional, Sequence, Union

from . import _native

__all__ = [
    "M_PER_PX",
    "channels",
    "convert",
    "read_demonstrations",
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


def channels(path: PathLike) -> Dict[str, Any]:
    """The channels of an MCAP log: ``channels`` (list of ``(topic, schema,
    schema_encoding, message_encoding, n_messages)``), ``profile`` and ``warning`` (how
    much a damaged file lost, or ``None``)."""
    return dict(_native.record_channels(os.fspath(path)))


def _read_one(path: str) -> Dict[str, Any]:
    topics = {c[0] for c in _native.record_channels(path)["channels"]}
    if "/needle/step" not in topics and "/joint_states" in topics:
        raise ValueError(
            f"{path}: an arm recording (/joint_states), not a needle log: read it with "
            "skillplan.arm.Recording.from_mcap(task, path)"
        )
    from .needle import Level

    d = dict(_native.record_read_needle(path))
    d["kind"] = "needle"
    d["level"] = Level(d["level"])
    d["path"] = path
    _warn(d.get("warning"))
    return d


def read_demonstrations(path: PathLike) -> List[Dict[str, Any]]:
    """Reads the Needle Master demonstrations of an MCAP file, or of every ``.mcap`` file in
    a folder (by name). Arm recordings are read by
    :meth:`skillplan.arm.Recording.from_mcap` (they need their task).

    Returns
    -------
    list of dict
        One per file: ``kind`` (``"needle"``), ``path``, ``warning``, ``level``
        (:class:`skillplan.needle.Level`), ``trial`` (``(n, 6)`` float64, bit for bit as
        written), ``labels`` (action per row), ``steps_expected``.

    Raises
    ------
    ValueError
        Not an MCAP log, a missing required channel, another schema on it (naming the
        file and the channel), an arm recording (naming ``Recording.from_mcap``), or a
        folder without ``.mcap`` files.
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
