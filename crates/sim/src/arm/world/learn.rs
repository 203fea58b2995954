//! Learning from recordings: a skill model per skill of the chain, and where each skill's
//! search starts (where its demonstrated segments ended, in the frame of its object).

use nalgebra::{Isometry3, Matrix3, Quaternion, UnitQuaternion, Vector3, Vector4};
use skillplan_core::gmm::{GmmConfig, Rows};
use skillplan_core::skill::{SkillLibrary, SkillModel};

use super::{Recording, SkillModelSpec, TaskModel};
use crate::arm::skills::LearnConfig;
use crate::arm::spec::Feature;
use crate::error::{Error, Result};

/// The smallest spread a skill model gives each kind of feature: a planning step in time
/// (s), the gripper command as it is, 1 mm in position and distance, 0.002 in a quaternion
/// component, 5 mm/s in speed (a demonstrator holding still must not make every plan cost
/// 1e18).
pub fn feature_resolution(f: &Feature) -> Vec<f64> {
    match f {
        Feature::Time => vec![0.05],
        Feature::Gripper => vec![0.0],
        Feature::Speed => vec![0.005],
        Feature::EndIn(_) | Feature::HeldIn(_) => {
            vec![0.001, 0.001, 0.001, 0.001, 0.002, 0.002, 0.002, 0.002]
        }
    }
}

fn no_steps(skill: &str) -> Error {
    Error::Invalid {
        field: "demonstrations",
        reason: format!("no step of {skill} in the demonstrations"),
    }
}

/// The features of every step of a segment `[start, end)` of a recording, row-major.
pub fn segment_features(
    model: &TaskModel,
    skill: &SkillModelSpec,
    rec: &Recording,
    start: usize,
    end: usize,
) -> Vec<f64> {
    let mut out = Vec::with_capacity((end - start) * skill.features.len());
    let t0 = rec.time[start];
    for i in start..end {
        model.step_features(
            skill,
            rec.time[i] - t0,
            rec.speed(i),
            &rec.view(i),
            &mut out,
        );
    }
    out
}

/// One skill model per skill of the chain, from the segments of `recordings` (the user's
/// labels where given), each feature's spread floored at [`feature_resolution`]. Errors: no
/// recordings, a skill of the chain without any step.
pub fn learn(
    model: &TaskModel,
    recordings: &[Recording],
    cfg: &LearnConfig,
) -> Result<SkillLibrary> {
    if recordings.is_empty() {
        return Err(Error::Invalid {
            field: "demonstrations",
            reason: "none given".into(),
        });
    }
    let chain = &model.spec().task.chain;
    let mut data: Vec<Vec<f64>> = vec![Vec::new(); chain.len()];
    for rec in recordings {
        for (label, start, end) in rec.segments(model, cfg.min_len)? {
            if let Some(k) = chain.iter().position(|c| *c == label) {
                let skill = model.skill(&label)?;
                data[k].extend(segment_features(model, skill, rec, start, end));
            }
        }
    }
    let mut lib = SkillLibrary::new();
    for (k, name) in chain.iter().enumerate() {
        if lib.get(name).is_ok() {
            continue;
        }
        let skill = model.skill(name)?;
        let v = std::mem::take(&mut data[k]);
        if v.is_empty() {
            return Err(no_steps(name));
        }
        let x = Rows::from_vec(v, skill.features.len())?;
        let floor: Vec<f64> = skill
            .features
            .features()
            .iter()
            .flat_map(feature_resolution)
            .collect();
        let gmm = GmmConfig::new(cfg.n_components.min(x.n_rows()))
            .n_init(cfg.n_init)
            .reg_covar(cfg.reg_covar)
            .seed(cfg.seed);
        lib.insert(SkillModel::fit_with_floor(
            name,
            skill.features.names().to_vec(),
            &x,
            &floor,
            &gmm,
        )?)?;
    }
    Ok(lib)
}

/// Where a skill's search starts, learned from its demonstrated segments (see
/// [`learn_starts`]).
#[derive(Clone, Debug, PartialEq)]
pub struct SkillStart {
    /// The skill.
    pub skill: String,
    /// Where the segments ended: the measured frame (the end frame, or the held object's
    /// grasp frame for a skill that carries one) in the canonical frame of the skill's
    /// object (the mean position and the mean rotation).
    pub end: Isometry3<f64>,
    /// Spread of the end: the standard deviation of the position (m) and of the rotation
    /// vector about the mean (rad), along the object frame's axes.
    pub end_std: [f64; 6],
    /// For each waypoint before the last: the mean and standard deviation (m, base frame)
    /// of the position's deviation from the straight line between the segment's start and
    /// end, at that waypoint's share of the segment's time.
    pub via: Vec<([f64; 3], [f64; 3])>,
    /// Mean and standard deviation of the segments' durations (s).
    pub duration: (f64, f64),
    /// Number of segments.
    pub count: usize,
}

/// The learned start of every skill of a chain.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnedStarts {
    /// One per skill, in chain order.
    pub skills: Vec<SkillStart>,
}

/// The frame a skill's start is about: the end frame, or for a skill that carries an
/// object the grasp of it nearest the end frame (rigid with the object).
fn measured(
    model: &TaskModel,
    skill: &SkillModelSpec,
    ee: &Isometry3<f64>,
    objects: &[Isometry3<f64>],
) -> Isometry3<f64> {
    match skill.holds {
        Some(h) => {
            model.objects()[h]
                .frames
                .nearest_grasp(&objects[h], ee, model.gripper_symmetry())
        }
        None => *ee,
    }
}

fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

fn mean_rotation(qs: &[UnitQuaternion<f64>]) -> UnitQuaternion<f64> {
    let mut acc = Vector4::zeros();
    for q in qs {
        let c = q.coords;
        acc += if acc.dot(&c) < 0.0 { -c } else { c };
    }
    UnitQuaternion::from_quaternion(Quaternion::from(acc))
}

/// Where each skill of the chain starts its search, from the demonstrations alone: for
/// every segment of the skill, the measured frame at its last step in the canonical frame
/// of the skill's object (the symmetry group picks the equivalent frame nearest the
/// measured one), the deviations of its path from the straight line at the waypoints'
/// shares of its time, and its duration. Errors: a skill of the chain without a segment.
pub fn learn_starts(
    model: &TaskModel,
    recordings: &[Recording],
    min_len: usize,
) -> Result<LearnedStarts> {
    let chain = &model.spec().task.chain;
    let sym = model.gripper_symmetry();
    let mut skills = Vec::with_capacity(chain.len());
    let mut segments: Vec<Vec<(usize, usize, usize)>> = vec![Vec::new(); chain.len()];
    for (r, rec) in recordings.iter().enumerate() {
        for (label, start, end) in rec.segments(model, min_len)? {
            if let Some(k) = chain.iter().position(|c| *c == label) {
                segments[k].push((r, start, end));
            }
        }
    }
    for (k, name) in chain.iter().enumerate() {
        let skill = model.skill(name)?;
        let segs = &segments[k];
        if segs.is_empty() {
            return Err(no_steps(name));
        }
        let w = skill.spec.waypoints;
        let mut ends_p: Vec<Vector3<f64>> = Vec::new();
        let mut ends_q: Vec<UnitQuaternion<f64>> = Vec::new();
        let mut via: Vec<Vec<Vector3<f64>>> = vec![Vec::new(); w.saturating_sub(1)];
        let mut durations = Vec::new();
        for &(r, start, end) in segs {
            let rec = &recordings[r];
            let last = end - 1;
            let m = measured(model, skill, &rec.ee[last], &rec.objects[last]);
            let o = skill.object;
            let (f, e) = model.objects()[o]
                .frames
                .canonical(&rec.objects[last][o], &m, sym);
            let rel = f.inverse() * e;
            ends_p.push(rel.translation.vector);
            ends_q.push(rel.rotation);
            let m0 = measured(model, skill, &rec.ee[start], &rec.objects[start]);
            let (t0, t1) = (rec.time[start], rec.time[last]);
            durations.push(t1 - t0);
            for (j, v) in via.iter_mut().enumerate() {
                let s = (j + 1) as f64 / w as f64;
                let t = t0 + s * (t1 - t0);
                let i = (start..=last)
                    .min_by(|&a, &b| (rec.time[a] - t).abs().total_cmp(&(rec.time[b] - t).abs()))
                    .expect("a segment has steps");
                let mi = measured(model, skill, &rec.ee[i], &rec.objects[i]);
                let line = m0.translation.vector.lerp(&m.translation.vector, s);
                v.push(mi.translation.vector - line);
            }
        }
        let mean_q = mean_rotation(&ends_q);
        let mut end_std = [0.0; 6];
        for a in 0..3 {
            end_std[a] = mean_std(&ends_p.iter().map(|p| p[a]).collect::<Vec<_>>()).1;
            end_std[3 + a] = mean_std(
                &ends_q
                    .iter()
                    .map(|q| (mean_q.inverse() * q).scaled_axis()[a])
                    .collect::<Vec<_>>(),
            )
            .1;
        }
        let mean_p = ends_p.iter().sum::<Vector3<f64>>() / ends_p.len() as f64;
        let via = via
            .iter()
            .map(|devs| {
                let mut mean = [0.0; 3];
                let mut std = [0.0; 3];
                for a in 0..3 {
                    let (m, s) = mean_std(&devs.iter().map(|d| d[a]).collect::<Vec<_>>());
                    mean[a] = m;
                    std[a] = s;
                }
                (mean, std)
            })
            .collect();
        skills.push(SkillStart {
            skill: name.clone(),
            end: Isometry3::from_parts(mean_p.into(), mean_q),
            end_std,
            via,
            duration: mean_std(&durations),
            count: segs.len(),
        });
    }
    Ok(LearnedStarts { skills })
}

/// A skill's start distribution in a scene: each waypoint's mean pose of the end frame,
/// with the covariance of its position and of its rotation vector (base frame), and each
/// segment's mean duration and its standard deviation.
#[derive(Clone, Debug, PartialEq)]
pub struct StartDistribution {
    /// `(mean pose, position covariance, rotation covariance)` per waypoint.
    pub waypoints: Vec<(Isometry3<f64>, Matrix3<f64>, Matrix3<f64>)>,
    /// `(mean, standard deviation)` of each segment's duration (s).
    pub durations: Vec<(f64, f64)>,
}

/// The smallest spreads a learned start gives: 2 mm and 0.01 rad at the end, 1 cm and
/// 0.02 rad at a via waypoint, 0.05 s in a duration (four demonstrations may agree closer
/// than the planner can act).
pub const START_FLOOR: [f64; 5] = [0.002, 0.01, 0.01, 0.02, 0.05];

impl LearnedStarts {
    /// The learned start of `skill`.
    pub fn get(&self, skill: &str) -> Option<&SkillStart> {
        self.skills.iter().find(|s| s.skill == skill)
    }

    /// `skill`'s start distribution in a new scene, from the end frame at `ee` with the
    /// objects at `objects` and `held` in the hand: the demonstrated end mapped through the
    /// canonical frame of the skill's object nearest the measured frame now (for a skill
    /// that carries an object, its end frame follows from the grasp it has now), the via
    /// waypoints on the straight line there plus their demonstrated deviations, with the
    /// demonstrations' spreads floored at [`START_FLOOR`].
    pub fn map(
        &self,
        model: &TaskModel,
        skill: &str,
        ee: &Isometry3<f64>,
        objects: &[Isometry3<f64>],
    ) -> Result<StartDistribution> {
        let start = self.get(skill).ok_or_else(|| Error::Invalid {
            field: "skill",
            reason: format!("no learned start for {skill}"),
        })?;
        let s = model.skill(skill)?;
        let sym = model.gripper_symmetry();
        let m0 = measured(model, s, ee, objects);
        let (f, e0) = model.objects()[s.object]
            .frames
            .canonical(&objects[s.object], &m0, sym);
        // e0 = m0 * g for the gripper turn g the canonical frame chose; undo it at the end.
        let g = m0.inverse() * e0;
        let m_end = f * start.end * g.inverse();
        let ee_end = m_end * (ee.inverse() * m0).inverse();
        let floor = |v: f64, f: f64| v.max(f).powi(2);
        let r = f.rotation.to_rotation_matrix();
        let obj_cov = |stds: &[f64], fl: f64| {
            let d = Matrix3::from_diagonal(&Vector3::new(
                floor(stds[0], fl),
                floor(stds[1], fl),
                floor(stds[2], fl),
            ));
            r.matrix() * d * r.matrix().transpose()
        };
        let end_pos = obj_cov(&start.end_std[..3], START_FLOOR[0]);
        let end_rot = obj_cov(&start.end_std[3..], START_FLOOR[1]);
        let w = s.spec.waypoints;
        let mut waypoints = Vec::with_capacity(w);
        for k in 1..=w {
            let share = k as f64 / w as f64;
            let mut pose = ee.lerp_slerp(&ee_end, share);
            if k < w {
                let (mean, std) = start.via[k - 1];
                pose.translation.vector += Vector3::from(mean);
                let dev = Matrix3::from_diagonal(&Vector3::new(
                    floor(std[0], START_FLOOR[2]),
                    floor(std[1], START_FLOOR[2]),
                    floor(std[2], START_FLOOR[2]),
                ));
                let rot = Matrix3::from_diagonal_element(START_FLOOR[3].powi(2));
                waypoints.push((
                    pose,
                    end_pos * share * share + dev,
                    end_rot * share * share + rot,
                ));
            } else {
                waypoints.push((pose, end_pos, end_rot));
            }
        }
        let (mean, std) = start.duration;
        let per = (mean / w as f64, (std / w as f64).max(START_FLOOR[4]));
        Ok(StartDistribution {
            waypoints,
            durations: vec![per; w],
        })
    }
}
