"""Saving and loading models as JSON (no pickle needed, though pickle works too)."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from skillplan import GaussianMixture, SkillLibrary, SkillModel


@pytest.fixture(scope="module")
def fitted(overlapping):
    return GaussianMixture(3, random_state=0).fit(overlapping.X)


def test_save_load_is_bit_identical(fitted, overlapping, tmp_path):
    path = tmp_path / "gmm.json"
    fitted.save(path)
    back = GaussianMixture.load(path)
    X = np.vstack([overlapping.X, np.random.default_rng(0).normal(0, 10, (500, 4))])
    assert fitted.score_samples(X).tobytes() == back.score_samples(X).tobytes()
    assert fitted.predict_proba(X).tobytes() == back.predict_proba(X).tobytes()
    for name in ("weights_", "means_", "covariances_", "lower_bounds_", "n_iter_", "converged_"):
        assert np.array_equal(getattr(fitted, name), getattr(back, name)), name
    assert back.n_components == 3
    # The document is the core's: plain JSON that other tools read.
    doc = json.loads(path.read_text())
    assert set(doc) == {"weights", "means", "covariances", "fit"}
    assert np.array_equal(doc["means"], fitted.means_)
    assert doc["fit"]["lower_bounds"] == fitted.lower_bounds_


def test_json_string_and_pickle_round_trip(fitted, overlapping):
    X = overlapping.X
    for back in (
        GaussianMixture.from_json(fitted.to_json()),
        pickle.loads(pickle.dumps(fitted)),
    ):
        assert fitted.score_samples(X).tobytes() == back.score_samples(X).tobytes()
    unfitted = pickle.loads(pickle.dumps(GaussianMixture(4, tol=0.5)))
    assert unfitted.get_params()["tol"] == 0.5 and not hasattr(unfitted, "means_")


def test_truncated_file_names_the_line(fitted, tmp_path):
    path = tmp_path / "broken.json"
    text = fitted.to_json()
    path.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match=r"broken\.json: line 1, column \d+: EOF while parsing"):
        GaussianMixture.load(path)
    with pytest.raises(ValueError, match="<string>: line 1"):
        GaussianMixture.from_json("{")


def test_invalid_model_document(fitted):
    doc = json.loads(fitted.to_json())
    doc["weights"][0] += 0.5
    with pytest.raises(ValueError, match="weights sum to"):
        GaussianMixture.from_json(json.dumps(doc))
    doc = json.loads(fitted.to_json())
    del doc["means"]
    with pytest.raises(ValueError, match="missing field `means`"):
        GaussianMixture.from_json(json.dumps(doc))


def test_missing_file(tmp_path):
    missing = tmp_path / "nope.json"
    with pytest.raises(FileNotFoundError):
        GaussianMixture.load(missing)
    with pytest.raises(FileNotFoundError) as e:
        SkillLibrary.load(missing)
    assert e.value.filename == str(missing) and "nope.json" in str(e.value)
    with pytest.raises(OSError):
        SkillLibrary.load(tmp_path)  # a directory
    with pytest.raises(OSError):
        SkillLibrary().save(tmp_path / "no" / "such" / "dir.json")


@pytest.fixture(scope="module")
def library(overlapping):
    X = overlapping.X
    names = ["a", "b", "c", "d"]
    return SkillLibrary(
        [
            SkillModel.fit("reach", names, X, 2, random_state=0),
            SkillModel.fit("grasp", names, X[:300] * 3 + 1, 1),
        ]
    )


def test_library_wrong_version(library, tmp_path):
    path = tmp_path / "skills.json"
    library.save(path)
    doc = json.loads(path.read_text())
    assert doc["format"] == "skillplan.skill-library" and doc["version"] == SkillLibrary.VERSION == 1
    doc["version"] = 99
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"skills\.json: skill library version 99; this build reads version 1"):
        SkillLibrary.load(path)
    doc["version"], doc["format"] = 1, "something-else"
    with pytest.raises(ValueError, match='not a skill library: field "format" is "something-else"'):
        SkillLibrary.from_json(json.dumps(doc))


def test_library_damaged(library, tmp_path):
    path = tmp_path / "skills.json"
    text = library.to_json()
    path.write_text(text[:200])
    with pytest.raises(ValueError, match=r"skills\.json: line \d+, column \d+"):
        SkillLibrary.load(path)
    doc = json.loads(text)
    doc["skills"][1]["feature_names"].pop()
    with pytest.raises(ValueError, match=r"skills\[1\]: .*feature_names against the mixture's features"):
        SkillLibrary.from_json(json.dumps(doc))
    doc = json.loads(text)
    doc["skills"][1]["action"] = "reach"
    with pytest.raises(ValueError, match=r'skills\[1\]: .*"reach" is already in the library'):
        SkillLibrary.from_json(json.dumps(doc))
