"""The Needle Master game: levels, trials, replay, random levels, demonstrations, pictures.

Everything is in the game's own convention: screen pixels of the level's size with **y
pointing down**, heading ``w`` (the needle moves by ``movement * (cos w, sin w)``; forward
is negative movement with ``w`` near pi). See ``docs/needle-master.md`` of the project.

A trial is a float64 array of shape ``(n, 6)``, one row per 20 ms tick, with the columns
:data:`TRIAL_COLUMNS` = ``(t_ms, x, y, w, movement, rotation)``: the pre-move tip and
heading and the raw commands, as the game's ``trial_<L>_<ms>.csv`` files store them.

The game lives in ``skillplan._needle_game``, skills and planning (:func:`segment`,
:func:`features`, :func:`learn`, :func:`plan`, :func:`table`) in ``skillplan._needle_plan``
(which builds on the game); both are re-exported here, and neither imports this module.

Errors: a malformed file raises ``ValueError`` whose message names the file and the line
(``path:line: what is wrong``); a missing file raises ``FileNotFoundError``.
"""

from __future__ import annotations

# The colours and private helpers are not in __all__, but other modules of the package
# (record, arm, cli) and users of earlier versions reach them here.
from ._needle_game import (  # noqa: F401
    BAR_COLOUR,
    DEEP_TISSUE_COLOUR,
    GATE_COLOUR,
    OUTCOME_FIELDS,
    TISSUE_COLOUR,
    TRIAL_COLUMNS,
    Gate,
    Level,
    PathLike,
    Surface,
    _as_level,
    _as_rows,
    _as_trial,
    _import_matplotlib,
    demonstrate,
    load_level,
    load_trial,
    parse_trial,
    random_level,
    random_start,
    render,
    replay,
    save_trial,
    tissue_level,
    trial_level_of,
    trial_to_text,
)
from ._needle_plan import (
    DELTA_FEATURE_NAMES,
    ACTIONS,
    BAR_CONTACT,
    FEATURE_NAMES,
    METHODS,
    REPAIR,
    SEARCH_START,
    TABLE_FIELDS,
    builtin_demonstrations,
    chain,
    check_skills,
    features,
    learn,
    load_demonstrations,
    plan,
    plot_costs,
    segment,
    table,
    training_steps,
)

__all__ = [
    "ACTIONS",
    "BAR_CONTACT",
    "DELTA_FEATURE_NAMES",
    "FEATURE_NAMES",
    "METHODS",
    "OUTCOME_FIELDS",
    "REPAIR",
    "SEARCH_START",
    "TABLE_FIELDS",
    "TRIAL_COLUMNS",
    "Gate",
    "Level",
    "Surface",
    "builtin_demonstrations",
    "chain",
    "check_skills",
    "demonstrate",
    "features",
    "learn",
    "load_demonstrations",
    "load_level",
    "load_trial",
    "parse_trial",
    "plan",
    "plot_costs",
    "random_level",
    "random_start",
    "render",
    "replay",
    "save_trial",
    "segment",
    "table",
    "tissue_level",
    "training_steps",
    "trial_level_of",
    "trial_to_text",
]
