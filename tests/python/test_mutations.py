"""Damaged files through the Python API, all in one process: 400 mutations of valid files of
each format (byte flips, digit changes, inserted ``nan``/``inf``/huge numbers, huge length
fields, cuts, repeated chunks) are each read into a result or refused with a ``ValueError``
or ``OSError``; never a ``PanicException``, never an abort (which would end the whole run).
The coverage-guided version of the same is ``scripts/fuzz``; this one is its replay at the
level users call."""

from __future__ import annotations

import random
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

import skillplan
from skillplan import arm, needle, record

MUTATIONS = 400

STL = (
    "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.1 0 0\n"
    "vertex 0 0.1 0\nendloop\nendfacet\nendsolid t\n"
)
URDF = """<robot name="m"><link name="base"/>
<link name="arm"><collision><origin xyz="0 0 0.1"/><geometry><mesh filename="mesh.stl"/>
</geometry></collision></link>
<joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
<limit lower="-2" upper="2" velocity="1" effort="1"/></joint></robot>"""

INSERTS = [b"nan", b"inf", b"-inf", b"1e308", b"-1e999", b"99999999999999999999", b"NaN"]
HUGE = [2**64 - 1, 2**40, 2**32 - 1, 2**31]


def mutate(data: bytes, r: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(r.randint(1, 3)):
        if not b:
            b.append(r.randrange(256))
            continue
        at = r.randrange(len(b))
        kind = r.randrange(8)
        if kind == 0:
            b[at] ^= 1 << r.randrange(8)
        elif kind == 1:
            digits = [i for i in range(at, min(len(b), at + 64)) if chr(b[i]).isdigit()]
            if digits:
                b[digits[0]] = ord("0") + r.randrange(10)
        elif kind == 2:
            b[at:at] = r.choice(INSERTS)
        elif kind == 3:
            v = struct.pack("<Q", r.choice(HUGE))
            end = min(at + 8, len(b))
            b[at:end] = v[: end - at]
        elif kind == 4:
            del b[at:]
        elif kind == 5:
            n = r.randint(1, min(64, len(b) - at))
            b[at:at] = bytes(b[at : at + n]) * r.randint(1, 3)
        elif kind == 6:
            del b[at : at + r.randint(1, 16)]
        else:
            b[at] = r.randrange(256)
    return bytes(b)


def _gmm_json() -> bytes:
    x = np.random.default_rng(3).standard_normal((200, 3))
    return skillplan.GaussianMixture(n_components=2, random_state=1).fit(x).to_json().encode()


def _read(fmt: str, path: Path, data: bytes):
    path.write_bytes(data)
    if fmt == "level":
        return needle.load_level(path)
    if fmt == "trial":
        return needle.load_trial(path)
    if fmt == "urdf":
        return arm.Robot.from_urdf(path)
    if fmt == "mcap":
        return record.read_demonstrations(path)
    if fmt == "skills":
        return skillplan.SkillLibrary.from_json(data.decode("utf-8", "replace"))
    if fmt == "gmm":
        return skillplan.GaussianMixture.from_json(data.decode("utf-8", "replace"))
    raise AssertionError(fmt)


@pytest.fixture(scope="module")
def seeds(needle_data: Path, tmp_path_factory) -> dict:
    d = needle_data
    tmp = tmp_path_factory.mktemp("seeds")
    level = d / "environment_2.txt"
    trial = sorted(d.glob("trial_2_*.csv"))[0]
    log = tmp / "seed.mcap"
    record.write_needle_trial(log, needle.load_level(level), needle.load_trial(trial))
    lib = needle.learn(demonstrations=needle.load_demonstrations(d, levels=range(0, 12)))
    return {
        "level": [level.read_bytes(), (d / "environment_9.txt").read_bytes()],
        "trial": [trial.read_bytes()],
        "urdf": [URDF.encode(), Path(arm.robots_dir(), "ur5.urdf").read_bytes()],
        "mcap": [log.read_bytes()],
        "skills": [lib.to_json().encode()],
        "gmm": [_gmm_json()],
    }


@pytest.mark.parametrize("fmt", ["level", "trial", "urdf", "mcap", "skills", "gmm"])
def test_mutated_files_are_read_or_refused_cleanly(fmt, seeds, tmp_path):
    (tmp_path / "mesh.stl").write_text(STL)
    ext = {"level": "txt", "trial": "csv", "urdf": "urdf", "mcap": "mcap"}.get(fmt, "json")
    for s in seeds[fmt]:
        _read(fmt, tmp_path / f"seed.{ext}", s)
    r = random.Random(14)
    accepted = refused = 0
    for i in range(MUTATIONS):
        m = mutate(r.choice(seeds[fmt]), r)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _read(fmt, tmp_path / f"m.{ext}", m)
            accepted += 1
        except (ValueError, OSError) as e:
            assert str(e), f"{fmt} mutation {i}: an empty error"
            refused += 1
        except BaseException as e:  # a PanicException is a BaseException
            raise AssertionError(f"{fmt} mutation {i}: {type(e).__name__}: {e}") from e
    assert accepted + refused == MUTATIONS


def _records(b: bytes):
    """Top-level records of an MCAP file: (offset, opcode, length)."""
    out, pos = [], 8
    while pos + 9 <= len(b):
        (n,) = struct.unpack_from("<Q", b, pos + 1)
        out.append((pos, b[pos], n))
        pos += 9 + n
    return out


def test_a_log_declaring_a_huge_chunk_is_read_up_to_it_and_learning_goes_on(needle_data, tmp_path):
    """The issue's case: a demonstration log in a learner's folder whose chunk declares more
    bytes than exist. ``needle learn DIR`` (a subprocess, so an abort would show as its exit
    status) learns from the rest and warns naming the file."""
    import subprocess
    import sys

    folder = tmp_path / "demos"
    folder.mkdir()
    for lv in (1, 2, 3):
        level = needle.load_level(needle_data / f"environment_{lv}.txt")
        for k, t in enumerate(sorted(needle_data.glob(f"trial_{lv}_*.csv"))):
            record.write_needle_trial(folder / f"trial_{lv}_{k}.mcap", level, needle.load_trial(t))
    bad = folder / "trial_2_0.mcap"
    b = bytearray(bad.read_bytes())
    chunks = [r for r in _records(bytes(b)) if r[1] == 0x06]
    at = chunks[1][0]
    b[at + 9 + 16 : at + 9 + 24] = struct.pack("<Q", 1 << 60)  # the uncompressed size
    bad.write_bytes(bytes(b))
    with pytest.warns(UserWarning, match=rf"trial_2_0\.mcap: damaged at byte {at} .*declares"):
        (d,) = record.read_demonstrations(bad)
    assert 0 < len(d["trial"])
    out = tmp_path / "skills.json"
    p = subprocess.run(
        [sys.executable, "-m", "skillplan", "needle", "learn", str(folder), "-o", str(out)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    assert "trial_2_0.mcap: damaged at byte" in p.stderr
    assert {"APPROACH", "PASS", "EXIT"} <= set(skillplan.SkillLibrary.load(out))
