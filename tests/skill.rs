//! Skill models and libraries: standardisation, persistence, and damaged files.

mod common;

use common::normal_rows;
use skillplan::core::Error;
use skillplan::core::gmm::{GmmConfig, Rows};
use skillplan::core::segment::{PredicateTable, Rule, Segmenter};
use skillplan::core::skill::{SkillLibrary, SkillModel};

fn names(d: usize) -> Vec<String> {
    (0..d).map(|i| format!("f{i}")).collect()
}

fn demo_rows() -> Rows<'static> {
    // Features on very different scales, and one constant column.
    let base = normal_rows(300, 3, 4).into_vec();
    let v: Vec<f64> = base
        .chunks_exact(3)
        .flat_map(|r| [1000.0 + 50.0 * r[0], 0.01 * r[1], r[2], 7.0])
        .collect();
    Rows::from_vec(v, 4).unwrap()
}

#[test]
fn skill_density_is_the_mixture_of_standardised_features() {
    let x = demo_rows();
    let s = SkillModel::fit("APPROACH", names(4), &x, &GmmConfig::new(2).seed(1)).unwrap();
    let st = s.standardizer();
    let m = x.to_matrix();
    for j in 0..3 {
        let col = m.column(j);
        let mean = col.mean();
        let sd = (col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 300.0).sqrt();
        assert!((st.mean[j] - mean).abs() < 1e-9 * mean.abs().max(1.0));
        assert!((st.scale[j] - sd).abs() < 1e-9 * sd);
    }
    // A constant feature keeps scale 1.
    assert_eq!((st.mean[3], st.scale[3]), (7.0, 1.0));
    let p = x.row(5);
    let z: Vec<f64> = (0..4).map(|j| (p[j] - st.mean[j]) / st.scale[j]).collect();
    assert_eq!(s.log_pdf(p).unwrap(), s.gmm().log_pdf(&z).unwrap());
    assert_eq!(s.feature_names(), names(4).as_slice());
    let e = s.log_pdf(&[1.0, 2.0]).unwrap_err();
    assert!(e.to_string().contains("APPROACH"), "{e}");
}

#[test]
fn bic_picks_the_number_of_clusters() {
    // Three round, well separated clusters in 2D.
    let centres = [[0.0, 0.0], [10.0, 0.0], [5.0, 8.0]];
    let v: Vec<f64> = normal_rows(600, 2, 8)
        .into_vec()
        .chunks_exact(2)
        .enumerate()
        .flat_map(|(i, r)| [centres[i % 3][0] + r[0], centres[i % 3][1] + r[1]])
        .collect();
    let x = Rows::from_vec(v, 2).unwrap();
    let s = SkillModel::fit_by_bic("A", names(2), &x, 1..=5, &GmmConfig::new(1).n_init(3)).unwrap();
    assert_eq!(s.gmm().n_components(), 3);
}

#[test]
fn library_round_trip_gives_identical_likelihoods() {
    let x = demo_rows();
    let mut lib = SkillLibrary::new();
    for (a, k) in [("APPROACH", 1), ("PASS", 2), ("EXIT", 3)] {
        lib.insert(SkillModel::fit(a, names(4), &x, &GmmConfig::new(k)).unwrap())
            .unwrap();
    }
    let dir = std::env::temp_dir().join(format!("skillplan-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("skills.json");
    lib.save(&path).unwrap();
    let back = SkillLibrary::load(&path).unwrap();
    assert_eq!(lib, back);
    for a in ["APPROACH", "PASS", "EXIT"] {
        let (p, q) = (lib.get(a).unwrap(), back.get(a).unwrap());
        let (sp, sq) = (p.score_samples(&x).unwrap(), q.score_samples(&x).unwrap());
        assert!(sp.iter().zip(&sq).all(|(u, v)| u.to_bits() == v.to_bits()));
    }
    assert!(
        lib.insert(SkillModel::fit("PASS", names(4), &x, &GmmConfig::new(1)).unwrap())
            .is_err()
    );
    let e = lib.get("DONE").unwrap_err();
    assert!(e.to_string().contains("APPROACH, PASS, EXIT"), "{e}");

    // Damaged files: cut short, wrong version, wrong format, a bad model inside.
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    let e = SkillLibrary::load(&path).unwrap_err();
    assert!(matches!(e, Error::Parse { line, .. } if line > 1), "{e}");
    assert!(e.to_string().contains("skills.json"), "{e}");
    let bumped = text.replacen("\"version\": 1", "\"version\": 99", 1);
    let e = SkillLibrary::from_json_str(&bumped).unwrap_err();
    assert!(e.to_string().contains("version 99"), "{e}");
    let other = text.replacen("skillplan.skill-library", "something-else", 1);
    assert!(
        SkillLibrary::from_json_str(&other)
            .unwrap_err()
            .to_string()
            .contains("not a skill library")
    );
    let broken = text.replacen("\"weights\": [\n", "\"weights\": [\n 5.0,\n", 1);
    let e = SkillLibrary::from_json_str(&broken).unwrap_err();
    assert!(e.to_string().contains("skills[0]"), "{e}");
    let e = SkillLibrary::load(dir.join("missing.json")).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("missing.json"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn segments_follow_rules_in_order_and_drop_short_runs() {
    let preds = ["in_gate", "has_prev", "remaining", "past_edge"];
    let seg = Segmenter::new(
        &preds,
        vec![
            Rule::new("DONE").when("past_edge", true),
            Rule::new("PASS").when("in_gate", true),
            Rule::new("APPROACH")
                .when("has_prev", false)
                .when("remaining", true),
            Rule::new("CONNECT")
                .when("has_prev", true)
                .when("remaining", true),
            Rule::new("EXIT").when("remaining", false),
        ],
        2,
    )
    .unwrap();
    let (f, t) = (false, true);
    let steps = [
        [f, f, t, f],
        [f, f, t, f],
        [f, f, t, f], // APPROACH
        [t, f, t, f],
        [t, f, t, f], // PASS
        [f, t, t, f],
        [f, t, t, f], // CONNECT
        [t, t, t, f], // PASS, one step: dropped
        [f, t, f, f],
        [f, t, f, f], // EXIT
        [f, t, f, t],
        [f, t, f, t],
        [f, t, f, t], // DONE
    ];
    let table = PredicateTable::from_rows(4, &steps.concat()).unwrap();
    let got: Vec<(String, usize, usize)> = seg
        .segment(&table)
        .unwrap()
        .into_iter()
        .map(|s| (s.label, s.start, s.end))
        .collect();
    let want = [
        ("APPROACH", 0, 3),
        ("PASS", 3, 5),
        ("CONNECT", 5, 7),
        ("EXIT", 8, 10),
        ("DONE", 10, 13),
    ];
    assert_eq!(got, want.map(|(a, b, c)| (a.to_string(), b, c)));
    let e = Segmenter::new(&preds, vec![Rule::new("X").when("in_tissue", true)], 1).unwrap_err();
    assert!(e.to_string().contains("in_tissue"), "{e}");
    assert!(
        seg.segment(&PredicateTable::from_rows(3, &[f; 6]).unwrap())
            .is_err()
    );
}
