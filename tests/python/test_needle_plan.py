"""skillplan.needle skills and planning: segment, features, learn, plan, table (Python API)."""

from __future__ import annotations

import numpy as np
import pytest

from skillplan import SkillLibrary, needle

COMMON = ["time_ms", "in_tissue", "speed", "turn"]
NEXT = ["next_dx", "next_dy", "next_dist", "next_dtheta"]
EXIT = ["exit_dx", "exit_theta"]
# The feature groups of each action (no action uses the gate behind it).
FEATURES = {
    "APPROACH": COMMON + NEXT,
    "PASS": COMMON + NEXT,
    "CONNECT": COMMON + NEXT,
    "EXIT": COMMON + EXIT,
    "DONE": COMMON + EXIT,
}


@pytest.fixture(scope="module")
def skills() -> SkillLibrary:
    return needle.learn(builtin=True)


@pytest.fixture(scope="module")
def demos():
    return needle.builtin_demonstrations(n_levels=3, per_level=1, seed=0)


def test_learn_builtin_gives_the_five_actions_with_their_features(skills):
    assert list(skills) == ["APPROACH", "PASS", "CONNECT", "EXIT", "DONE"]
    assert needle.ACTIONS == tuple(skills)
    for a, names in FEATURES.items():
        assert skills[a].feature_names == list(needle.FEATURE_NAMES[a])
        assert skills[a].feature_names == names
        assert skills[a].gmm.n_components == 3


def test_learn_is_deterministic_and_takes_demonstrations(demos):
    a = needle.learn(demonstrations=demos, n_components=2, seed=3)
    b = needle.learn(demonstrations=demos, n_components=2, seed=3)
    assert a.to_json() == b.to_json()
    bic = needle.learn(demonstrations=demos, n_components="bic")
    assert all(1 <= bic[x].gmm.n_components <= 3 for x in bic)
    with pytest.raises(ValueError, match="exactly one"):
        needle.learn()
    with pytest.raises(ValueError, match="exactly one"):
        needle.learn("somewhere", builtin=True)


def test_learn_names_an_action_without_data(demos):
    one_gate = [d for d in demos if len(d[0].gates) == 1]
    assert one_gate
    with pytest.raises(ValueError, match="CONNECT"):
        needle.learn(demonstrations=one_gate)


def test_segment_and_features_agree(demos):
    level, trials = demos[2]  # three gates
    t = trials[0]
    segs = needle.segment(level, t)
    assert [s["action"] for s in segs][:2] == ["APPROACH", "PASS"]
    assert segs[-1]["action"] == "DONE" and segs[-1]["end"] == len(t) + 1
    for s, nxt in zip(segs, segs[1:]):
        assert s["start"] < s["end"] <= nxt["start"]
    X, names = needle.features(level, t, names=True)
    assert set(X) == set(needle.ACTIONS)
    for a, x in X.items():
        assert x.shape[1] == len(names[a]) == len(needle.FEATURE_NAMES[a])
        assert x.shape[0] == sum(s["end"] - s["start"] for s in segs if s["action"] == a)
    # time in the action restarts at 0 for each segment
    assert X["APPROACH"][0, 0] == 0.0
    assert needle.training_steps([(level, [t])]) == {a: x.shape[0] for a, x in X.items()}


def test_chain():
    assert [s["action"] for s in needle.chain(2)] == ["APPROACH", "PASS", "CONNECT", "PASS", "EXIT"]
    assert needle.chain(2)[2] == {"action": "CONNECT", "next": 1, "prev": 0}


def test_plan_full_clears_random_level(skills):
    level = needle.random_level(0)
    r = needle.plan(level, skills, method="full", seed=0, start="random")
    o = r["outcome"]
    assert list(o) == list(needle.OUTCOME_FIELDS)
    assert (o["gates_cleared"], o["gates_broken"], o["finished"]) == (2, 0, True)
    assert r["failure"] is None
    assert [a["name"] for a in r["actions"]] == ["APPROACH", "PASS", "CONNECT", "PASS", "EXIT"]
    assert r["trial"].shape == (len(r["labels"]), 6)
    assert sum(a["ticks"] for a in r["actions"]) == len(r["trial"])
    assert all(len(a["costs"]) == 12 for a in r["actions"])
    # replaying the played commands gives the plan's outcome exactly
    rep = needle.replay(level, r["trial"])
    assert {k: rep[k] for k in needle.OUTCOME_FIELDS} == o
    assert rep["max_deviation_px"] == 0.0
    # same seed, same plan; start from a trial's first row is the same start
    again = needle.plan(level, skills, seed=0, start=r["trial"])
    assert np.array_equal(again["trial"], r["trial"])


def test_plan_counts_its_tries(skills):
    # The greedy chain plans each played action once; the repairs add what they re-plan.
    level = needle.random_level(1, n_obstacles=2)
    greedy = needle.plan(level, skills, seed=1, start="random", retries=0, gate_retries=0)
    t = greedy["tries"]
    passes = sum(a["name"] == "PASS" for a in greedy["actions"])
    assert t["planned"] == len(greedy["actions"])
    assert t["pass_tried"] == [passes] and 0 <= t["pass_entered"][0] <= passes
    full = needle.plan(level, skills, seed=1, start="random")
    assert full["tries"]["planned"] >= len(full["actions"])
    assert len(full["tries"]["pass_tried"]) == len(full["tries"]["pass_entered"])


def test_repair_is_a_switch(skills):
    # The greedy chain repairs nothing, so both repairs give it the same plan; on a crowded
    # 10-gate level (first PASS tries missed) the two repairs plan different actions.
    level = needle.random_level(9705, 10, 0, max_attempts=100_000)
    greedy = [
        needle.plan(level, skills, seed=5, start="random", gate_retries=0, repair=r)
        for r in needle.REPAIR
    ]
    assert [g["repair"] for g in greedy] == ["backtrack", "in-place"]
    assert np.array_equal(greedy[0]["trial"], greedy[1]["trial"])
    assert greedy[0]["tries"] == greedy[1]["tries"]
    back = needle.plan(level, skills, seed=9705, start="random")
    assert back["repair"] == "backtrack"
    in_place = needle.plan(level, skills, seed=9705, start="random", repair="in-place")
    assert back["tries"]["pass_tried"][0] > back["tries"]["pass_entered"][0]
    assert back["tries"] != in_place["tries"]
    with pytest.raises(ValueError, match="repair"):
        needle.plan(level, skills, repair="around")
    with pytest.raises(ValueError, match="repair"):
        needle.table(skills, n_levels=1, repair="around")


def test_search_start_is_a_switch(skills):
    # The aimed start moves where the APPROACH's and CONNECT's searches begin, so the plan
    # differs; the naive baseline plans no search, so it does not.
    level = needle.random_level(3, n_obstacles=2)
    straight, aimed = (
        needle.plan(level, skills, seed=3, start="random", search_start=s)
        for s in needle.SEARCH_START
    )
    assert (straight["search_start"], aimed["search_start"]) == ("straight", "aimed")
    assert aimed["outcome"]["gates_cleared"] == 2 and aimed["outcome"]["finished"]
    assert not np.array_equal(straight["trial"], aimed["trial"])
    naive = [
        needle.plan(level, skills, method="naive", seed=3, start="random", search_start=s)
        for s in needle.SEARCH_START
    ]
    assert np.array_equal(naive[0]["trial"], naive[1]["trial"])
    with pytest.raises(ValueError, match="search_start"):
        needle.plan(level, skills, search_start="sideways")


def test_prefer_entered_is_a_switch(skills):
    # A crowded 10-gate level (seed 9711) whose paper's plan repairs many missed PASSes: a
    # PASS playing the likeliest sample that entered its gate needs fewer repairs (43
    # actions planned against 29 with these skills). Where no PASS misses, the switch
    # changes nothing.
    level = needle.random_level(9711, 10, 0, max_attempts=100_000)
    paper, prefer = (
        needle.plan(level, skills, seed=9711, start="random", prefer_entered=p)
        for p in (False, True)
    )
    assert (paper["prefer_entered"], prefer["prefer_entered"]) == (False, True)
    assert paper["tries"]["planned"] > prefer["tries"]["planned"] + 10
    # On by default.
    default = needle.plan(level, skills, seed=9711, start="random")
    assert default["prefer_entered"] is True
    assert np.array_equal(default["trial"], prefer["trial"])
    assert prefer["outcome"]["gates_cleared"] == 10 and prefer["outcome"]["finished"]
    easy = needle.random_level(3, n_obstacles=2)
    a, b = (needle.plan(easy, skills, seed=3, start="random", prefer_entered=p) for p in (False, True))
    assert a["tries"]["pass_tried"] == a["tries"]["pass_entered"]
    assert np.array_equal(a["trial"], b["trial"])
    with pytest.raises(ValueError, match="prefer_entered"):
        needle.plan(level, skills, prefer_entered=1)
    with pytest.raises(ValueError, match="prefer_entered"):
        needle.table(skills, n_levels=1, prefer_entered="yes")


@pytest.mark.parametrize("method", ["no-goals", "naive"])
def test_plan_baselines_run(skills, method):
    level = needle.random_level(1, n_obstacles=2)
    r = needle.plan(level, skills, method=method, seed=1, start="random")
    assert r["method"] == method
    rep = needle.replay(level, r["trial"])
    assert {k: rep[k] for k in needle.OUTCOME_FIELDS} == r["outcome"]
    if method == "naive":
        assert all(a["costs"] == [] for a in r["actions"])


def test_plan_bad_input(skills):
    level = needle.random_level(0)
    with pytest.raises(ValueError, match="method"):
        needle.plan(level, skills, method="greedy")
    with pytest.raises(ValueError, match="start"):
        needle.plan(level, skills, start=(1.0, np.nan, 0.0))
    partial = SkillLibrary([skills[a] for a in skills if a != "EXIT"])
    with pytest.raises(ValueError, match="EXIT"):
        needle.plan(level, partial)
    with pytest.raises(ValueError, match="EXIT"):
        needle.check_skills(partial, 2)
    # A level without gates is planned with EXIT alone (DONE its goal) and finishes.
    gateless = needle.Level.from_text("Dimensions: 1920,1080\nGates: 0\nSurfaces: 0\n")
    r = needle.plan(gateless, skills)
    assert r["outcome"]["finished"] and set(r["labels"]) == {"EXIT"}


def test_table_totals_and_ordering(skills, tmp_path):
    t = needle.table(skills, n_levels=2, n_obstacles=1, seed=5, plots=tmp_path)
    assert t["seeds"] == [5, 6]
    for m in needle.METHODS:
        levels = t[m]["levels"]
        assert [r["seed"] for r in levels] == [5, 6]
        for k in ("gates_entered", "gates_cleared", "gates_broken"):
            assert t[m][k] == sum(r[k] for r in levels)
        assert t[m]["levels_finished"] == sum(r["finished"] for r in levels)
        assert t[m]["deep_tissue"] == sum(r["deep_tissue"] for r in levels)
        assert t[m]["mean_score"] == pytest.approx(np.mean([r["score"] for r in levels]))
        for s in (5, 6):
            assert (tmp_path / f"level_{s}_{m}.png").stat().st_size > 0
            assert (tmp_path / f"costs_{s}_{m}.png").exists() == (m != "naive")
    assert t["full"]["gates_cleared"] >= t["naive"]["gates_cleared"]
    with pytest.raises(ValueError, match="method"):
        needle.table(skills, n_levels=1, methods=["full", "best"])


def test_learn_from_shared_human_trials(needle_data):
    lib = needle.learn(needle_data, levels=range(12), n_components=3)
    assert list(lib) == list(needle.ACTIONS)
    r = needle.plan(needle.random_level(2), lib, seed=2, start="random")
    assert r["outcome"]["gates_cleared"] >= 1


def test_bar_contact_is_a_protocol_switch(skills):
    # Ours rejects a sample whose tip touches a bar ("gate_bar" among the rejections); the
    # paper's keeps it, so no sample is ever rejected for it and the outcome scores it.
    lv = needle.random_level(3, 2, 2)
    start = needle.random_start(lv.width, lv.height)
    ours = needle.plan(lv, skills, method="full", seed=3, start=start)
    paper = needle.plan(lv, skills, method="full", seed=3, start=start, bar_contact="score")
    assert ours["bar_contact"] == "reject" and paper["bar_contact"] == "score"
    assert sum(a["rejected"].get("gate_bar", 0) for a in ours["actions"]) > 0
    assert all("gate_bar" not in a["rejected"] for a in paper["actions"])
    assert needle.BAR_CONTACT == ("reject", "score")
    with pytest.raises(ValueError, match="bar_contact"):
        needle.plan(lv, skills, start=start, bar_contact="ignore")
