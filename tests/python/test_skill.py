"""SkillModel: standardiser + mixture per action; SkillLibrary: a mapping of them."""

from __future__ import annotations

import pickle
import re

import numpy as np
import pytest

from skillplan import GaussianMixture, SkillLibrary, SkillModel, Standardizer

NAMES = ["dist", "speed", "angle", "gripper"]


@pytest.fixture(scope="module")
def demo():
    """Features on very different scales; 'gripper' is constant."""
    rng = np.random.default_rng(3)
    n = 600
    X = np.column_stack(
        [
            rng.normal(250.0, 40.0, n),
            rng.gamma(2.0, 0.01, n),
            np.where(rng.random(n) < 0.5, rng.normal(-1.0, 0.1, n), rng.normal(1.0, 0.1, n)),
            np.full(n, 0.04),
        ]
    )
    return X


def test_fit_standardizes_then_fits_the_mixture(demo):
    X = demo
    skill = SkillModel.fit("reach", NAMES, X, 2, random_state=4)
    assert skill.action == "reach" and skill.feature_names == NAMES
    assert skill.n_features_in_ == 4
    st = skill.standardizer
    # The standardiser by hand: the mean and population standard deviation; a constant
    # feature gets scale 1.
    np.testing.assert_allclose(st.mean, X.mean(axis=0), rtol=1e-13)
    np.testing.assert_allclose(st.scale[:3], X[:, :3].std(axis=0, ddof=0), rtol=1e-12)
    assert st.scale[3] == 1.0
    Z = (X - st.mean) / st.scale
    np.testing.assert_allclose(st.transform(X), Z, rtol=0, atol=0)

    # The mixture is the one a GaussianMixture with the same settings fits to Z (the
    # skill's default initialisation is the core's, "kmeans").
    gm = skill.gmm
    assert isinstance(gm, GaussianMixture) and gm.n_components == 2
    direct = GaussianMixture(2, random_state=4, init_params="kmeans").fit(Z)
    np.testing.assert_allclose(gm.means_, direct.means_, rtol=1e-12, atol=1e-12)

    # Log-densities are those of z.
    expected = gm.score_samples(Z)
    np.testing.assert_allclose(skill.score_samples(X), expected, rtol=1e-12, atol=0)
    for i in (0, 17, 599):
        assert np.isclose(skill.log_pdf(X[i]), expected[i], rtol=1e-12, atol=0)
        assert np.isclose(skill.log_pdf(list(X[i])), expected[i], rtol=1e-12, atol=0)


def test_bic_chooses_the_number_of_components(demo):
    # 'angle' is bimodal and everything else unimodal: BIC picks 2 of 1..3.
    skill = SkillModel.fit("reach", NAMES, demo, "bic", random_state=0)
    assert skill.gmm.n_components == 2
    bics = [
        SkillModel.fit("reach", NAMES, demo, k, random_state=0).gmm.bic(
            skill.standardizer.transform(demo)
        )
        for k in (1, 2, 3)
    ]
    assert int(np.argmin(bics)) + 1 == 2
    # With fewer rows than 3, k is capped.
    few = SkillModel.fit("reach", NAMES, demo[:2], "bic")
    assert few.gmm.n_components in (1, 2)


def test_skill_errors(demo):
    with pytest.raises(ValueError, match="feature names against feature columns: expected 4, got 3"):
        SkillModel.fit("reach", NAMES[:3], demo, 2)
    with pytest.raises(ValueError, match='n_components must be an int >= 1 or "bic"'):
        SkillModel.fit("reach", NAMES, demo, "aic")
    with pytest.raises(ValueError, match="n_components must be an int >= 1, got 0"):
        SkillModel.fit("reach", NAMES, demo, 0)
    with pytest.raises(ValueError, match=re.escape("init_params must be one of 'k-means++', 'kmeans', got 'x'")):
        SkillModel.fit("reach", NAMES, demo, 2, init_params="x")
    with pytest.raises(ValueError, match="not a single str"):
        SkillModel.fit("reach", "dist", demo[:, :1], 1)
    with pytest.raises(ValueError, match="feature_names must all be str"):
        SkillModel.fit("reach", [1, 2, 3, 4], demo, 1)
    skill = SkillModel.fit("reach", NAMES, demo, 1)
    with pytest.raises(ValueError, match='skill "reach": number of features: expected 4, got 2'):
        skill.log_pdf([1.0, 2.0])
    with pytest.raises(ValueError, match='skill "reach": number of features: expected 4, got 3'):
        skill.score_samples(demo[:, :3])
    with pytest.raises(ValueError, match="non-finite value \\(NaN\\)"):
        skill.log_pdf([1.0, np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="x must be a 1-D array"):
        skill.log_pdf(demo[:2])


def test_from_parts(demo):
    skill = SkillModel.fit("reach", NAMES, demo, 2)
    again = SkillModel.from_parts("reach2", NAMES, skill.standardizer, skill.gmm)
    assert again.score_samples(demo).tobytes() == skill.score_samples(demo).tobytes()
    with pytest.raises(ValueError, match="scales must be finite and > 0"):
        SkillModel.from_parts("x", NAMES, Standardizer(np.zeros(4), np.zeros(4)), skill.gmm)
    with pytest.raises(ValueError, match="standardizer against the mixture's features: expected 4, got 3"):
        SkillModel.from_parts("x", NAMES, Standardizer(np.zeros(3), np.ones(3)), skill.gmm)


def test_library_mapping_and_round_trip(demo, tmp_path):
    reach = SkillModel.fit("reach", NAMES, demo, 2, random_state=1)
    grasp = SkillModel.fit("grasp", NAMES[:2], demo[:, :2] * 2.0, 1)
    lib = SkillLibrary([reach])
    lib.add(grasp)
    assert len(lib) == 2 and list(lib) == ["reach", "grasp"]
    assert "reach" in lib and "place" not in lib and 3 not in lib
    assert lib["grasp"].feature_names == NAMES[:2]
    assert set(dict(lib)) == {"reach", "grasp"}
    assert [k for k, _ in lib.items()] == ["reach", "grasp"]
    with pytest.raises(KeyError, match="skill 'place' not found; available: reach, grasp"):
        lib["place"]
    assert lib.get("place") is None
    with pytest.raises(ValueError, match='action "reach" is already in the library'):
        lib.add(reach)
    with pytest.raises(TypeError):
        lib.add(reach.gmm)

    path = tmp_path / "skills.json"
    lib.save(path)
    back = SkillLibrary.load(str(path))
    assert list(back) == ["reach", "grasp"]
    for name, X in (("reach", demo), ("grasp", demo[:, :2])):
        assert back[name].score_samples(X).tobytes() == lib[name].score_samples(X).tobytes()
        assert back[name].log_pdf(X[3]) == lib[name].log_pdf(X[3])
        assert back[name].feature_names == lib[name].feature_names
    assert SkillLibrary.from_json(lib.to_json()).to_json() == lib.to_json()
    assert list(pickle.loads(pickle.dumps(lib))) == ["reach", "grasp"]
    assert pickle.loads(pickle.dumps(reach)).score_samples(demo).tobytes() == reach.score_samples(demo).tobytes()
    single = SkillModel.from_json(reach.to_json())
    assert single.log_pdf(demo[0]) == reach.log_pdf(demo[0])
