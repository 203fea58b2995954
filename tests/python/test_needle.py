"""skillplan.needle: levels, trials, replay of the shared human trials, errors, pictures."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from skillplan import needle

# A small level of our own: one vertical gate (scale 2) and a normal and a deep tissue
# surface, on a 1920x1080 screen (the gate lines are the ones the game writes).
OWN_LEVEL = """\
Dimensions: 1920,1080
Gates: 1
GatePos: 0.5,0.5,1.5707963267948966
GateX: 1024.8,1024.8,895.2,895.2
GateY: 648.0,432.0,432.0,648.0
TopX: 1024.8,1024.8,895.2,895.2
TopY: 648.0,628.0,628.0,648.0
BottomX: 1024.8,1024.8,895.2,895.2
BottomY: 432.0,452.0,452.0,432.0
Surfaces: 2
IsDeepTissue: false
SurfaceX: 600.0,800.0,800.0,600.0
SurfaceY: 100.0,100.0,900.0,900.0
IsDeepTissue: true
SurfaceX: 1400.0,1500.0,1450.0
SurfaceY: 200.0,200.0,300.0
"""


@pytest.fixture
def own_level(tmp_path):
    p = tmp_path / "environment_own.txt"
    p.write_text(OWN_LEVEL)
    return needle.load_level(p)


def straight_trial(n=120, y=540.0, speed=-18.0):
    """A trial that goes straight right from x = 96 at height y."""
    rows = np.zeros((n, 6))
    rows[:, 0] = 1000 + 20 * np.arange(n)
    rows[:, 1] = 96.0 - speed * np.arange(n)
    rows[:, 2] = y
    rows[:, 3] = math.pi
    rows[:, 4] = speed
    return rows


def trials_of(d):
    return sorted(d.glob("trial_*.csv"))


def level_of(d, trial):
    return d / f"environment_{needle.trial_level_of(trial)}.txt"


# --- Levels -------------------------------------------------------------------------------


def test_own_level_arrays(own_level):
    lv = own_level
    assert (lv.width, lv.height) == (1920.0, 1080.0)
    assert len(lv.gates) == 1 and len(lv.surfaces) == 2
    g = lv.gates[0]
    np.testing.assert_allclose(g.centre, [960.0, 540.0])
    assert g.pos == (0.5, 0.5)
    assert g.angle == pytest.approx(math.pi / 2)
    assert g.scale == pytest.approx(2.0)
    assert g.corners.shape == g.top.shape == g.bottom.shape == (4, 2)
    np.testing.assert_array_equal(g.top[:, 1], [648.0, 628.0, 628.0, 648.0])
    s0, s1 = lv.surfaces
    assert not s0.deep and s1.deep
    # SurfaceY is y up in the file; the polygon is y down.
    np.testing.assert_array_equal(s0.polygon, [[600, 980], [800, 980], [800, 180], [600, 180]])
    assert s1.polygon.shape == (3, 2)
    assert lv.start == pytest.approx((96.0, 108.0, math.pi))
    assert "gates=1" in repr(lv)


def _assert_same_level(a, b):
    assert a == b
    assert a.to_text() == b.to_text()
    assert (a.width, a.height) == (b.width, b.height)
    assert len(a.gates) == len(b.gates) and len(a.surfaces) == len(b.surfaces)
    for ga, gb in zip(a.gates, b.gates):
        for k in ("centre", "corners", "top", "bottom"):
            assert np.array_equal(getattr(ga, k), getattr(gb, k)), k
        assert (ga.pos, ga.angle, ga.scale) == (gb.pos, gb.angle, gb.scale)
    for sa, sb in zip(a.surfaces, b.surfaces):
        assert sa.deep == sb.deep and np.array_equal(sa.polygon, sb.polygon)


def test_level_round_trip_own(own_level, tmp_path):
    p = tmp_path / "copy.txt"
    own_level.save(p)
    back = needle.load_level(p)
    _assert_same_level(own_level, back)
    assert p.read_text() == own_level.to_text()
    _assert_same_level(own_level, needle.Level.from_text(own_level.to_text()))


def test_level_round_trip_shared(needle_data, tmp_path):
    files = sorted(needle_data.glob("environment_*.txt"))
    assert len(files) == 13
    for f in files:
        lv = needle.load_level(f)
        p = tmp_path / f.name
        lv.save(p)
        _assert_same_level(lv, needle.load_level(p))


def test_level_is_immutable(own_level):
    with pytest.raises(ValueError):
        own_level.gates[0].corners[0, 0] = 1.0
    with pytest.raises(AttributeError):
        own_level.gates[0].angle = 1.0


# --- Trials -------------------------------------------------------------------------------


def test_trial_round_trip_bit_identical(tmp_path):
    rng = np.random.default_rng(5)
    rows = rng.normal(0, 1e3, (50, 6))
    rows[:, 0] = np.round(rows[:, 0])
    rows[3, 1] = 1 / 3
    rows[4, 2] = -0.0
    rows[5, 3] = 5e-324
    p = tmp_path / "trial_0_1.csv"
    needle.save_trial(p, rows)
    back = needle.load_trial(p)
    assert back.dtype == np.float64 and back.shape == (50, 6)
    assert back.tobytes() == rows.tobytes()
    assert needle.trial_to_text(rows) == p.read_text()


def test_trial_round_trip_shared(needle_data, tmp_path):
    for f in trials_of(needle_data)[:10]:
        rows = needle.load_trial(f)
        p = tmp_path / f.name
        needle.save_trial(p, rows)
        assert needle.load_trial(p).tobytes() == rows.tobytes()


def test_trial_level_of():
    assert needle.trial_level_of("a/trial_7_1445267197347.csv") == 7
    assert needle.trial_level_of("plan.csv") is None


@pytest.mark.parametrize(
    "rows, match",
    [
        (np.zeros((0, 6)), "no rows"),
        (np.zeros((3, 5)), r"shape \(n, 6\)"),
        (np.zeros(6), r"shape \(n, 6\)"),
        (np.array([[0.5, 0, 0, 0, 0, 0]]), "whole number"),
        (np.array([[0, np.nan, 0, 0, 0, 0]]), "not finite"),
    ],
)
def test_save_trial_refuses_bad_rows(tmp_path, rows, match):
    with pytest.raises(ValueError, match=match):
        needle.save_trial(tmp_path / "t.csv", rows)
    assert not (tmp_path / "t.csv").exists()


# --- Replay of the shared human trials ------------------------------------------------------


def test_all_human_trials_replay(needle_data):
    trials = trials_of(needle_data)
    assert len(trials) == 40
    levels = {}
    for t in trials:
        lf = level_of(needle_data, t)
        lv = levels.setdefault(lf, needle.load_level(lf))
        rows = needle.load_trial(t)
        r = needle.replay(lv, rows)
        assert r["steps"] == len(rows)
        assert r["max_deviation_px"] < 1e-3, (t.name, r)
        assert r["max_drift_px"] < 1e-2, (t.name, r)
        assert set(needle.OUTCOME_FIELDS) <= set(r)
        assert 0 <= r["gates_cleared"] <= r["gates_entered"] <= len(lv.gates)
        assert r["gates_broken"] <= len(lv.gates)
    # Path arguments give the same answer as arrays.
    t = trials[0]
    assert needle.replay(level_of(needle_data, t), t) == needle.replay(
        levels[level_of(needle_data, t)], needle.load_trial(t)
    )


def _expected_score_no_gates(rows, width, height):
    """The game's score on a level without gates or tissue, from the trial rows alone.

    gates 1000 (no gates) + time score - 50 * tip path length in screen fractions; the path
    is the recorded tips plus the final move of the last row (rotate, then translate with
    |movement| clipped to 75 px outside tissue); time is the last row's t_ms plus one tick.
    """
    x, y, w, m, r = rows[-1, 1:6]
    m = float(np.clip(m, -75.0, 75.0))
    w2 = w + r
    end = np.array([x + m * np.cos(w2), y + m * np.sin(w2)])
    tips = np.vstack([rows[:, 1:3], end])
    d = np.diff(tips, axis=0) / np.array([width, height])
    path = np.hypot(d[:, 0], d[:, 1]).sum()
    remaining = max(10_000.0 - (rows[-1, 0] + 20.0), 0.0)
    time_score = 1000.0 if remaining > 5000.0 else 1000.0 * remaining / 5000.0
    return 1000.0 + time_score - 50.0 * path, end


def test_level0_outcomes_by_hand(needle_data):
    lv = needle.load_level(needle_data / "environment_0.txt")
    assert lv.gates == [] and lv.surfaces == []
    trials = sorted(needle_data.glob("trial_0_*.csv"))
    assert trials
    for t in trials:
        rows = needle.load_trial(t)
        r = needle.replay(lv, rows)
        want, end = _expected_score_no_gates(rows, lv.width, lv.height)
        assert r["gates_entered"] == r["gates_cleared"] == r["gates_broken"] == 0
        assert r["finished"] is True and end[0] > lv.width
        assert r["deep_tissue"] is False and r["damage"] == 0.0
        assert r["score"] == pytest.approx(want, abs=1e-3), t.name


def test_replay_own_level_straight_through_gate(own_level):
    # Straight right at the gate's centre height: through the tissue (no rotation, no
    # damage), through the gate, off the right edge, below the deep blob.
    r = needle.replay(own_level, straight_trial())
    assert r["max_deviation_px"] < 1e-9
    assert (r["gates_entered"], r["gates_cleared"], r["gates_broken"]) == (1, 1, 0)
    assert r["finished"] and not r["deep_tissue"] and r["damage"] == 0.0
    # At y = 640 the tip crosses the top bar (y in [628, 648]): broken, not cleared.
    r = needle.replay(own_level, straight_trial(y=640.0))
    assert (r["gates_cleared"], r["gates_broken"]) == (0, 1)


# --- Malformed files ------------------------------------------------------------------------

GATE = OWN_LEVEL.splitlines()[2:9]
HEAD = ["Dimensions: 1920,1080", "Gates: 1"]


def _lines(*parts):
    return "\n".join(parts) + "\n"


BAD_LEVELS = {
    # name: (text, line the error names, words in the message)
    "missing Surfaces line": (_lines("Dimensions: 1920,1080", "Gates: 0"), 2, "Surfaces"),
    "missing GateY line": (_lines(*HEAD, *GATE[:2], *GATE[3:], "Surfaces: 0"), 5, "GateY"),
    "extra line": (_lines("Dimensions: 1920,1080", "Gates: 0", "Surfaces: 0", "Foo: 1"), 4, "extra"),
    "wrong value count": (_lines("Dimensions: 1920", "Gates: 0", "Surfaces: 0"), 1, "expected 2 values"),
    "wrong corner count": (
        _lines(*HEAD, GATE[0], "GateX: 1024.8,1024.8,895.2", *GATE[2:], "Surfaces: 0"),
        4,
        "expected 4 values",
    ),
    "non-numeric field": (
        _lines(*HEAD, GATE[0], "GateX: 1024.8,abc,895.2,895.2", *GATE[2:], "Surfaces: 0"),
        4,
        "not a number",
    ),
    "non-numeric count": (_lines("Dimensions: 1920,1080", "Gates: two", "Surfaces: 0"), 2, "whole number"),
    "surface x/y lengths differ": (
        _lines(
            "Dimensions: 1920,1080", "Gates: 0", "Surfaces: 1", "IsDeepTissue: false",
            "SurfaceX: 1,2,3,4", "SurfaceY: 1,2,3",
        ),
        5,
        "4 x values but 3 y values",
    ),
    "bad deep flag": (
        _lines("Dimensions: 1920,1080", "Gates: 0", "Surfaces: 1", "IsDeepTissue: maybe",
               "SurfaceX: 1,2,3", "SurfaceY: 1,2,3"),
        4,
        "true or false",
    ),
    "gate corners not a rectangle": (
        _lines(*HEAD, GATE[0], "GateX: 1024.8,1024.8,895.2,905.2", *GATE[2:], "Surfaces: 0"),
        4,
        "not a rectangle",
    ),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(BAD_LEVELS))
def test_malformed_level_names_file_and_line(tmp_path, name):
    text, line, words = BAD_LEVELS[name]
    p = tmp_path / "environment_bad.txt"
    p.write_text(text)
    with pytest.raises(ValueError) as e:
        needle.load_level(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}:{line}:"), msg
    assert words in msg
    with pytest.raises(ValueError, match=re.escape(f"<string>:{line}:")):
        needle.Level.from_text(text)


BAD_TRIALS = {
    "too few fields": ("973,96.0,108.0,3.14,-2.9\n", 1, "expected 6 fields"),
    "too many fields": ("973,96.0,108.0,3.14,-2.9,0.03\n994,1,2,3,4,5,6\n", 2, "found 7"),
    "non-numeric field": ("973,96.0,108.0,3.14,-2.9,0.03\n994,1,y,3,4,5\n", 2, "y is not a number"),
    "fractional t_ms": ("973.5,96.0,108.0,3.14,-2.9,0.03\n", 1, "t_ms is not a whole number"),
    "non-finite value": ("973,96.0,108.0,inf,-2.9,0.03\n", 1, "w is not finite"),
    "empty trial": ("", 0, "no rows"),
    "blank lines only": ("\n\n  \n", 0, "no rows"),
}


@pytest.mark.parametrize("name", sorted(BAD_TRIALS))
def test_malformed_trial_names_file_and_line(tmp_path, name):
    text, line, words = BAD_TRIALS[name]
    p = tmp_path / "trial_0_1.csv"
    p.write_text(text)
    with pytest.raises(ValueError) as e:
        needle.load_trial(p)
    msg = str(e.value)
    # Line 0 means the file as a whole: no line number is printed.
    where = f":{line}:" if line else ":"
    assert msg.startswith(f"{p}{where}"), msg
    assert words in msg
    with pytest.raises(ValueError, match=re.escape(f"<string>{where}")):
        needle.parse_trial(text)


def test_missing_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.txt"):
        needle.load_level(tmp_path / "nope.txt")
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        needle.load_trial(tmp_path / "nope.csv")
    with pytest.raises(FileNotFoundError):
        needle.replay(tmp_path / "nope.txt", straight_trial())


def test_replay_refuses_bad_rows(own_level):
    with pytest.raises(ValueError, match="no rows"):
        needle.replay(own_level, np.zeros((0, 6)))
    with pytest.raises(ValueError, match=r"shape \(n, 6\)"):
        needle.replay(own_level, np.zeros((4, 2)))
    with pytest.raises(TypeError):
        needle.replay(42, straight_trial())


# --- Pictures -------------------------------------------------------------------------------

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_render_png_and_svg(own_level, tmp_path):
    pytest.importorskip("matplotlib")
    t = straight_trial()
    png = tmp_path / "level.png"
    fig = needle.render(own_level, [t, t[:, 1:3] + [0, 100]], path=png)
    data = png.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 5000
    # IHDR: width and height of the picture.
    w, h = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (w, h) == tuple(int(round(v)) for v in fig.get_size_inches() * fig.dpi)
    svg = tmp_path / "level.svg"
    needle.render(own_level, [t], path=svg)
    text = svg.read_text()
    assert "<svg" in text and len(text) > 2000
    ax = fig.axes[0]
    assert ax.get_ylim()[0] > ax.get_ylim()[1]  # y down
    assert ax.get_legend() is None


def test_render_with_labels_has_a_legend(own_level):
    pytest.importorskip("matplotlib")
    t = straight_trial(n=100)
    labels = ["APPROACH"] * 40 + ["PASS"] * 10 + ["EXIT"] * 50
    fig = needle.render(own_level, [t, t[:30, 1:3]], labels=[labels, ["DONE"] * 30])
    legend = fig.axes[0].get_legend()
    assert [x.get_text() for x in legend.get_texts()] == ["APPROACH", "PASS", "EXIT", "DONE"]


def test_render_refuses_bad_arguments(own_level, tmp_path):
    pytest.importorskip("matplotlib")
    t = straight_trial(n=10)
    with pytest.raises(ValueError, match="labels has 2 entries for 1"):
        needle.render(own_level, [t], labels=[None, None])
    with pytest.raises(ValueError, match=r"labels\[0\] has 3 entries"):
        needle.render(own_level, [t], labels=[["a"] * 3])
    with pytest.raises(ValueError, match=r"\(n, 6\)"):
        needle.render(own_level, [np.zeros((4, 3))])
    with pytest.raises(ValueError, match="out.jpg"):
        needle.render(own_level, [t], path=tmp_path / "out.jpg")


# --- Random levels and the scripted demonstrator ---------------------------------------------


def test_random_level_is_deterministic_and_well_formed(tmp_path):
    a = needle.random_level(7, n_gates=2, n_obstacles=2)
    assert a == needle.random_level(7, n_gates=2, n_obstacles=2)
    assert a != needle.random_level(8, n_gates=2, n_obstacles=2)
    assert (a.width, a.height) == (1920.0, 1080.0)
    assert len(a.gates) == 2 and len(a.surfaces) == 2
    assert all(s.deep for s in a.surfaces)
    xs = [g.centre[0] for g in a.gates]
    assert xs == sorted(xs)
    p = tmp_path / "environment_r.txt"
    a.save(p)
    _assert_same_level(a, needle.load_level(p))
    b = needle.random_level(1, n_gates=1, width=1280, height=720)
    assert (b.width, b.height, len(b.gates), len(b.surfaces)) == (1280.0, 720.0, 1, 0)


def test_random_level_refuses_bad_arguments():
    with pytest.raises(ValueError, match="seed"):
        needle.random_level(-1)
    with pytest.raises(ValueError, match="n_gates"):
        needle.random_level(0, n_gates=1.5)
    with pytest.raises(ValueError):
        needle.random_level(0, width=-5.0)


def test_tissue_level_is_deterministic_and_well_formed(tmp_path):
    a = needle.tissue_level(7)
    assert a == needle.tissue_level(7)
    assert a != needle.tissue_level(8)
    assert (a.width, a.height) == (1920.0, 1080.0)
    counts = set()
    for seed in range(30):
        lv = needle.tissue_level(seed)
        n = len(lv.gates)
        assert 3 <= n <= 6
        counts.add(n)
        xs = [g.centre[0] for g in lv.gates]
        assert xs == sorted(xs)
        for g in lv.gates:
            assert abs(g.angle - math.pi / 2) <= math.pi / 3
            assert 1.0 - 1e-9 <= g.scale <= 2.0 + 1e-9
            assert np.all((g.corners >= 0) & (g.corners <= [1920.0, 1080.0]))
        deep = [s.deep for s in lv.surfaces]
        n_pink = deep.index(True)
        # Pink (normal) tissue first, then deep tissue.
        assert 1 <= n_pink <= 2 and 1 <= len(deep) - n_pink <= 3
        assert all(deep[n_pink:])
    assert counts == {3, 4, 5, 6}
    p = tmp_path / "environment_t.txt"
    a.save(p)
    _assert_same_level(a, needle.load_level(p))
    b = needle.tissue_level(1, min_gates=2, max_gates=2, width=1280, height=720)
    assert (b.width, b.height, len(b.gates)) == (1280.0, 720.0, 2)
    assert "tissue_level" in needle.__all__


def test_tissue_level_refuses_bad_arguments():
    with pytest.raises(ValueError, match="seed"):
        needle.tissue_level(-1)
    with pytest.raises(ValueError, match="min_gates"):
        needle.tissue_level(0, min_gates=0)
    with pytest.raises(ValueError, match="max_gates"):
        needle.tissue_level(0, max_gates=2.5)
    with pytest.raises(ValueError, match="min_gates"):
        needle.tissue_level(0, min_gates=5, max_gates=4)
    with pytest.raises(ValueError, match="max_attempts"):
        needle.tissue_level(0, max_attempts=0)
    with pytest.raises(ValueError, match="width"):
        needle.tissue_level(0, width=-5.0)
    with pytest.raises(ValueError, match="height"):
        needle.tissue_level(0, height=float("nan"))
    with pytest.raises(TypeError):
        needle.tissue_level(0, 3)  # the settings are keyword-only


def test_demonstration_solves_random_levels():
    start = needle.random_start()
    assert start == pytest.approx((150.0, 130.0, math.pi + 0.06))
    for seed in range(4):
        # The old filter: levels the demonstrator solves (by default they need not be).
        lv = needle.random_level(seed, n_obstacles=2, solvable_by_demo=True)
        rows = needle.demonstrate(lv, seed, start=start)
        assert rows.shape[1] == 6 and len(rows) > 10
        np.testing.assert_allclose(rows[0, 1:4], start)
        assert np.all(np.diff(rows[:, 0]) == 20.0)
        assert np.abs(rows[:, 5]).max() <= 1 / 15 + 1e-12
        assert np.array_equal(rows, needle.demonstrate(lv, seed, start=start))
        r = needle.replay(lv, rows)
        assert r["max_deviation_px"] == 0.0
        assert (r["gates_cleared"], r["finished"], r["deep_tissue"]) == (2, True, False)
    with pytest.raises(ValueError, match="solvable_by_demo"):
        needle.random_level(0, solvable_by_demo="yes")


def test_demonstration_of_a_human_level(needle_data, tmp_path):
    lv = needle.load_level(needle_data / "environment_5.txt")
    rows = needle.demonstrate(lv, 3)
    np.testing.assert_allclose(rows[0, 1:4], lv.start)
    p = tmp_path / "trial_5_1.csv"
    needle.save_trial(p, rows)
    assert needle.load_trial(p).tobytes() == rows.tobytes()
    r = needle.replay(lv, p)
    assert r["max_deviation_px"] == 0.0 and r["steps"] == len(rows)


def test_demonstrate_refuses_bad_start(own_level):
    with pytest.raises(ValueError, match="start"):
        needle.demonstrate(own_level, 0, start=(1.0, 2.0))
    with pytest.raises(ValueError, match="start"):
        needle.demonstrate(own_level, 0, start=(1.0, float("nan"), 0.0))
