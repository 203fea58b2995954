//! Needle Master trials and plans as MCAP logs.
//!
//! Topics (frame `map`: x right, y **up**, metres at [`M_PER_PX`] = 1 mm per screen
//! pixel, so a 1920x1080 level is 1.92 m x 1.08 m in Foxglove's 3D panel):
//!
//! | topic | type | what |
//! |---|---|---|
//! | `/needle/level` | `std_msgs/msg/String` | the level file's text (latched) |
//! | `/needle/step` | `skillplan_msgs/msg/NeedleStep` | each trial row, its exact f64 values |
//! | `/tf` | `tf2_msgs/msg/TFMessage` | `map -> needle_tip` each step (yaw = pi - w) |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` | `map -> gate_<i>` (centre, crossing direction), `map -> surface_<j>` (centroid) |
//! | `/scene` | `visualization_msgs/msg/MarkerArray` | screen border, tissue and deep tissue (filled TRIANGLE_LIST and outline), gates coloured by status, their bars; again whenever a status changes |
//! | `/needle/path` | `visualization_msgs/msg/Marker` | the tip's trajectory so far (LINE_STRIP) |
//! | `/skill` | `std_msgs/msg/String` | the active action |
//! | `/features` | `skillplan_msgs/msg/Features` | the step's features under the active action |
//! | `/planner/iteration` | `skillplan_msgs/msg/PlannerIteration` | plans only: per action and CEM iteration, cost, mean, rejections |
//! | `/planner/samples` | `skillplan_msgs/msg/PlannerSamples` | plans only, with sample recording: every sample |
//!
//! Log times: a row at `t_ms` is logged at `t_ms` milliseconds; the planner's iterations
//! at the first row's time plus 20 ms per iteration counted over the whole plan, so a plot
//! of `/planner/iteration.cost` is the cost curve of every action in turn.
//!
//! Reading back ([`read_trial`]) gives the level and the trial bit for bit;
//! [`load_demonstrations`] reads a data folder of MCAP and CSV demonstrations for learning.
//!
//! This module depends on [`crate::needle`], never the reverse: the needle's folder loader
//! ([`crate::needle::skills::load_demonstrations_with`]) takes the MCAP reader as a callback.

use std::f64::consts::PI;
use std::io::{Seek, Write};
use std::path::Path;

use skillplan_core::cem::IterationTrace;

use super::msgs::{
    Color, Features, Header, Marker, MarkerArray, NeedleStep, PlannerIteration, PlannerSamples,
    StringMsg, TfMessage, Transform, TransformStamped, marker_type,
};
use super::{Damage, Durability, Log, LogWriter};
use crate::error::{Error, Result};
use crate::needle::game::{Game, GateStatus, Medium, Needle, TICK_MS, World};
use crate::needle::level::{Level, wrap_pi};
use crate::needle::plan::PlanResult;
use crate::needle::skills::{Action, FeatureMap, Predicates, StepState, load_demonstrations_with};
use crate::needle::trial::{Trial, TrialRow};

/// Metres per screen pixel in the logs' 3D frames.
pub const M_PER_PX: f64 = 0.001;
/// The world frame.
pub const FRAME: &str = "map";
/// The needle tip's frame.
pub const TIP_FRAME: &str = "needle_tip";

/// Topic of the level text.
pub const LEVEL_TOPIC: &str = "/needle/level";
/// Topic of the trial rows.
pub const STEP_TOPIC: &str = "/needle/step";
/// Topic of the trajectory so far.
pub const PATH_TOPIC: &str = "/needle/path";
/// Topic of the scene markers.
pub const SCENE_TOPIC: &str = "/scene";
/// Topic of the active action.
pub const SKILL_TOPIC: &str = "/skill";
/// Topic of the step features.
pub const FEATURES_TOPIC: &str = "/features";
/// Topic of the planner's iterations.
pub const ITERATION_TOPIC: &str = "/planner/iteration";
/// Topic of the planner's samples.
pub const SAMPLES_TOPIC: &str = "/planner/samples";

/// Gate colours by status: next, untouched (not next), entered, passed, broken.
const GATE_NEXT: Color = [1.0, 0.85, 0.0, 1.0];
const GATE_IDLE: Color = [0.6, 0.6, 0.6, 1.0];
const GATE_ENTERED: Color = [0.0, 0.7, 1.0, 1.0];
const GATE_PASSED: Color = [0.1, 0.8, 0.2, 1.0];
const GATE_BROKEN: Color = [1.0, 0.1, 0.1, 1.0];
const BAR: Color = [0.7, 0.0, 0.0, 1.0];
const TISSUE: Color = [1.0, 0.6, 0.7, 1.0];
const DEEP: Color = [0.45, 0.0, 0.1, 1.0];
const PATH: Color = [0.2, 0.4, 1.0, 1.0];

/// What a write did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WriteStats {
    /// Messages written.
    pub messages: u64,
    /// Trial rows (steps) written.
    pub steps: usize,
    /// Size of the file, bytes.
    pub bytes: u64,
}

fn ns(t_ms: i64) -> u64 {
    (t_ms.max(0) as u64) * 1_000_000
}

fn to_m(level: &Level, p: [f64; 2], z: f64) -> [f64; 3] {
    [p[0] * M_PER_PX, (level.height - p[1]) * M_PER_PX, z]
}

/// The state of the replay at one row, for the markers and features.
struct Replayed {
    gates: Vec<GateStatus>,
    next: Option<usize>,
    medium: Medium,
    action: Action,
}

fn replay(level: &Level, trial: &Trial) -> Vec<Replayed> {
    let world = World::new(level.clone());
    let Some(first) = trial.rows.first() else {
        return Vec::new();
    };
    let mut game = Game::new(
        &world,
        Needle {
            x: first.x,
            y: first.y,
            w: first.w,
        },
    );
    game.update_gates();
    trial
        .rows
        .iter()
        .map(|r| {
            let s = Replayed {
                gates: game.gates.clone(),
                next: game.next_gate(),
                medium: world.medium(game.needle.x, game.needle.y),
                action: Predicates::of(&game).action(),
            };
            game.tick(r.movement, r.rotation);
            s
        })
        .collect()
}

fn closed(level: &Level, pts: &[[f64; 2]], z: f64) -> Vec<[f64; 3]> {
    let mut v: Vec<[f64; 3]> = pts.iter().map(|&p| to_m(level, p, z)).collect();
    if let Some(&f) = v.first() {
        v.push(f);
    }
    v
}

fn marker(t: u64, ns: &str, id: i32, kind: i32, width: f64, color: Color) -> Marker {
    Marker {
        header: Header::new(t, FRAME),
        ns: ns.into(),
        id,
        kind,
        scale: if kind == marker_type::TRIANGLE_LIST {
            [1.0, 1.0, 1.0]
        } else {
            [width, width, width]
        },
        color,
        ..Marker::default()
    }
}

/// The level's markers with gates coloured by `gates` (statuses) and `next`.
pub fn scene_markers(
    level: &Level,
    gates: &[GateStatus],
    next: Option<usize>,
    t_ns: u64,
) -> MarkerArray {
    let mut m = Vec::new();
    let (w, h) = (level.width, level.height);
    let mut border = marker(t_ns, "screen", 0, marker_type::LINE_STRIP, 0.002, GATE_IDLE);
    border.points = closed(level, &[[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]], 0.0);
    m.push(border);
    for (j, s) in level.surfaces.iter().enumerate() {
        let (ns, c) = if s.deep {
            ("deep_tissue", DEEP)
        } else {
            ("tissue", TISSUE)
        };
        let poly = s.screen_polygon(h);
        let mut fill = marker(
            t_ns,
            &format!("{ns}_fill"),
            j as i32,
            marker_type::TRIANGLE_LIST,
            1.0,
            [c[0], c[1], c[2], if s.deep { 0.8 } else { 0.4 }],
        );
        for t in triangulate(&poly) {
            fill.points
                .extend(t.iter().map(|&i| to_m(level, poly[i], -0.001)));
        }
        m.push(fill);
        let mut k = marker(t_ns, ns, j as i32, marker_type::LINE_STRIP, 0.004, c);
        k.points = closed(level, &poly, 0.0);
        m.push(k);
    }
    for (i, g) in level.gates.iter().enumerate() {
        let c = match gates.get(i).copied().unwrap_or_default() {
            GateStatus::Passed => GATE_PASSED,
            GateStatus::Failed => GATE_BROKEN,
            GateStatus::Entered => GATE_ENTERED,
            GateStatus::Untouched if next == Some(i) => GATE_NEXT,
            GateStatus::Untouched => GATE_IDLE,
        };
        let mut k = marker(t_ns, "gates", i as i32, marker_type::LINE_STRIP, 0.003, c);
        k.points = closed(level, &g.corners, 0.001);
        m.push(k);
        let mut bars = marker(
            t_ns,
            "gate_bars",
            i as i32,
            marker_type::TRIANGLE_LIST,
            1.0,
            BAR,
        );
        for q in [&g.top, &g.bottom] {
            for k in [0, 1, 2, 0, 2, 3] {
                bars.points.push(to_m(level, q[k], 0.001));
            }
        }
        m.push(bars);
    }
    MarkerArray { markers: m }
}

/// Triangles `[i, j, k]` (vertex indices) covering a simple polygon, by ear clipping
/// (either orientation; a degenerate rest is left out).
pub fn triangulate(p: &[[f64; 2]]) -> Vec<[usize; 3]> {
    let n = p.len();
    if n < 3 {
        return Vec::new();
    }
    let area2: f64 = (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum();
    let sign = if area2 >= 0.0 { 1.0 } else { -1.0 };
    let cross = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let inside = |q: [f64; 2], a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        sign * cross(a, b, q) >= 0.0 && sign * cross(b, c, q) >= 0.0 && sign * cross(c, a, q) >= 0.0
    };
    let mut idx: Vec<usize> = (0..n).collect();
    let mut out = Vec::with_capacity(n - 2);
    while idx.len() > 3 {
        let m = idx.len();
        let ear = (0..m).find(|&i| {
            let (a, b, c) = (idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]);
            sign * cross(p[a], p[b], p[c]) > 0.0
                && !idx
                    .iter()
                    .any(|&j| j != a && j != b && j != c && inside(p[j], p[a], p[b], p[c]))
        });
        let Some(i) = ear else { break };
        out.push([idx[(i + m - 1) % m], idx[i], idx[(i + 1) % m]]);
        idx.remove(i);
    }
    if idx.len() == 3 && sign * cross(p[idx[0]], p[idx[1]], p[idx[2]]) > 0.0 {
        out.push([idx[0], idx[1], idx[2]]);
    }
    out
}

fn static_frames(level: &Level, t: u64) -> TfMessage {
    let mut transforms = Vec::new();
    for (i, g) in level.gates.iter().enumerate() {
        let c = to_m(level, g.centre(), 0.0);
        // The gate's long axis in y-up coordinates, and the normal across it.
        let along = -g.angle;
        transforms.push(TransformStamped {
            header: Header::new(t, FRAME),
            child_frame_id: format!("gate_{i}"),
            transform: Transform::planar(c[0], c[1], 0.0, along - PI / 2.0),
        });
    }
    for (j, s) in level.surfaces.iter().enumerate() {
        let p = s.screen_polygon(level.height);
        let n = p.len().max(1) as f64;
        let c = p
            .iter()
            .fold([0.0, 0.0], |a, q| [a[0] + q[0] / n, a[1] + q[1] / n]);
        let c = to_m(level, c, 0.0);
        transforms.push(TransformStamped {
            header: Header::new(t, FRAME),
            child_frame_id: format!("surface_{j}"),
            transform: Transform::planar(c[0], c[1], 0.0, 0.0),
        });
    }
    TfMessage { transforms }
}

/// Writes a trial of `level` on `w`: every needle topic of the module's table. `labels`
/// (one action name per row, as a plan reports them) sets `/skill` and the features'
/// action; without it each row's action comes from the predicates of the replayed game,
/// as segmentation labels demonstrations.
pub fn write_trial<W: Write + Seek>(
    w: &mut LogWriter<W>,
    level: &Level,
    trial: &Trial,
    labels: Option<&[String]>,
) -> Result<()> {
    if let Some(l) = labels
        && l.len() != trial.rows.len()
    {
        return Err(Error::Invalid {
            field: "labels",
            reason: format!("{} labels for {} rows", l.len(), trial.rows.len()),
        });
    }
    let t0 = trial.rows.first().map_or(0, |r| ns(r.t_ms));
    let steps = trial.rows.len().to_string();
    w.add_topic::<StringMsg>(LEVEL_TOPIC, Durability::TransientLocal, &[])?;
    w.add_topic::<NeedleStep>(
        STEP_TOPIC,
        Durability::Volatile,
        &[
            ("steps", steps),
            ("screen_px", format!("{}x{}", level.width, level.height)),
            ("m_per_px", format!("{M_PER_PX}")),
        ],
    )?;
    w.add_topic::<TfMessage>("/tf_static", Durability::TransientLocal, &[])?;
    w.add_topic::<MarkerArray>(SCENE_TOPIC, Durability::TransientLocal, &[])?;
    w.write(
        LEVEL_TOPIC,
        t0,
        &StringMsg {
            data: level.to_text(),
        },
    )?;
    w.write("/tf_static", t0, &static_frames(level, t0))?;
    let replayed = replay(level, trial);
    let actions: Vec<Action> = match labels {
        Some(l) => l
            .iter()
            .zip(&replayed)
            .map(|(s, r)| Action::from_name(s).unwrap_or(r.action))
            .collect(),
        None => replayed.iter().map(|r| r.action).collect(),
    };
    let mut path = marker(t0, "path", 0, marker_type::LINE_STRIP, 0.003, PATH);
    let mut last_scene: Option<(Vec<GateStatus>, Option<usize>)> = None;
    let mut map: Option<FeatureMap> = None;
    let mut run_start = 0;
    let mut feats = Vec::new();
    for (k, (row, rep)) in trial.rows.iter().zip(&replayed).enumerate() {
        let t = ns(row.t_ms);
        w.write(
            STEP_TOPIC,
            t,
            &NeedleStep {
                index: k as u32,
                t_ms: row.t_ms,
                x: row.x,
                y: row.y,
                w: row.w,
                movement: row.movement,
                rotation: row.rotation,
            },
        )?;
        let p = to_m(level, [row.x, row.y], 0.002);
        let theta = wrap_pi(PI - row.w);
        w.write(
            "/tf",
            t,
            &TfMessage {
                transforms: vec![TransformStamped {
                    header: Header::new(t, FRAME),
                    child_frame_id: TIP_FRAME.into(),
                    transform: Transform::planar(p[0], p[1], p[2], theta),
                }],
            },
        )?;
        let scene = (rep.gates.clone(), rep.next);
        if last_scene.as_ref() != Some(&scene) {
            w.write(
                SCENE_TOPIC,
                t,
                &scene_markers(level, &rep.gates, rep.next, t),
            )?;
            last_scene = Some(scene);
        }
        path.header.stamp = super::msgs::Time::from_nanos(t);
        path.points.push(p);
        w.write(PATH_TOPIC, t, &path)?;
        let a = actions[k];
        if k == 0 || actions[k - 1] != a {
            run_start = k;
            map = FeatureMap::new(level, a, rep.next).ok();
        }
        w.write(
            SKILL_TOPIC,
            t,
            &StringMsg {
                data: a.name().into(),
            },
        )?;
        feats.clear();
        if let Some(m) = &map {
            // The state features only (the map has no deltas): no after-move pose needed.
            let n = Needle {
                x: row.x,
                y: row.y,
                w: row.w,
            };
            let tissue = matches!(rep.medium, Medium::Tissue(_));
            let step = StepState {
                before: n,
                before_in_tissue: tissue,
                movement: row.movement,
                rotation: row.rotation,
                after: n,
                after_in_tissue: tissue,
            };
            m.push(&step, (k - run_start) as f64 * TICK_MS, &mut feats);
        }
        w.write(
            FEATURES_TOPIC,
            t,
            &Features {
                action: a.name().into(),
                names: if map.is_some() {
                    a.feature_names()
                } else {
                    Vec::new()
                },
                values: feats.clone(),
            },
        )?;
    }
    Ok(())
}

/// Writes planner traces: `actions` gives, per planned action, its name and its CEM trace.
/// Iterations are logged from `t0_ns` on, 20 ms apart over the whole plan.
pub fn write_trace<W: Write + Seek>(
    w: &mut LogWriter<W>,
    actions: &[(&str, &[IterationTrace])],
    t0_ns: u64,
) -> Result<()> {
    let mut g = 0u64;
    for (ai, (name, trace)) in actions.iter().enumerate() {
        for it in trace.iter() {
            let t = t0_ns + g * (TICK_MS as u64) * 1_000_000;
            g += 1;
            let (reasons, counts): (Vec<String>, Vec<u32>) = it
                .rejected
                .iter()
                .map(|(k, v)| (k.clone(), *v as u32))
                .unzip();
            w.write(
                ITERATION_TOPIC,
                t,
                &PlannerIteration {
                    action: name.to_string(),
                    action_index: ai as u32,
                    iteration: it.iteration as u32,
                    cost: it.cost,
                    accepted: it.accepted as u32,
                    rejected: counts.iter().sum(),
                    rejected_reasons: reasons,
                    rejected_counts: counts,
                    best_log_weight: it.best_log_weight,
                    diag: it.lambda,
                    mean: it.mean.clone(),
                },
            )?;
            if let Some(samples) = &it.samples {
                let dim = samples.first().map_or(it.mean.len(), |s| s.xi.len());
                w.write(
                    SAMPLES_TOPIC,
                    t,
                    &PlannerSamples {
                        action: name.to_string(),
                        action_index: ai as u32,
                        iteration: it.iteration as u32,
                        dim: dim as u32,
                        params: samples.iter().flat_map(|s| s.xi.iter().copied()).collect(),
                        log_weights: samples
                            .iter()
                            .map(|s| s.log_weight.unwrap_or(f64::NAN))
                            .collect(),
                        accepted: samples.iter().map(|s| s.rejection.is_none()).collect(),
                        reasons: samples
                            .iter()
                            .map(|s| s.rejection.clone().unwrap_or_default())
                            .collect(),
                    },
                )?;
            }
        }
    }
    Ok(())
}

fn finish(
    w: LogWriter<std::io::BufWriter<std::fs::File>>,
    path: &Path,
    steps: usize,
) -> Result<WriteStats> {
    let messages = w.messages();
    let f = w.finish()?;
    drop(f);
    let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    Ok(WriteStats {
        messages,
        steps,
        bytes,
    })
}

/// Writes a demonstration (a trial of `level`) to the file `path`.
pub fn save_trial(path: impl AsRef<Path>, level: &Level, trial: &Trial) -> Result<WriteStats> {
    let path = path.as_ref();
    let mut w = LogWriter::create(path)?;
    write_trial(&mut w, level, trial, None)?;
    finish(w, path, trial.rows.len())
}

/// Writes a plan to the file `path`: the trajectory played (with the plan's action labels)
/// and the planner's trace of every action (of the attempt that was played, when the plan
/// was retried); samples are there when the plan was made with
/// `PlanConfig::cem.record_samples`, which changes nothing of the plan.
pub fn save_plan(path: impl AsRef<Path>, level: &Level, plan: &PlanResult) -> Result<WriteStats> {
    let path = path.as_ref();
    let mut w = LogWriter::create(path)?;
    write_plan(&mut w, level, plan)?;
    finish(w, path, plan.trial.rows.len())
}

/// Writes a plan on `w` (see [`save_plan`]).
pub fn write_plan<W: Write + Seek>(
    w: &mut LogWriter<W>,
    level: &Level,
    plan: &PlanResult,
) -> Result<()> {
    write_trial(w, level, &plan.trial, Some(&plan.labels))?;
    let traces: Vec<(&str, &[IterationTrace])> = plan
        .actions
        .iter()
        .map(|a| (a.action.as_str(), a.trace.as_slice()))
        .collect();
    let t0 = plan.trial.rows.first().map_or(0, |r| ns(r.t_ms));
    write_trace(w, &traces, t0)
}

/// A demonstration read from an MCAP log.
#[derive(Clone, Debug)]
pub struct NeedleDemo {
    /// The level (from `/needle/level`).
    pub level: Level,
    /// The trial rows, bit for bit as written.
    pub trial: Trial,
    /// The active action per row (from `/skill`; empty when absent).
    pub labels: Vec<String>,
    /// Rows the writer announced (`steps` in `/needle/step`'s metadata), if it did.
    pub steps_expected: Option<usize>,
    /// Set when the file was damaged: what was read is what precedes the damage.
    pub damage: Option<Damage>,
}

impl NeedleDemo {
    /// A one-line warning when the file was damaged: how much was lost.
    pub fn warning(&self, path: &Path) -> Option<String> {
        let d = self.damage.as_ref()?;
        let steps = match self.steps_expected {
            Some(n) => format!(
                "; kept {} of {n} steps ({} lost)",
                self.trial.rows.len(),
                n.saturating_sub(self.trial.rows.len())
            ),
            None => format!("; kept {} steps", self.trial.rows.len()),
        };
        Some(format!("{}: {d}{steps}", path.display()))
    }
}

/// Reads a demonstration written by [`save_trial`] or [`save_plan`] (or by any tool that
/// writes the same two topics, `/needle/level` and `/needle/step`).
///
/// Errors name the file: not MCAP, damaged before any message, a missing `/needle/level`
/// or `/needle/step`, another schema on them, a message that does not decode, a level
/// text that does not parse. A damaged file (cut short, a chunk failing its CRC) is read
/// up to the damage; [`NeedleDemo::damage`] says what was lost.
pub fn read_trial(path: impl AsRef<Path>) -> Result<NeedleDemo> {
    let path = path.as_ref();
    demo_from_log(&Log::read(path)?)
}

/// Reads the level and trial files of a data folder (`environment_<L>.txt`,
/// `trial_<L>_<ms>.csv`) and the MCAP demonstrations in it (`*.mcap`, read by
/// [`read_trial`]) for the levels `keep` accepts; a damaged MCAP file's warning goes to
/// stderr (see [`load_demonstrations_reporting`]).
///
/// The folder layout and the order of the result are those of
/// [`crate::needle::skills::load_demonstrations_with`]; without the `record` feature,
/// [`crate::needle::skills::load_csv_demonstrations`] reads the level and trial files alone.
pub fn load_demonstrations(
    dir: &Path,
    keep: impl Fn(usize) -> bool,
) -> Result<Vec<(Level, Vec<Trial>)>> {
    load_demonstrations_reporting(dir, keep, &mut |w| eprintln!("warning: {w}"))
}

/// [`load_demonstrations`], handing each warning (a damaged MCAP file read up to the
/// damage: how much was lost) to `warn`.
pub fn load_demonstrations_reporting(
    dir: &Path,
    keep: impl Fn(usize) -> bool,
    warn: &mut dyn FnMut(String),
) -> Result<Vec<(Level, Vec<Trial>)>> {
    load_demonstrations_with(dir, keep, &mut |path| {
        let demo = read_trial(path)?;
        if let Some(w) = demo.warning(path) {
            warn(w);
        }
        Ok((demo.level, demo.trial))
    })
}

/// [`read_trial`] of a log already read.
pub fn demo_from_log(log: &Log) -> Result<NeedleDemo> {
    let path = &log.path;
    let step_ch = log.require::<NeedleStep>(STEP_TOPIC)?;
    let steps_expected = step_ch.metadata.get("steps").and_then(|s| s.parse().ok());
    log.require::<StringMsg>(LEVEL_TOPIC)?;
    let level_msgs = log.decode::<StringMsg>(LEVEL_TOPIC)?;
    let Some((_, text)) = level_msgs.first() else {
        return Err(Error::mcap(
            path,
            format!("channel '{LEVEL_TOPIC}' has no message (the level text)"),
        ));
    };
    let level = Level::parse(&text.data, format!("{}:{LEVEL_TOPIC}", path.display()))?;
    let mut rows = Vec::new();
    for (i, (_, s)) in log
        .decode::<NeedleStep>(STEP_TOPIC)?
        .into_iter()
        .enumerate()
    {
        if s.index as usize != i {
            return Err(Error::Decode {
                path: path.clone(),
                topic: STEP_TOPIC.into(),
                schema: NeedleStep::TYPE_NAME.into(),
                index: i,
                message: format!("step index {} where {i} was expected", s.index),
            });
        }
        rows.push(TrialRow {
            t_ms: s.t_ms,
            x: s.x,
            y: s.y,
            w: s.w,
            movement: s.movement,
            rotation: s.rotation,
        });
    }
    if rows.is_empty() {
        return Err(Error::mcap(
            path,
            format!(
                "channel '{STEP_TOPIC}' has no message{}",
                log.damage
                    .as_ref()
                    .map(|d| format!(" ({d})"))
                    .unwrap_or_default()
            ),
        ));
    }
    let labels = match log.channel(SKILL_TOPIC) {
        Some(_) => log
            .decode::<StringMsg>(SKILL_TOPIC)?
            .into_iter()
            .map(|(_, s)| s.data)
            .take(rows.len())
            .collect(),
        None => Vec::new(),
    };
    Ok(NeedleDemo {
        level,
        trial: Trial { rows },
        labels,
        steps_expected,
        damage: log.damage.clone(),
    })
}

impl NeedleStep {
    const TYPE_NAME: &'static str = <NeedleStep as super::msgs::RosMessage>::TYPE;
}

/// What [`convert`] did.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Converted {
    /// Rows converted.
    pub steps: usize,
    /// The warning of a damaged input (read up to the damage), if any.
    pub warning: Option<String>,
}

/// Converts a trial between the game's CSV and MCAP, by the files' extensions.
///
/// - `.csv` to `.mcap`: the trial and its level (`level`, the level file; required);
/// - `.mcap` to `.csv`: the trial's rows, bit for bit; when `level` is given, the level
///   text stored in the log is written there too.
pub fn convert(input: &Path, output: &Path, level: Option<&Path>) -> Result<Converted> {
    let (from_mcap, to_mcap) = (super::is_mcap(input), super::is_mcap(output));
    let is_csv = |p: &Path| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    match (from_mcap, to_mcap) {
        (false, true) if is_csv(input) => {
            let Some(lp) = level else {
                return Err(Error::Invalid {
                    field: "level",
                    reason: format!(
                        "{}: converting a trial CSV to MCAP needs its level file (--level environment_<L>.txt)",
                        input.display()
                    ),
                });
            };
            let lv = Level::load(lp)?;
            let trial = Trial::load(input)?;
            save_trial(output, &lv, &trial)?;
            Ok(Converted {
                steps: trial.rows.len(),
                warning: None,
            })
        }
        (true, false) if is_csv(output) => {
            let demo = read_trial(input)?;
            demo.trial.save(output)?;
            if let Some(lp) = level {
                demo.level.save(lp)?;
            }
            Ok(Converted {
                steps: demo.trial.rows.len(),
                warning: demo.warning(input),
            })
        }
        _ => Err(Error::Invalid {
            field: "convert",
            reason: format!(
                "{} -> {}: convert turns a trial .csv into .mcap or an .mcap into .csv",
                input.display(),
                output.display()
            ),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ear_clipping_covers_a_concave_polygon_in_either_orientation() {
        // An L shape of area 3.
        let mut l = vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 1.0],
            [1.0, 1.0],
            [1.0, 2.0],
            [0.0, 2.0],
        ];
        for _ in 0..2 {
            let t = triangulate(&l);
            assert_eq!(t.len(), 4);
            let area: f64 = t
                .iter()
                .map(|&[a, b, c]| {
                    let (a, b, c) = (l[a], l[b], l[c]);
                    0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs()
                })
                .sum();
            assert!((area - 3.0).abs() < 1e-12, "{area}");
            l.reverse();
        }
    }
}
