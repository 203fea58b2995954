//! Learning from recordings: a skill model per skill of the chain, and where each skill's
//! search starts (where its demonstrated segments ended, in the frame of its object).

use nalgebra::{Isometry3, Matrix3, Quaternion, UnitQuaternion, Vector3, Vector4};
use skillplan_core::gmm::{GmmConfig, Rows};
use skillplan_core::skill::{SkillLibrary, SkillModel};

use super::{Recording, SkillModelSpec, TaskModel};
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

/// Settings of [`learn`].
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
}

impl Default for LearnConfig {
    fn default() -> Self {
        LearnConfig {
            n_components: 3,
            n_init: 2,
            reg_covar: 1e-3,
            min_len: 3,
            seed: 0,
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
    /// For each waypoint before the last: where the measured frame was at that waypoint's
    /// share of the segment's time, in the frame in which the demonstrations agree more
    /// ([`Via`]), with the mean and standard deviation (m) along that frame's axes.
    pub via: Vec<(Via, [f64; 3], [f64; 3])>,
    /// Mean and standard deviation of the segments' durations (s).
    pub duration: (f64, f64),
    /// The shortest segment (s).
    pub shortest: f64,
    /// The demonstrations' mean pace: the measured frame's straight-line distance (m/s) and
    /// turn (rad/s) from start to end over the segment's duration.
    pub pace: [f64; 2],
    /// Number of segments.
    pub count: usize,
}

/// How a via waypoint is learned: whichever of these predicts each demonstration's via
/// best from the other demonstrations (leave one out; a descent onto an object agrees in
/// the object's frame, a lift from wherever the object lay as a deviation from the line).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Via {
    /// The deviation (m, base frame) from the straight line between the segment's start and
    /// end, at the waypoint's share of the way.
    Line,
    /// The position (m) in the canonical frame of the skill's object (chosen at the end).
    Object,
    /// The progress along the straight line (`progress` of its length, with its standard
    /// deviation) and the deviation from it in units of its length (base frame): a path of
    /// the same shape, scaled to the line the skill has in a new scene.
    Scaled {
        /// Share of the line.
        progress: f64,
        /// Its standard deviation.
        progress_std: f64,
    },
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
        // Per via waypoint and segment: the start, the end and the via (measured frame,
        // base frame) and the object's canonical frame at the end.
        let mut samples: Vec<Vec<ViaSample>> = vec![Vec::new(); w.saturating_sub(1)];
        let mut durations = Vec::new();
        let mut paces = Vec::new();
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
            if t1 > t0 {
                paces.push([
                    (m.translation.vector - m0.translation.vector).norm() / (t1 - t0),
                    m.rotation.angle_to(&m0.rotation) / (t1 - t0),
                ]);
            }
            for (j, v) in samples.iter_mut().enumerate() {
                let s = (j + 1) as f64 / w as f64;
                let t = t0 + s * (t1 - t0);
                let i = (start..=last)
                    .min_by(|&a, &b| (rec.time[a] - t).abs().total_cmp(&(rec.time[b] - t).abs()))
                    .expect("a segment has steps");
                let mi = measured(model, skill, &rec.ee[i], &rec.objects[i]);
                v.push(ViaSample {
                    share: s,
                    start: m0.translation.vector,
                    end: m.translation.vector,
                    via: mi.translation.vector,
                    frame: f,
                });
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
        let via = samples.iter().map(|v| learn_via(v)).collect();
        skills.push(SkillStart {
            skill: name.clone(),
            end: Isometry3::from_parts(mean_p.into(), mean_q),
            end_std,
            via,
            duration: mean_std(&durations),
            shortest: durations.iter().copied().fold(f64::INFINITY, f64::min),
            pace: [0, 1]
                .map(|a| paces.iter().map(|p| p[a]).sum::<f64>() / paces.len().max(1) as f64),
            count: segs.len(),
        });
    }
    Ok(LearnedStarts { skills })
}

/// One demonstrated via waypoint: its share of the segment's time, the measured frame's
/// positions at the start, at the end and there, and the object's frame at the end.
#[derive(Clone, Copy, Debug)]
struct ViaSample {
    share: f64,
    start: Vector3<f64>,
    end: Vector3<f64>,
    via: Vector3<f64>,
    frame: Isometry3<f64>,
}

/// The coordinates of a via under a representation (`None` where it is undefined: a
/// scaled via on a line shorter than a centimetre).
fn via_coords(kind: Via, s: &ViaSample) -> Option<[f64; 4]> {
    let d = s.end - s.start;
    match kind {
        Via::Line => {
            let v = s.via - s.start.lerp(&s.end, s.share);
            Some([v.x, v.y, v.z, 0.0])
        }
        Via::Object => {
            let v = s.frame.inverse() * nalgebra::Point3::from(s.via);
            Some([v.x, v.y, v.z, 0.0])
        }
        Via::Scaled { .. } => {
            let len = d.norm();
            if len < 0.01 {
                return None;
            }
            let v = s.via - s.start;
            let progress = v.dot(&d) / (len * len);
            let perp = (v - d * progress) / len;
            Some([perp.x, perp.y, perp.z, progress])
        }
    }
}

/// The via position a representation's mean coordinates give for a segment from `start`
/// to `end` with the object's frame at `frame` (base frame).
fn via_position(
    kind: Via,
    c: &[f64; 4],
    share: f64,
    start: &Vector3<f64>,
    end: &Vector3<f64>,
    frame: &Isometry3<f64>,
) -> Vector3<f64> {
    let v = Vector3::new(c[0], c[1], c[2]);
    match kind {
        Via::Line => start.lerp(end, share) + v,
        Via::Object => (frame * nalgebra::Point3::from(v)).coords,
        Via::Scaled { .. } => {
            let d = end - start;
            start + d * c[3] + v * d.norm()
        }
    }
}

/// Mean and standard deviation of each coordinate.
fn coord_stats(cs: &[[f64; 4]]) -> ([f64; 4], [f64; 4]) {
    let mut mean = [0.0; 4];
    let mut std = [0.0; 4];
    for a in 0..4 {
        (mean[a], std[a]) = mean_std(&cs.iter().map(|c| c[a]).collect::<Vec<_>>());
    }
    (mean, std)
}

/// The representation of a via waypoint that predicts each demonstration's via best from the
/// others (mean distance, leave one out; with one demonstration, the line), with its mean
/// and standard deviation.
fn learn_via(samples: &[ViaSample]) -> (Via, [f64; 3], [f64; 3]) {
    let kinds = [
        Via::Line,
        Via::Object,
        Via::Scaled {
            progress: 0.0,
            progress_std: 0.0,
        },
    ];
    let mut best: Option<(f64, Via)> = None;
    for kind in kinds {
        let Some(cs) = samples
            .iter()
            .map(|s| via_coords(kind, s))
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let n = cs.len();
        let err = if n < 2 {
            if kind == Via::Line {
                0.0
            } else {
                f64::INFINITY
            }
        } else {
            (0..n)
                .map(|i| {
                    let others: Vec<[f64; 4]> = (0..n).filter(|&j| j != i).map(|j| cs[j]).collect();
                    let (m, _) = coord_stats(&others);
                    let s = &samples[i];
                    (via_position(kind, &m, s.share, &s.start, &s.end, &s.frame) - s.via).norm()
                })
                .sum::<f64>()
                / n as f64
        };
        if best.is_none_or(|(b, _)| err < b) {
            best = Some((err, kind));
        }
    }
    let kind = best.map(|(_, k)| k).unwrap_or(Via::Line);
    let cs: Vec<[f64; 4]> = samples.iter().filter_map(|s| via_coords(kind, s)).collect();
    let (m, sd) = coord_stats(&cs);
    let kind = match kind {
        Via::Scaled { .. } => Via::Scaled {
            progress: m[3],
            progress_std: sd[3],
        },
        k => k,
    };
    (kind, [m[0], m[1], m[2]], [sd[0], sd[1], sd[2]])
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

/// The smallest spreads a learned start gives: at the end the skill models' own resolution
/// (1 mm, and 0.004 rad for 0.002 in a quaternion component), 1 cm and 0.02 rad at a via
/// waypoint, 0.05 s in a duration (four demonstrations may agree closer than the planner
/// can act).
pub const START_FLOOR: [f64; 5] = [0.001, 0.004, 0.01, 0.02, 0.05];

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
        Ok(self
            .map_ranked(model, skill, ee, objects, 0)?
            .expect("the nearest frame exists"))
    }

    /// [`LearnedStarts::map`] through the `rank`-th nearest equivalent frame of the skill's
    /// object (0: the nearest; `None` past the last): where a fallback starts when the
    /// nearest frame leaves no feasible motion (a cube's face on the robot's side).
    pub fn map_ranked(
        &self,
        model: &TaskModel,
        skill: &str,
        ee: &Isometry3<f64>,
        objects: &[Isometry3<f64>],
        rank: usize,
    ) -> Result<Option<StartDistribution>> {
        let start = self.get(skill).ok_or_else(|| Error::Invalid {
            field: "skill",
            reason: format!("no learned start for {skill}"),
        })?;
        let s = model.skill(skill)?;
        let sym = model.gripper_symmetry();
        let m0 = measured(model, s, ee, objects);
        let Some((f, e0)) =
            model.objects()[s.object]
                .frames
                .ranked(&objects[s.object], &m0, sym, rank)
        else {
            return Ok(None);
        };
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
        let hold = ee.inverse() * m0; // the measured frame in the end frame, rigid
        let m_start = m0;
        for k in 1..=w {
            let share = k as f64 / w as f64;
            let pose;
            if k < w {
                let (kind, mean, std) = start.via[k - 1];
                let (p_start, p_end) = (m_start.translation.vector, m_end.translation.vector);
                let c = match kind {
                    Via::Scaled { progress, .. } => [mean[0], mean[1], mean[2], progress],
                    _ => [mean[0], mean[1], mean[2], 0.0],
                };
                // The measured frame there, turned as on the way from its start to its end;
                // the end frame follows rigidly.
                let m = nalgebra::Isometry3::from_parts(
                    via_position(kind, &c, share, &p_start, &p_end, &f).into(),
                    m_start.rotation.slerp(&m_end.rotation, share),
                );
                pose = m * hold.inverse();
                let len = (p_end - p_start).norm();
                let (axes, unit) = match kind {
                    Via::Object => (*r.matrix(), 1.0),
                    Via::Line => (Matrix3::identity(), 1.0),
                    Via::Scaled { .. } => (Matrix3::identity(), len),
                };
                let std = [std[0] * unit, std[1] * unit, std[2] * unit];
                let dev =
                    axes * Matrix3::from_diagonal(&Vector3::new(
                        floor(std[0], START_FLOOR[2]),
                        floor(std[1], START_FLOOR[2]),
                        floor(std[2], START_FLOOR[2]),
                    )) * axes.transpose();
                let rot = Matrix3::from_diagonal_element(START_FLOOR[3].powi(2));
                let pos_cov = match kind {
                    Via::Line => end_pos * share * share + dev,
                    Via::Object => dev,
                    Via::Scaled {
                        progress,
                        progress_std,
                    } => {
                        let d = (p_end - p_start).normalize();
                        end_pos * progress * progress
                            + dev
                            + d * d.transpose() * (progress_std * len).powi(2)
                    }
                };
                let rot_cov = end_rot * share * share + rot;
                waypoints.push((pose, pos_cov, rot_cov));
            } else {
                waypoints.push((ee_end, end_pos, end_rot));
            }
        }
        // As long as the demonstrations took for this far and this much turn at their pace,
        // and no shorter than their shortest.
        let (d, a) = (
            (m_end.translation.vector - m0.translation.vector).norm(),
            m_end.rotation.angle_to(&m0.rotation),
        );
        let mut total = start.shortest;
        for (need, pace) in [(d, start.pace[0]), (a, start.pace[1])] {
            if pace > 0.0 {
                total = total.max(need / pace);
            }
        }
        let per = (
            total / w as f64,
            (start.duration.1 / w as f64).max(START_FLOOR[4]),
        );
        Ok(Some(StartDistribution {
            waypoints,
            durations: vec![per; w],
        }))
    }
}
