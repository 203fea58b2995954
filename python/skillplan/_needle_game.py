"""The Needle Master game: levels, trials, replay, random levels, demonstrations, pictures.

Private: the public names are re-exported by :mod:`skillplan.needle` (see its docstring for
the conventions). ``skillplan._needle_plan`` builds on this module; neither imports
:mod:`skillplan.needle`, which only gathers the two.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._checks import as_float_array, check_flag, check_int

__all__ = [
    "OUTCOME_FIELDS",
    "TRIAL_COLUMNS",
    "Gate",
    "Level",
    "Surface",
    "demonstrate",
    "load_level",
    "load_trial",
    "parse_trial",
    "random_level",
    "random_start",
    "render",
    "replay",
    "save_trial",
    "tissue_level",
    "trial_level_of",
    "trial_to_text",
]

PathLike = Union[str, "os.PathLike[str]"]

#: The columns of a trial array.
TRIAL_COLUMNS: Tuple[str, ...] = ("t_ms", "x", "y", "w", "movement", "rotation")

#: The fields of an outcome, as the CLI's JSON reports them.
OUTCOME_FIELDS: Tuple[str, ...] = (
    "gates_entered",
    "gates_cleared",
    "gates_broken",
    "finished",
    "deep_tissue",
    "damage",
    "score",
)

#: Colours of the pictures: the game's pale pink tissue and dark red-brown deep tissue.
TISSUE_COLOUR = "#f6c9c4"
DEEP_TISSUE_COLOUR = "#6e1f17"
GATE_COLOUR = "#2e9e4f"
BAR_COLOUR = "#d62020"


@dataclass(frozen=True, eq=False)
class Gate:
    """A gate, in screen pixels (y down).

    ``pos`` is the centre as fractions of the screen with y up (the file's ``GatePos``),
    ``centre`` the same point in pixels; ``angle`` the game's angle ``w`` of the long axis;
    ``scale`` the size ``s`` (long side ``0.1 H s``); ``corners``, ``top`` and ``bottom``
    the ``(4, 2)`` corners of the rectangle and of its two red bars.
    """

    index: int
    pos: Tuple[float, float]
    centre: np.ndarray
    angle: float
    scale: float
    corners: np.ndarray
    top: np.ndarray
    bottom: np.ndarray


@dataclass(frozen=True, eq=False)
class Surface:
    """A tissue polygon: ``deep`` tissue fails the level; ``polygon`` is ``(k, 2)`` screen
    pixels, y down, closed implicitly."""

    deep: bool
    polygon: np.ndarray


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class Level:
    """A level of the game (immutable): screen size, gates in order, tissue surfaces.

    Read one with :func:`load_level` or :meth:`Level.from_text`, make one with
    :func:`random_level` or :func:`tissue_level`; write it with :meth:`save` or
    :meth:`to_text` (the game's own ``environment_<L>.txt`` format).
    """

    __slots__ = ("_native", "_gates", "_surfaces")

    def __init__(self, native: "_native.NativeLevel"):
        if not isinstance(native, _native.NativeLevel):
            raise TypeError(
                "Level is made by load_level, Level.from_text, random_level or tissue_level, "
                f"not from {type(native).__name__}"
            )
        self._native = native
        self._gates: Optional[List[Gate]] = None
        self._surfaces: Optional[List[Surface]] = None

    @classmethod
    def load(cls, path: PathLike) -> "Level":
        """Reads a level file."""
        return cls(_native.NativeLevel.load(os.fspath(path)))

    @classmethod
    def from_text(cls, text: str, path: PathLike = "<string>") -> "Level":
        """Parses the text of a level file; ``path`` names it in error messages."""
        return cls(_native.NativeLevel.parse(text, os.fspath(path)))

    @property
    def native(self) -> "_native.NativeLevel":
        """The native level."""
        return self._native

    @property
    def width(self) -> float:
        """Screen width W, pixels."""
        return self._native.width

    @property
    def height(self) -> float:
        """Screen height H, pixels."""
        return self._native.height

    @property
    def start(self) -> Tuple[float, float, float]:
        """The needle's start ``(x, y, w)``: fractions (0.05, 0.90) of the screen, heading
        right (``w = pi``)."""
        return self._native.start

    @property
    def gates(self) -> List[Gate]:
        """The gates, in the order they must be taken."""
        if self._gates is None:
            n = self._native
            pos, centres, angles, scales = n.gate_pos, n.gate_centres, n.gate_angles, n.gate_scales
            corners, tops, bottoms = n.gate_corners, n.gate_tops, n.gate_bottoms
            self._gates = [
                Gate(
                    index=i,
                    pos=(float(pos[i, 0]), float(pos[i, 1])),
                    centre=_readonly(centres[i].copy()),
                    angle=float(angles[i]),
                    scale=float(scales[i]),
                    corners=_readonly(corners[i].copy()),
                    top=_readonly(tops[i].copy()),
                    bottom=_readonly(bottoms[i].copy()),
                )
                for i in range(n.n_gates)
            ]
        return list(self._gates)

    @property
    def surfaces(self) -> List[Surface]:
        """The tissue surfaces; where they overlap, the later one wins."""
        if self._surfaces is None:
            self._surfaces = [
                Surface(deep=bool(deep), polygon=_readonly(poly))
                for deep, poly in self._native.surfaces
            ]
        return list(self._surfaces)

    def to_text(self) -> str:
        """The level file's text."""
        return self._native.to_text()

    def save(self, path: PathLike) -> None:
        """Writes the level file."""
        self._native.save(os.fspath(path))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Level):
            return NotImplemented
        return self._native == other._native

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Level(width={self.width:g}, height={self.height:g}, "
            f"gates={self._native.n_gates}, surfaces={len(self._native.surfaces)})"
        )


def load_level(path: PathLike) -> Level:
    """Reads a level file ``environment_<L>.txt``."""
    return Level.load(path)


def _as_level(level: Union[Level, PathLike]) -> Level:
    if isinstance(level, Level):
        return level
    if isinstance(level, (str, os.PathLike)):
        return load_level(level)
    raise TypeError(f"level must be a Level or a path, got {type(level).__name__}")


def _as_rows(rows: Any, what: str = "trial") -> np.ndarray:
    """``rows`` as a C-contiguous float64 ``(n, 6)`` array of finite values (the package's
    array policy, ``skillplan._checks``), errors naming the argument ``what``."""
    a = as_float_array(rows, what, None, finite=False)
    if a.ndim != 2 or a.shape[1] != 6:
        raise ValueError(
            f"{what} must have shape (n, 6) with columns {', '.join(TRIAL_COLUMNS)}; "
            f"got shape {a.shape}"
        )
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        i, j = (int(v) for v in bad[0])
        raise ValueError(
            f"{what} row {i}: column {j} ({TRIAL_COLUMNS[j]}) is not finite: {a[i, j]}"
        )
    return a


def _as_trial(trial: Any, what: str = "trial") -> np.ndarray:
    if isinstance(trial, (str, os.PathLike)):
        return load_trial(trial)
    return _as_rows(trial, what)


def load_trial(path: PathLike) -> np.ndarray:
    """Reads a trial file as an ``(n, 6)`` float64 array (columns :data:`TRIAL_COLUMNS`)."""
    return _native.load_trial(os.fspath(path))


def parse_trial(text: str, path: PathLike = "<string>") -> np.ndarray:
    """Parses the text of a trial file; ``path`` names it in error messages."""
    return _native.parse_trial(text, os.fspath(path))


def save_trial(path: PathLike, rows: Any) -> None:
    """Writes ``(n, 6)`` rows as a trial file; reading it back gives the same bits.

    ``t_ms`` must hold whole numbers and every value must be finite.
    """
    _native.save_trial(os.fspath(path), _as_rows(rows, "rows"))


def trial_to_text(rows: Any) -> str:
    """The text of the trial file for ``(n, 6)`` rows."""
    return _native.trial_to_text(_as_rows(rows, "rows"))


def trial_level_of(path: PathLike) -> Optional[int]:
    """The level number ``L`` of a file named ``trial_<L>_<ms>.csv``, else ``None``."""
    return _native.trial_level_of(os.fspath(path))


def replay(level: Union[Level, PathLike], trial: Any) -> Dict[str, Any]:
    """Replays a trial (a path or ``(n, 6)`` rows) in ``level`` (a :class:`Level` or a path).

    Returns a dict: ``steps`` (rows replayed), ``max_deviation_px`` (largest distance
    between a recorded state and one tick of the simulator from the previous recorded
    state), ``max_drift_px`` (the same for the simulator's own play from the first row), and
    the outcome of that play: :data:`OUTCOME_FIELDS`.
    """
    lv = _as_level(level)
    return _native.replay(lv.native, _as_trial(trial))


def random_level(
    seed: int,
    n_gates: int = 2,
    n_obstacles: int = 0,
    width: float = 1920.0,
    height: float = 1080.0,
    *,
    max_attempts: int = 100,
    solvable_by_demo: bool = False,
) -> Level:
    """A random level of the paper's test distribution: ``n_gates`` gates and
    ``n_obstacles`` deep-tissue blobs alternating left to right on a ``width x height``
    screen, redrawn until it follows the placement rule (on screen, nothing overlapping, no
    blob on a gate's approach: half a gate length before and after it), a rule no planner
    or demonstrator takes part in. ``solvable_by_demo=True`` keeps the old filter instead:
    redrawn until the scripted demonstrator solves it from :func:`random_start`. The same
    seed gives the same level; ``ValueError`` after ``max_attempts`` draws."""
    seed = check_int(seed, "seed", 0)
    n_gates = check_int(n_gates, "n_gates", 0)
    n_obstacles = check_int(n_obstacles, "n_obstacles", 0)
    max_attempts = check_int(max_attempts, "max_attempts", 1)
    return Level(
        _native.random_level(
            seed,
            n_gates=n_gates,
            n_obstacles=n_obstacles,
            width=float(width),
            height=float(height),
            max_attempts=max_attempts,
            solvable_by_demo=check_flag(solvable_by_demo, "solvable_by_demo"),
        )
    )


def tissue_level(
    seed: int,
    *,
    min_gates: int = 3,
    max_gates: int = 6,
    width: float = 1920.0,
    height: float = 1080.0,
    max_attempts: int = 200,
) -> Level:
    """A random "tissue level", harder than :func:`random_level`, like the later levels of
    the real game, on a ``width x height`` screen.

    It has ``min_gates`` to ``max_gates`` gates (uniform), placed left to right (the order
    they must be taken in), each tilted by up to 60 degrees from upright and of scale 1 to 2
    (long side ``0.1 * height * scale``); one or two areas of pink (normal) tissue, each a
    band over the whole screen height or a convex region, each containing a whole gate; and
    one to three deep-tissue blobs, each just beyond one of a gate's bars (10 to 60 px from
    the gate). Deep surfaces come after the pink ones in :attr:`Level.surfaces`. A draw is
    redrawn until it follows the placement rule, in which no planner or demonstrator takes
    part: gates on screen and more than 40 px apart, pink tissue containing its gate and
    more than 200 px from :func:`random_start`, blobs on screen, off every gate and its
    approach (half a gate length before and after it) and more than 150 px from the start.
    Nothing checks that the level can be solved. The precise distribution is documented in
    the Rust module ``skillplan_sim::needle::generate`` ("Tissue levels"); about 59 % of
    draws pass the rule with the defaults.

    The same seed gives the same level. ``ValueError`` for bad arguments (``min_gates``
    greater than ``max_gates``, a size that is not positive) and after ``max_attempts``
    draws.
    """
    seed = check_int(seed, "seed", 0)
    min_gates = check_int(min_gates, "min_gates", 1)
    max_gates = check_int(max_gates, "max_gates", 1)
    if min_gates > max_gates:
        raise ValueError(f"min_gates ({min_gates}) must not exceed max_gates ({max_gates})")
    max_attempts = check_int(max_attempts, "max_attempts", 1)
    return Level(
        _native.tissue_level(
            seed,
            min_gates=min_gates,
            max_gates=max_gates,
            width=float(width),
            height=float(height),
            max_attempts=max_attempts,
        )
    )


def random_start(width: float = 1920.0, height: float = 1080.0) -> Tuple[float, float, float]:
    """The paper's start state for random levels, ``(x, y, w)`` in screen pixels (y down):
    ``(150, 950, -0.06)`` in the paper's y-up convention, scaled from 1920x1080."""
    return _native.random_start(float(width), float(height))


def demonstrate(
    level: Union[Level, PathLike],
    seed: int,
    start: Optional[Sequence[float]] = None,
) -> np.ndarray:
    """A scripted, human-like demonstration of ``level`` as ``(n, 6)`` trial rows.

    ``start`` is the needle's ``(x, y, w)`` (screen pixels, y down); ``None`` is the
    level's own start, the game's (:attr:`Level.start`); random levels are checked
    solvable from :func:`random_start`, so pass that for them. The same seed gives the
    same trial. The demonstrator stops when the tip leaves the right edge, the level
    fails, or after its step budget.
    """
    lv = _as_level(level)
    seed = check_int(seed, "seed", 0)
    if start is not None:
        s = as_float_array(start, "start", 1, finite=False)
        if s.shape != (3,) or not np.all(np.isfinite(s)):
            raise ValueError(f"start must be 3 finite numbers (x, y, w), got {start!r}")
        start = (float(s[0]), float(s[1]), float(s[2]))
    return _native.demonstrate(lv.native, seed, start=start)


def _tip_path(t: Any, what: str) -> np.ndarray:
    a = as_float_array(t, what, 2)
    if a.shape[1] not in (2, 6):
        raise ValueError(
            f"{what}: a trajectory must have shape (n, 6) (trial rows) or (n, 2) (tip x, y); "
            f"got {a.shape}"
        )
    return a[:, 1:3] if a.shape[1] == 6 else a


def _import_matplotlib():
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "drawing needs matplotlib: install skillplan[plot] (pip install 'skillplan[plot]')"
        ) from e
    return Figure, FigureCanvasAgg


def render(
    level: Union[Level, PathLike],
    trajectories: Iterable[Any] = (),
    labels: Optional[Sequence[Optional[Sequence[Any]]]] = None,
    path: Optional[PathLike] = None,
    *,
    title: Optional[str] = None,
    dpi: int = 100,
):
    """Draws ``level`` and tip paths in screen pixels, y down, as the game shows them.

    ``trajectories``: arrays ``(n, 6)`` (trial rows) or ``(n, 2)`` (tip x, y). ``labels``:
    one entry per trajectory, each ``None`` or a sequence of ``n`` action names (one per
    step); the segment from step ``i`` to ``i + 1`` takes the colour of step ``i``'s action
    and a legend names the actions. ``path``: if given, the figure is saved there, as PNG or
    SVG by the extension. Returns the matplotlib ``Figure`` (no pyplot state is touched).

    Needs matplotlib (the ``plot`` extra).
    """
    Figure, FigureCanvasAgg = _import_matplotlib()
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D
    from matplotlib.patches import Polygon, Rectangle

    lv = _as_level(level)
    paths = [_tip_path(t, f"trajectories[{i}]") for i, t in enumerate(trajectories)]
    if labels is not None:
        labels = list(labels)
        if len(labels) != len(paths):
            raise ValueError(f"labels has {len(labels)} entries for {len(paths)} trajectories")
        for i, (lab, p) in enumerate(zip(labels, paths)):
            if lab is not None and len(lab) != len(p):
                raise ValueError(
                    f"labels[{i}] has {len(lab)} entries for a trajectory of {len(p)} steps"
                )
    fmt = None
    if path is not None:
        fmt = os.path.splitext(os.fspath(path))[1].lower().lstrip(".")
        if fmt not in ("png", "svg"):
            raise ValueError(f"{os.fspath(path)}: the picture must be a .png or .svg file")

    w, h = lv.width, lv.height
    fig = Figure(figsize=(8.0 * w / max(w, h) + 0.5, 8.0 * h / max(w, h) + 0.5), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.add_patch(Rectangle((0, 0), w, h, facecolor="white", edgecolor="0.3", lw=1.0, zorder=0))
    for s in lv.surfaces:
        colour = DEEP_TISSUE_COLOUR if s.deep else TISSUE_COLOUR
        ax.add_patch(Polygon(s.polygon, closed=True, facecolor=colour, edgecolor="none", zorder=1))
    for g in lv.gates:
        ax.add_patch(
            Polygon(g.corners, closed=True, fill=False, edgecolor=GATE_COLOUR, lw=2.0, zorder=2)
        )
        for bar in (g.top, g.bottom):
            ax.add_patch(Polygon(bar, closed=True, facecolor=BAR_COLOUR, edgecolor="none", zorder=3))
        ax.annotate(
            str(g.index + 1), g.centre, ha="center", va="center", color=GATE_COLOUR, fontsize=9, zorder=3
        )

    # One colour per action name, in order of first appearance.
    names: List[str] = []
    if labels is not None:
        for lab in labels:
            for a in lab if lab is not None else ():
                if str(a) not in names:
                    names.append(str(a))
    palette = [
        "#1f77b4", "#ff7f0e", "#9467bd", "#17becf", "#8c564b",
        "#e377c2", "#bcbd22", "#7f7f7f", "#2ca02c", "#d62728",
    ]  # fmt: skip
    colour_of = {n: palette[i % len(palette)] for i, n in enumerate(names)}
    plain = ["0.15", "#1f77b4", "#ff7f0e", "#9467bd", "#8c564b"]
    for i, p in enumerate(paths):
        if len(p) == 0:
            continue
        lab = labels[i] if labels is not None else None
        if lab is None:
            ax.plot(p[:, 0], p[:, 1], color=plain[i % len(plain)], lw=1.5, zorder=4)
        elif len(p) > 1:
            segs = np.stack([p[:-1], p[1:]], axis=1)
            cols = [colour_of[str(a)] for a in list(lab)[:-1]]
            ax.add_collection(LineCollection(segs, colors=cols, linewidths=2.0, zorder=4))
        ax.plot(p[0, 0], p[0, 1], "o", color="0.15", ms=4, zorder=5)
    if names:
        handles = [Line2D([], [], color=colour_of[n], lw=2.5, label=n) for n in names]
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)

    pad = 0.02 * max(w, h)
    ax.set_xlim(-pad, w + pad)
    ax.set_ylim(h + pad, -pad)  # y down, like the screen
    ax.set_aspect("equal")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px, down)")
    if title:
        ax.set_title(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(os.fspath(path), format=fmt)
    return fig
