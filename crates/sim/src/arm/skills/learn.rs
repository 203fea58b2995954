//! Segmentation of demonstrations by their predicates, the features of a segment, and
//! learning a skill library from them.

use skillplan_core::gmm::{GmmConfig, Rows};
use skillplan_core::segment::PredicateTable;
use skillplan_core::skill::{SkillLibrary, SkillModel};

use super::demo::Demonstration;
use super::frames::push_features;
use super::task::{ArmSkill, N_FEATURES, PREDICATES};
use crate::error::{Error, Result};

/// A labelled run of a demonstration's steps.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoSegment {
    /// The skill.
    pub skill: ArmSkill,
    /// First step (inclusive).
    pub start: usize,
    /// Last step (exclusive).
    pub end: usize,
}

/// Splits a demonstration by its predicates (module doc); runs shorter than `min_len`
/// steps are dropped.
pub fn segment(demo: &Demonstration, min_len: usize) -> Result<Vec<DemoSegment>> {
    let seg = demo.task.segmenter(min_len)?;
    let values: Vec<bool> = demo
        .steps
        .iter()
        .flat_map(|s| s.predicates.values())
        .collect();
    let table = PredicateTable::from_rows(PREDICATES.len(), &values)?;
    // Several rules give the same label: merge touching runs of one skill.
    let mut out: Vec<DemoSegment> = Vec::new();
    for s in seg.segment(&table)? {
        let skill = ArmSkill::from_name(&s.label).expect("rules use skill names");
        match out.last_mut() {
            Some(last) if last.skill == skill && last.end == s.start => last.end = s.end,
            _ => out.push(DemoSegment {
                skill,
                start: s.start,
                end: s.end,
            }),
        }
    }
    Ok(out)
}

/// Features of every step of a segment, row-major (`N_FEATURES` columns).
pub fn segment_features(demo: &Demonstration, seg: &DemoSegment) -> Vec<f64> {
    let mut out = Vec::with_capacity((seg.end - seg.start) * N_FEATURES);
    let t0 = demo.steps[seg.start].time;
    for i in seg.start..seg.end {
        let s = &demo.steps[i];
        let prev = &demo.steps[i.saturating_sub(1)];
        let dt = s.time - prev.time;
        let speed = if dt > 0.0 {
            (s.ee.translation.vector - prev.ee.translation.vector).norm() / dt
        } else {
            0.0
        };
        push_features(
            demo.task,
            seg.skill,
            s.time - t0,
            s.gripper,
            &s.ee,
            speed,
            &s.objects,
            &mut out,
        );
    }
    out
}

/// Options of [`learn`].
#[derive(Clone, Debug, PartialEq)]
pub struct LearnConfig {
    /// Components per skill.
    pub n_components: usize,
    /// EM restarts.
    pub n_init: usize,
    /// Covariance floor (standardised units).
    pub reg_covar: f64,
    /// Shortest segment kept (steps).
    pub min_len: usize,
    /// Seed of EM.
    pub seed: u64,
    /// Smallest standardiser scale per feature ([`FEATURE_RESOLUTION`] by default).
    pub resolution: [f64; N_FEATURES],
}

/// The resolution of each arm feature, the smallest spread a skill model gives it: a
/// planning step in time (s), the gripper command as it is, 2 mm in position, 0.01 in a
/// quaternion component (about 1 degree), 1 cm/s in speed. The demonstrator holds still
/// while the gripper opens and its hand is exactly where the IK put it, so without a floor
/// RELEASE's spreads are micrometres and every plan costs 1e18.
pub const FEATURE_RESOLUTION: [f64; N_FEATURES] = [
    0.05, 0.0, 0.001, 0.001, 0.001, 0.001, 0.002, 0.002, 0.002, 0.002, 0.005,
];

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            n_components: 3,
            n_init: 2,
            reg_covar: 1e-3,
            min_len: 3,
            seed: 0,
            resolution: FEATURE_RESOLUTION,
        }
    }
}

/// One skill model per skill of the demonstrations' task. Errors: demonstrations of
/// different tasks, or a skill without any step.
pub fn learn(demos: &[Demonstration], cfg: &LearnConfig) -> Result<SkillLibrary> {
    let task = demos.first().map(|d| d.task).ok_or(Error::Invalid {
        field: "demonstrations",
        reason: "none given".into(),
    })?;
    let mut data: Vec<Vec<f64>> = vec![Vec::new(); ArmSkill::ALL.len()];
    for d in demos {
        if d.task != task {
            return Err(Error::Invalid {
                field: "demonstrations",
                reason: "demonstrations of different tasks".into(),
            });
        }
        for s in segment(d, cfg.min_len)? {
            data[s.skill as usize].extend(segment_features(d, &s));
        }
    }
    let mut lib = SkillLibrary::new();
    for &skill in task.skills() {
        let v = std::mem::take(&mut data[skill as usize]);
        if v.is_empty() {
            return Err(Error::Invalid {
                field: "demonstrations",
                reason: format!("no step of {} in the demonstrations", skill.name()),
            });
        }
        let x = Rows::from_vec(v, N_FEATURES)?;
        let gmm = GmmConfig::new(cfg.n_components.min(x.n_rows()))
            .n_init(cfg.n_init)
            .reg_covar(cfg.reg_covar)
            .seed(cfg.seed);
        lib.insert(SkillModel::fit_with_floor(
            skill.name(),
            skill.feature_names(task),
            &x,
            &cfg.resolution,
            &gmm,
        )?)?;
    }
    Ok(lib)
}
