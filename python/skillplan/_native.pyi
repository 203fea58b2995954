"""Type stubs of the Rust extension ``skillplan._native``.

Thin wrappers of the core crate. Array arguments (``_F64``) must be numpy arrays of dtype
float64, C-contiguous, of the stated number of dimensions and sizes and (inputs) finite;
anything else is refused with a ``ValueError`` naming the argument, never cast or copied
(the ``skillplan`` package converts lists before calling these). Core errors are raised as
``ValueError``; file errors as ``OSError`` (``FileNotFoundError`` for a missing file); a
failure inside user code as ``RuntimeError``.
"""

from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

_F64 = npt.NDArray[np.float64]
_I64 = npt.NDArray[np.int64]
_Path = Union[str, PathLike[str]]

__version__: str
SIMD: str
LIBRARY_FORMAT: str
LIBRARY_VERSION: int

class NativeGaussianMixture:
    """A fitted full-covariance Gaussian mixture (immutable)."""

    def __init__(self, weights: _F64, means: _F64, covariances: _F64) -> None:
        """From weights ``(k,)``, means ``(k, d)``, covariances ``(k, d, d)``."""
    @staticmethod
    def fit(
        x: _F64,
        n_components: int,
        *,
        max_iter: int,
        tol: float,
        reg_covar: float,
        n_init: int,
        seed: int,
        init: str,
        sample_weight: Optional[_F64] = None,
        resp_init: Optional[_F64] = None,
    ) -> "NativeGaussianMixture":
        """EM on ``x`` ``(n, d)``; ``sample_weight`` ``(n,)``; ``resp_init`` ``(n, k)``."""
    @property
    def n_components(self) -> int: ...
    @property
    def n_features(self) -> int: ...
    @property
    def weights(self) -> _F64:
        """Shape ``(k,)``."""
    @property
    def means(self) -> _F64:
        """Shape ``(k, d)``."""
    @property
    def covariances(self) -> _F64:
        """Shape ``(k, d, d)``."""
    @property
    def n_iter(self) -> int: ...
    @property
    def converged(self) -> bool: ...
    @property
    def lower_bound(self) -> float: ...
    @property
    def lower_bounds(self) -> List[float]: ...
    @property
    def reseeded(self) -> int: ...
    @property
    def n_parameters(self) -> int: ...
    def score_samples(self, x: _F64) -> _F64:
        """``(n, d)`` -> ``(n,)``."""
    def score(self, x: _F64) -> float: ...
    def predict_proba(self, x: _F64) -> _F64:
        """``(n, d)`` -> ``(n, k)``."""
    def predict(self, x: _F64) -> _I64:
        """``(n, d)`` -> ``(n,)``."""
    def sample(self, n: int, seed: int) -> Tuple[_F64, _I64]:
        """Draws ``(n, d)`` and their components ``(n,)``."""
    def bic(self, x: _F64) -> float: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str, path: Optional[_Path] = None) -> "NativeGaussianMixture": ...

class NativeSkillModel:
    """A skill: action, feature names, standardiser, mixture (immutable)."""

    def __init__(
        self,
        action: str,
        feature_names: List[str],
        mean: _F64,
        scale: _F64,
        gmm: NativeGaussianMixture,
    ) -> None: ...
    @staticmethod
    def fit(
        action: str,
        feature_names: List[str],
        x: _F64,
        n_components: int,
        *,
        max_iter: int,
        tol: float,
        reg_covar: float,
        n_init: int,
        seed: int,
        init: str,
    ) -> "NativeSkillModel": ...
    @staticmethod
    def fit_by_bic(
        action: str,
        feature_names: List[str],
        x: _F64,
        ks: List[int],
        *,
        max_iter: int,
        tol: float,
        reg_covar: float,
        n_init: int,
        seed: int,
        init: str,
    ) -> "NativeSkillModel": ...
    @property
    def action(self) -> str: ...
    @property
    def feature_names(self) -> List[str]: ...
    @property
    def n_features(self) -> int: ...
    @property
    def mean(self) -> _F64: ...
    @property
    def scale(self) -> _F64: ...
    @property
    def gmm(self) -> NativeGaussianMixture: ...
    def log_pdf(self, x: _F64) -> float:
        """``(d,)`` -> log-density."""
    def score_samples(self, x: _F64) -> _F64:
        """``(n, d)`` -> ``(n,)``."""
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str, path: Optional[_Path] = None) -> "NativeSkillModel": ...

class NativeSkillLibrary:
    """A named set of skills."""

    def __init__(self) -> None: ...
    def insert(self, model: NativeSkillModel) -> None: ...
    def get(self, action: str) -> NativeSkillModel: ...
    def contains(self, action: str) -> bool: ...
    def actions(self) -> List[str]: ...
    def __len__(self) -> int: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(s: str) -> "NativeSkillLibrary": ...
    def save(self, path: _Path) -> None: ...
    @staticmethod
    def load(path: _Path) -> "NativeSkillLibrary": ...

class InfeasibleError(ValueError):
    """The planner's rejection budget ran out."""

def cem_optimize(
    evaluate: Callable[[_F64], Tuple[_F64, _F64, _F64, List[Optional[str]]]],
    dim: int,
    config: str,
    *,
    mean: Optional[_F64] = None,
    cov: Optional[_F64] = None,
    mixture: Optional[NativeGaussianMixture] = None,
) -> Dict[str, Any]:
    """Runs the planner with a canonical batch evaluator; ``config`` is CemConfig JSON."""

# --- Needle Master (screen pixels, y down; trials are (n, 6) float64 rows
#     [t_ms, x, y, w, movement, rotation]; file errors name the file and line) ----------

class NativeLevel:
    """A level of the game (immutable)."""

    @staticmethod
    def load(path: _Path) -> "NativeLevel": ...
    @staticmethod
    def parse(text: str, path: _Path = "<string>") -> "NativeLevel": ...
    @property
    def width(self) -> float: ...
    @property
    def height(self) -> float: ...
    @property
    def n_gates(self) -> int: ...
    @property
    def gate_pos(self) -> _F64:
        """``(n, 2)`` centres as fractions of the screen, y up."""
    @property
    def gate_centres(self) -> _F64:
        """``(n, 2)`` centres, pixels."""
    @property
    def gate_angles(self) -> _F64:
        """``(n,)``."""
    @property
    def gate_scales(self) -> _F64:
        """``(n,)``."""
    @property
    def gate_corners(self) -> _F64:
        """``(n, 4, 2)``."""
    @property
    def gate_tops(self) -> _F64:
        """``(n, 4, 2)``."""
    @property
    def gate_bottoms(self) -> _F64:
        """``(n, 4, 2)``."""
    @property
    def surfaces(self) -> List[Tuple[bool, _F64]]:
        """``(deep, polygon (k, 2))`` per surface."""
    @property
    def start(self) -> Tuple[float, float, float]: ...
    def to_text(self) -> str: ...
    def save(self, path: _Path) -> None: ...
    def __eq__(self, other: object) -> bool: ...

def load_trial(path: _Path) -> _F64: ...
def parse_trial(text: str, path: _Path = "<string>") -> _F64: ...
def save_trial(path: _Path, rows: _F64) -> None: ...
def trial_to_text(rows: _F64) -> str: ...
def trial_level_of(path: _Path) -> Optional[int]: ...
def replay(level: NativeLevel, rows: _F64) -> Dict[str, Any]:
    """``steps``, ``max_deviation_px``, ``max_drift_px``, ``gates_entered``,
    ``gates_cleared``, ``gates_broken``, ``finished``, ``deep_tissue``, ``damage``,
    ``score``."""
def random_level(
    seed: int,
    n_gates: int = 2,
    n_obstacles: int = 0,
    width: float = 1920.0,
    height: float = 1080.0,
    max_attempts: int = 100,
    solvable_by_demo: bool = False,
) -> NativeLevel: ...
def tissue_level(
    seed: int,
    min_gates: int = 3,
    max_gates: int = 6,
    width: float = 1920.0,
    height: float = 1080.0,
    max_attempts: int = 200,
) -> NativeLevel: ...
def random_start(width: float = 1920.0, height: float = 1080.0) -> Tuple[float, float, float]: ...
def demonstrate(
    level: NativeLevel, seed: int, start: Optional[Tuple[float, float, float]] = None
) -> _F64: ...

# --- Needle Master skills and planning (crates/py/src/plan.rs) -------------------------

def needle_actions() -> List[str]:
    """``["APPROACH", "PASS", "CONNECT", "EXIT", "DONE"]``."""
def needle_feature_names(action: str, deltas: bool = False) -> List[str]: ...
def needle_chain(n_gates: int) -> List[Tuple[str, Optional[int], Optional[int]]]:
    """``(action, next, prev)`` per action of the chain."""
def needle_segment(level: NativeLevel, rows: _F64, min_len: int = 2) -> List[Dict[str, Any]]:
    """``{action, next, prev, start, end}`` per segment (steps ``[start, end)``)."""
def needle_features(
    level: NativeLevel, rows: _F64, min_len: int = 2, deltas: bool = False
) -> Dict[str, _F64]:
    """Action -> ``(n, d)`` features."""
def needle_load_demonstrations(
    dir: _Path, levels: Optional[List[int]] = None
) -> List[Tuple[NativeLevel, List[_F64]]]: ...
def needle_builtin_demonstrations(
    n_levels: int = 40, per_level: int = 1, seed: int = 0
) -> List[Tuple[NativeLevel, List[_F64]]]: ...

NEEDLE_BUILTIN_LEVELS: int
NEEDLE_BUILTIN_TRIALS_PER_LEVEL: int

def needle_learn(
    demos: List[Tuple[NativeLevel, List[_F64]]],
    n_components: Optional[int] = 3,
    n_init: int = 3,
    reg_covar: float = 1e-5,
    min_len: int = 2,
    seed: int = 0,
    deltas: bool = False,
) -> NativeSkillLibrary:
    """``n_components=None`` picks k in 1..=3 by BIC."""
def needle_check_library(skills: NativeSkillLibrary, n_gates: int) -> bool: ...
def needle_plan(
    level: NativeLevel,
    skills: NativeSkillLibrary,
    start: Tuple[float, float, float],
    method: str = "full",
    seed: int = 0,
    retries: Optional[int] = None,
    mcap: Optional[_Path] = None,
    bar_contact: str = "reject",
    gate_retries: Optional[int] = None,
    repair: str = "backtrack",
    search_start: str = "straight",
    prefer_entered: bool = False,
) -> Dict[str, Any]:
    """``outcome`` (dict), ``trial`` ``(n, 6)``, ``labels``, ``actions`` (dicts ``action,
    start_tick, ticks, costs, rejected``), ``failure``, ``attempts``, ``tries``. ``repair``
    is ``"backtrack"`` or ``"in-place"`` (``PlanConfig::repair``), ``search_start``
    ``"straight"`` or ``"aimed"`` (``PlanConfig::start``), ``prefer_entered`` is
    ``PlanConfig::prefer_entered``. With ``mcap``, also
    writes the plan and its planner trace (every sample) to that MCAP file."""

# --- arm (crates/py/src/arm.rs) -------------------------------------------------------------
# Poses are (4, 4) row-major homogeneous transforms in the robot's base frame; q is (dof,)
# float64 (finite; checked); a link is a name (str) or an index (int).

_LinkRef = Union[str, int]

class NativeRobot:
    """A robot model loaded from URDF (immutable)."""

    @staticmethod
    def from_urdf_file(path: _Path, package_root: Optional[_Path] = None) -> "NativeRobot": ...
    @staticmethod
    def shipped(name: str) -> "NativeRobot": ...
    @staticmethod
    def from_urdf_str(
        xml: str, base_dir: _Path = ".", package_root: Optional[_Path] = None
    ) -> "NativeRobot": ...
    @property
    def name(self) -> str: ...
    @property
    def source(self) -> str: ...
    @property
    def warnings(self) -> List[str]: ...
    @property
    def dof(self) -> int: ...
    @property
    def num_links(self) -> int: ...
    @property
    def link_names(self) -> List[str]: ...
    @property
    def parents(self) -> List[Optional[int]]: ...
    @property
    def link_joint_names(self) -> List[Optional[str]]: ...
    @property
    def q_names(self) -> List[str]: ...
    @property
    def link_q(self) -> List[Tuple[Optional[int], float, float]]:
        """Per link: (q index or None, mimic multiplier, offset)."""
    @property
    def lower(self) -> _F64: ...
    @property
    def upper(self) -> _F64: ...
    @property
    def velocity_limits(self) -> _F64: ...
    def link_index(self, name: str) -> int: ...
    def fk(self, q: _F64) -> _F64:
        """``(dof,)`` -> ``(num_links, 4, 4)``."""
    def fk_into(self, q: _F64, out: _F64) -> None:
        """``(dof,)`` -> writes ``(num_links, 4, 4)`` into ``out``."""
    def fk_link(self, q: _F64, link: _LinkRef) -> _F64:
        """``(dof,)`` -> ``(4, 4)``."""
    def jacobian(
        self, q: _F64, link: _LinkRef, point: Optional[Tuple[float, float, float]] = None
    ) -> _F64:
        """``(6, dof)``, linear rows first, base frame."""
    def ik(
        self,
        link: _LinkRef,
        target: _F64,
        q0: Optional[_F64] = None,
        *,
        max_iterations: Optional[int] = None,
        restarts: Optional[int] = None,
        position_tolerance: Optional[float] = None,
        angle_tolerance: Optional[float] = None,
        damping: Optional[float] = None,
        max_step: Optional[float] = None,
        null_space_gain: Optional[float] = None,
        point: Optional[Tuple[float, float, float]] = None,
        seed: Optional[int] = None,
    ) -> Dict[str, Any]:
        """``{q, position_error, angle_error, iterations, restarts}``; ValueError if not
        converged."""
    def ik_path(
        self,
        link: _LinkRef,
        targets: _F64,
        q0: Optional[_F64] = None,
        *,
        max_iterations: Optional[int] = None,
        restarts: Optional[int] = None,
        position_tolerance: Optional[float] = None,
        angle_tolerance: Optional[float] = None,
        damping: Optional[float] = None,
        max_step: Optional[float] = None,
        null_space_gain: Optional[float] = None,
        point: Optional[Tuple[float, float, float]] = None,
        seed: Optional[int] = None,
    ) -> Dict[str, Any]:
        """``(n, 4, 4)`` targets, each from the last solution: ``{q (n, dof),
        position_error, angle_error, iterations, restarts (n,)}``; ValueError naming the
        first target not converged (GIL released)."""
    def fk_batch(self, qs: _F64, link: _LinkRef) -> _F64:
        """``(m, dof)`` -> ``(m, 4, 4)`` (GIL released)."""
    def self_collision_pairs(self) -> List[Tuple[int, int]]: ...

class NativeScene:
    """A task's scene: its table and objects at given poses, or the table alone (immutable)."""

    @staticmethod
    def empty() -> "NativeScene":
        """The table alone (the spec format's default table), no task."""
    @staticmethod
    def from_task(
        task: "NativeTaskSpec", poses: List[Union[_F64, Tuple[float, float, float]]]
    ) -> "NativeScene":
        """The scene of a task spec with each object (the spec's order) at a ``(4, 4)`` pose
        or resting on the table at ``(x, y, yaw)``."""
    @staticmethod
    def random(task: "NativeTaskSpec", seed: int) -> "NativeScene":
        """The random scene of ``seed`` from the spec's placement ranges."""
    @property
    def objects(self) -> List[Tuple[str, str, _F64]]: ...
    @property
    def obstacle_names(self) -> List[str]: ...
    @property
    def task(self) -> Optional[str]: ...
    @property
    def table(self) -> Tuple[_F64, List[float]]: ...

def in_collision(robot: NativeRobot, q: _F64, scene: Optional[NativeScene] = None) -> bool: ...
def colliding_pairs(
    robot: NativeRobot, q: _F64, scene: Optional[NativeScene] = None
) -> List[Tuple[str, str, str]]: ...
def distance(
    robot: NativeRobot, q: _F64, scene: Optional[NativeScene] = None, which: str = "all"
) -> Tuple[float, Dict[str, Any]]: ...
def execute(
    robot: NativeRobot,
    scene: NativeScene,
    trajectory: _F64,
    close: List[bool],
    dt: float,
    *,
    substeps: Optional[int] = None,
    grasp_tolerance: Optional[float] = None,
    displacement_threshold: Optional[float] = None,
    tip_threshold: Optional[float] = None,
    contact_tolerance: Optional[float] = None,
    release_grace_steps: Optional[int] = None,
) -> Dict[str, Any]: ...
def robots_dir() -> str: ...

class NativeTaskSpec:
    @staticmethod
    def load(path: str) -> "NativeTaskSpec": ...
    @staticmethod
    def from_json(text: str, origin: str) -> "NativeTaskSpec": ...
    @staticmethod
    def builtin(name: str) -> "NativeTaskSpec": ...
    @staticmethod
    def builtin_names() -> List[str]: ...
    def to_json(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def path(self) -> str: ...
    @property
    def chain(self) -> List[str]: ...
    @property
    def object_names(self) -> List[str]: ...
    @property
    def skill_names(self) -> List[str]: ...
    @property
    def predicate_names(self) -> List[str]: ...
    def feature_names(self, skill: str) -> List[str]: ...

def plan_task(
    task: NativeTaskSpec,
    library: NativeSkillLibrary,
    recordings: List[Any],
    seed: int,
    *,
    scene: Optional[_F64] = None,
    n_samples: Optional[int] = None,
    n_iter: Optional[int] = None,
    alpha: Optional[float] = None,
    beta: Optional[float] = None,
    plan_seed: int = 0,
    effects: bool = True,
    start: str = "learned",
) -> Dict[str, Any]: ...
def run_trial(
    task: NativeTaskSpec,
    library: NativeSkillLibrary,
    recordings: List[Any],
    seed: int,
    *,
    scene: Optional[_F64] = None,
    n_samples: Optional[int] = None,
    n_iter: Optional[int] = None,
    alpha: Optional[float] = None,
    beta: Optional[float] = None,
    plan_seed: int = 0,
    effects: bool = True,
    retries: int = 0,
    closed_loop: bool = True,
    trace: bool = False,
    start: str = "learned",
    mcap: Optional[_Path] = None,
) -> Dict[str, Any]: ...
def demonstration_recordings(task: NativeTaskSpec, n: int, seed: int) -> List[NativeRecording]: ...

# --- record (crates/py/src/record.rs) -------------------------------------------------------

def record_write_needle_trial(
    path: _Path, level: NativeLevel, rows: _F64, labels: Optional[List[str]] = None
) -> Dict[str, int]: ...
def record_read_needle(path: _Path) -> Dict[str, Any]: ...
def record_convert(input: _Path, output: _Path, level: Optional[_Path] = None) -> Dict[str, Any]: ...
def record_channels(path: _Path) -> Dict[str, Any]: ...

class NativeRecording:
    """A recording of a task spec, with the compiled task (immutable)."""

    @staticmethod
    def from_arrays(
        task: NativeTaskSpec,
        time: _F64,
        q: _F64,
        gripper: List[bool],
        objects: _F64,
        labels: Optional[List[str]] = None,
    ) -> "NativeRecording": ...
    @staticmethod
    def from_mcap(
        task: NativeTaskSpec, path: _Path, labels: Optional[List[str]] = None
    ) -> "NativeRecording": ...
    def to_mcap(self, path: _Path, gripper_command: bool = True, robot_links: bool = True) -> None: ...
    @property
    def task(self) -> NativeTaskSpec: ...
    def __len__(self) -> int: ...
    @property
    def time(self) -> _F64: ...
    @property
    def q(self) -> _F64: ...
    @property
    def gripper(self) -> np.ndarray: ...
    @property
    def ee(self) -> _F64: ...
    @property
    def objects(self) -> _F64: ...
    @property
    def held(self) -> np.ndarray: ...
    @property
    def held_pose(self) -> _F64: ...
    @property
    def mated(self) -> List[List[Tuple[int, int]]]: ...
    @property
    def labels(self) -> Optional[List[str]]: ...
    def segments(self, min_len: int) -> List[Tuple[str, int, int]]: ...

def learn_recordings(
    task: NativeTaskSpec,
    recordings: List[NativeRecording],
    seed: int = 0,
    n_components: int = 3,
    min_len: int = 3,
) -> NativeSkillLibrary: ...
