"""skillplan: learning-from-demonstration planning with skill models.

Demonstrations are cut into segments, one per action; each action's features are modelled
by a :class:`SkillModel` (a standardiser and a full-covariance :class:`GaussianMixture`),
and a cross-entropy planner samples trajectory parameters whose rollouts look like the
expert's. The numerics run in Rust (module ``skillplan._native``) with the GIL released.

Notation
--------
``x``
    features of one step, shape ``(n_features,)``; data sets are arrays of shape
    ``(n_samples, n_features)``, one sample per row.
``z``
    standardised features ``z = (x - mean) / scale``.
``k``, ``d``, ``n``
    number of mixture components, of features, of samples.
``w_c``, ``mu_c``, ``Sigma_c``
    weight, mean and covariance of component ``c``:
    ``p(x) = sum_c w_c N(x; mu_c, Sigma_c)``.
``xi``
    trajectory parameters of the planner; ``pi(xi | v)`` its sampling distribution;
    ``l_j`` the log-weight of sample ``j``; ``alpha`` the step size; ``beta`` the goal weight.

Arrays: every array argument is checked the same way, and refused with a ``ValueError``
naming the argument. Any array-like of real numbers is taken (a numpy array of an int or
float dtype in any memory layout, a list, a tuple) and becomes C-contiguous float64, as
scikit-learn's ``check_array`` does; bools (except for gripper commands, which are bools),
complex numbers, strings and objects are refused, as are NaN and infinite values, a wrong
number of dimensions and a wrong size. The native module ``skillplan._native`` is
stricter: it takes C-contiguous float64 numpy arrays only, copying nothing.

Randomness: every random choice takes an int seed (``random_state``), ``None`` meaning 0;
the same seed gives the same bits on any number of threads.

Speed: :data:`SIMD` names the instruction set the vectorised kernels run with
(``"baseline"``, ``"avx2"`` or ``"avx512"``: the best the CPU has, capped by the environment
variable ``SKILLPLAN_SIMD``); the planner's per-step kernels give the same bits on each.
"""

from . import arm, cem, needle, record, sweep
from ._checks import NotFittedError
from ._gmm import GaussianMixture
from ._skill import SkillLibrary, SkillModel, Standardizer
from ._native import SIMD, InfeasibleError, __version__

__all__ = [
    "GaussianMixture",
    "InfeasibleError",
    "NotFittedError",
    "SIMD",
    "SkillLibrary",
    "SkillModel",
    "Standardizer",
    "__version__",
    "arm",
    "cem",
    "needle",
    "record",
    "sweep",
]
