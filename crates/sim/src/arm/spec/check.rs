//! A task spec checked against itself and its robot: every name resolves, every value is
//! in its range, the chain can start.

use std::collections::BTreeSet;

use super::{GripperState, PredicateSpec, SkillSpec, TaskSpec};
use crate::arm::model::Robot;
use crate::error::{Error, Result};

/// A feature of [`super::FEATURES`], parsed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Feature {
    /// Time since the skill began (s).
    Time,
    /// The gripper command (0 open, 1 closed).
    Gripper,
    /// The end frame's speed (m/s).
    Speed,
    /// The end frame in the object's canonical frame (8 columns).
    EndIn(String),
    /// The held object's grasp frame in the object's canonical frame (8 columns).
    HeldIn(String),
}

/// The eight columns of a pose feature: position, distance, rotation from the reference grasp.
const POSE_COLUMNS: [&str; 8] = ["dx", "dy", "dz", "dist", "qx", "qy", "qz", "qw"];

impl Feature {
    /// Parses `time`, `gripper`, `speed`, `end_in:<object>`, `held_in:<object>`.
    pub fn parse(s: &str) -> std::result::Result<Feature, String> {
        let pose = |rest: &str| -> std::result::Result<String, String> {
            if rest.is_empty() {
                Err(format!("'{s}' names no object"))
            } else {
                Ok(rest.to_string())
            }
        };
        match s.split_once(':') {
            None => match s {
                "time" => Ok(Feature::Time),
                "gripper" => Ok(Feature::Gripper),
                "speed" => Ok(Feature::Speed),
                _ => Err(unknown_feature(s)),
            },
            Some(("end_in", o)) => Ok(Feature::EndIn(pose(o)?)),
            Some(("held_in", o)) => Ok(Feature::HeldIn(pose(o)?)),
            Some(_) => Err(unknown_feature(s)),
        }
    }

    /// The object it measures in, if any.
    pub fn object(&self) -> Option<&str> {
        match self {
            Feature::EndIn(o) | Feature::HeldIn(o) => Some(o),
            _ => None,
        }
    }

    /// Its column names in a skill model (`time`, `gripper`, `ee_speed`, `<object>_dx` ...).
    pub fn columns(&self) -> Vec<String> {
        match self {
            Feature::Time => vec!["time".into()],
            Feature::Gripper => vec!["gripper".into()],
            Feature::Speed => vec!["ee_speed".into()],
            Feature::EndIn(o) | Feature::HeldIn(o) => {
                POSE_COLUMNS.iter().map(|c| format!("{o}_{c}")).collect()
            }
        }
    }
}

fn unknown_feature(s: &str) -> String {
    format!(
        "unknown feature '{s}' (known: {})",
        super::FEATURES.join(", ")
    )
}

/// A predicate literal: a predicate's name, or `!name` for its negation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Literal {
    /// The predicate.
    pub predicate: String,
    /// The value that satisfies the literal.
    pub value: bool,
}

impl Literal {
    /// Parses `name` or `!name`.
    pub fn parse(s: &str) -> Literal {
        match s.strip_prefix('!') {
            Some(p) => Literal {
                predicate: p.trim().to_string(),
                value: false,
            },
            None => Literal {
                predicate: s.trim().to_string(),
                value: true,
            },
        }
    }
}

struct Checker<'a> {
    spec: &'a TaskSpec,
}

impl Checker<'_> {
    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> Error {
        Error::Spec {
            path: self.spec.origin.path.clone(),
            key: key.into(),
            message: message.into(),
        }
    }

    fn object(&self, key: impl Into<String>, name: &str) -> Result<usize> {
        self.spec.object_index(name).ok_or_else(|| {
            let known: Vec<&str> = self.spec.objects.iter().map(|o| o.name.as_str()).collect();
            self.err(
                key,
                format!("unknown object '{name}' (declared: {})", known.join(", ")),
            )
        })
    }

    fn literals(&self, key: &str, literals: &[String]) -> Result<()> {
        for (i, l) in literals.iter().enumerate() {
            let lit = Literal::parse(l);
            if !self.spec.predicates.contains_key(&lit.predicate) {
                let known: Vec<&str> = self.spec.predicates.keys().map(String::as_str).collect();
                return Err(self.err(
                    format!("{key}[{i}]"),
                    format!(
                        "unknown predicate '{}' (declared: {})",
                        lit.predicate,
                        known.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }

    fn robot(&self) -> Result<Robot> {
        let spec = self.spec;
        let r = &spec.robot;
        let robot = spec
            .robot_model()
            .map_err(|e| self.err("robot.urdf", e.to_string()))?;
        if robot.link(&r.end_frame).is_none() {
            return Err(self.err(
                "robot.end_frame",
                format!("robot '{}' has no link '{}'", robot.name(), r.end_frame),
            ));
        }
        let g = &r.gripper;
        if g.joints.is_empty() {
            return Err(self.err("robot.gripper.joints", "name at least one joint"));
        }
        for (key, values) in [("open", &g.open), ("closed", &g.closed)] {
            if values.len() != g.joints.len() {
                return Err(self.err(
                    format!("robot.gripper.{key}"),
                    format!("{} values for {} joints", values.len(), g.joints.len()),
                ));
            }
        }
        let q_names: Vec<&str> = robot.q_names().collect();
        for (i, j) in g.joints.iter().enumerate() {
            let Some(k) = q_names.iter().position(|n| n == j) else {
                return Err(self.err(
                    format!("robot.gripper.joints[{i}]"),
                    format!(
                        "'{j}' is not a driven joint of robot '{}' (driven: {})",
                        robot.name(),
                        q_names.join(", ")
                    ),
                ));
            };
            let lim = robot.q_limits().nth(k).expect("q index");
            for (key, v) in [("open", g.open[i]), ("closed", g.closed[i])] {
                if !(v.is_finite() && v >= lim.lower - 1e-12 && v <= lim.upper + 1e-12) {
                    return Err(self.err(
                        format!("robot.gripper.{key}[{i}]"),
                        format!(
                            "{v} is outside the limits [{}, {}] of '{j}'",
                            lim.lower, lim.upper
                        ),
                    ));
                }
            }
        }
        if g.fingers.is_empty() {
            return Err(self.err("robot.gripper.fingers", "name at least one finger link"));
        }
        for (i, f) in g.fingers.iter().enumerate() {
            if robot.link(f).is_none() {
                return Err(self.err(
                    format!("robot.gripper.fingers[{i}]"),
                    format!("robot '{}' has no link '{f}'", robot.name()),
                ));
            }
        }
        if !(g.grasp_tolerance.is_finite() && g.grasp_tolerance > 0.0) {
            return Err(self.err(
                "robot.gripper.grasp_tolerance",
                format!("{} must be positive", g.grasp_tolerance),
            ));
        }
        super::symmetry::rotation_group(&g.symmetry).map_err(|(k, m)| {
            self.err(
                if k.is_empty() {
                    "robot.gripper.symmetry".to_string()
                } else {
                    format!("robot.gripper.symmetry.{k}")
                },
                m,
            )
        })?;
        if r.home.len() != robot.dof() {
            return Err(self.err(
                "robot.home",
                format!(
                    "{} values for robot '{}', which has {} degrees of freedom ({})",
                    r.home.len(),
                    robot.name(),
                    robot.dof(),
                    q_names.join(", ")
                ),
            ));
        }
        for (k, (v, lim)) in r.home.iter().zip(robot.q_limits()).enumerate() {
            if !(v.is_finite() && *v >= lim.lower - 1e-9 && *v <= lim.upper + 1e-9) {
                return Err(self.err(
                    format!("robot.home[{k}]"),
                    format!(
                        "{v} is outside the limits [{}, {}] of '{}'",
                        lim.lower, lim.upper, q_names[k]
                    ),
                ));
            }
        }
        if let Some(s) = &r.start {
            s.isometry()
                .map_err(|(k, m)| self.err(format!("robot.start.{k}"), m))?;
        }
        Ok(robot)
    }

    fn scene(&self) -> Result<()> {
        let s = &self.spec.scene;
        if !s.table_size.iter().all(|v| v.is_finite() && *v > 0.0) {
            return Err(self.err(
                "scene.table_size",
                format!("{:?}: sizes must be positive", s.table_size),
            ));
        }
        for (key, v) in [
            ("table_friction", s.table_friction),
            ("clearance", s.clearance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(self.err(format!("scene.{key}"), format!("{v} must be >= 0")));
            }
        }
        if !(s.table_top.is_finite() && s.table_centre.iter().all(|v| v.is_finite())) {
            return Err(self.err("scene", "table_top and table_centre must be finite"));
        }
        Ok(())
    }

    fn objects(&self) -> Result<()> {
        let mut seen = BTreeSet::new();
        for (i, o) in self.spec.objects.iter().enumerate() {
            if o.name.is_empty() {
                return Err(self.err(format!("objects[{i}].name"), "must not be empty"));
            }
            if !seen.insert(o.name.as_str()) {
                return Err(self.err(
                    format!("objects[{i}].name"),
                    format!("a second object named '{}'", o.name),
                ));
            }
            o.geometry(&self.spec.origin)
                .map_err(|(k, m)| self.err(format!("objects[{i}].{k}"), m))?;
        }
        Ok(())
    }

    fn predicates(&self) -> Result<()> {
        let spec = self.spec;
        for (name, p) in &spec.predicates {
            let key = |k: &str| format!("predicates.{name}.{k}");
            if name.is_empty() || name.starts_with('!') || name.contains(char::is_whitespace) {
                return Err(self.err(
                    format!("predicates.{name}"),
                    "a predicate name is a word (no '!', no spaces)",
                ));
            }
            let positive = |k: &str, v: f64| -> Result<()> {
                if v.is_finite() && v > 0.0 {
                    Ok(())
                } else {
                    Err(self.err(key(k), format!("{v} must be positive")))
                }
            };
            match p {
                PredicateSpec::Gripper(_) | PredicateSpec::Jaw(_) => {}
                PredicateSpec::Holding(o) => {
                    let i = self.object(key("holding"), o)?;
                    if spec.objects[i].fixed {
                        return Err(
                            self.err(key("holding"), format!("'{o}' is fixed: it cannot be held"))
                        );
                    }
                }
                PredicateSpec::Mated([a, b]) => {
                    let ia = self.object(key("mated[0]"), a)?;
                    let ib = self.object(key("mated[1]"), b)?;
                    self.mates_pair(&key("mated"), ia, ib)?;
                }
                PredicateSpec::NearGrasp(n) => {
                    let i = self.object(key("near_grasp.object"), &n.object)?;
                    if spec.objects[i].grasp.is_none() {
                        return Err(self.err(
                            key("near_grasp.object"),
                            format!("'{}' declares no grasp", n.object),
                        ));
                    }
                    positive("near_grasp.horizontal", n.horizontal)?;
                    positive("near_grasp.angle", n.angle)?;
                    if !(n.height[0].is_finite()
                        && n.height[1].is_finite()
                        && n.height[0] <= n.height[1])
                    {
                        return Err(self.err(
                            key("near_grasp.height"),
                            format!("{:?} is not a range [low, high]", n.height),
                        ));
                    }
                }
                PredicateSpec::Lifted(l) => {
                    self.object(key("lifted.object"), &l.object)?;
                    positive("lifted.margin", l.margin)?;
                }
                PredicateSpec::Above(a) => {
                    self.object(key("above.object"), &a.object)?;
                    self.object(key("above.base"), &a.base)?;
                    if !a.margin.is_finite() {
                        return Err(self.err(key("above.margin"), "must be finite"));
                    }
                }
                PredicateSpec::Upright(u) => {
                    self.object(key("upright.object"), &u.object)?;
                    positive("upright.tilt", u.tilt)?;
                }
                PredicateSpec::MateNear(m) => {
                    let a = self.object(key("mate_near.object"), &m.object)?;
                    let b = self.object(key("mate_near.other"), &m.other)?;
                    self.mates_pair(&key("mate_near"), a, b)?;
                    positive("mate_near.distance", m.distance)?;
                }
                PredicateSpec::MateReady(m) => {
                    let a = self.object(key("mate_ready.object"), &m.object)?;
                    let b = self.object(key("mate_ready.other"), &m.other)?;
                    self.mates_pair(&key("mate_ready"), a, b)?;
                    positive("mate_ready.distance", m.distance)?;
                    positive("mate_ready.angle", m.angle)?;
                }
                PredicateSpec::EndAbove(e) => {
                    self.object(key("end_above.object"), &e.object)?;
                    if !e.margin.is_finite() {
                        return Err(self.err(key("end_above.margin"), "must be finite"));
                    }
                }
                PredicateSpec::All(ls) => {
                    if ls.is_empty() {
                        return Err(self.err(key("all"), "name at least one literal"));
                    }
                    self.literals(&key("all"), ls)?;
                }
            }
        }
        // `all` must not refer to itself, directly or through others.
        for name in spec.predicates.keys() {
            let mut stack = vec![(name.as_str(), vec![name.as_str()])];
            while let Some((p, path)) = stack.pop() {
                if let Some(PredicateSpec::All(ls)) = spec.predicates.get(p) {
                    for l in ls {
                        let q = Literal::parse(l).predicate;
                        let q = spec
                            .predicates
                            .get_key_value(&q)
                            .map(|(k, _)| k.as_str())
                            .expect("literals checked");
                        if q == name {
                            return Err(self.err(
                                format!("predicates.{name}.all"),
                                format!("refers to itself ({} -> {name})", path.join(" -> ")),
                            ));
                        }
                        if !path.contains(&q) {
                            let mut next = path.clone();
                            next.push(q);
                            stack.push((q, next));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// `a` has male mates and `b` female ones.
    fn mates_pair(&self, key: &str, a: usize, b: usize) -> Result<()> {
        let o = &self.spec.objects;
        let has = |i: usize, role: super::MateRole| o[i].mates.iter().any(|m| m.role == role);
        if a == b {
            return Err(self.err(key, "an object does not mate with itself"));
        }
        if !has(a, super::MateRole::Male) {
            return Err(self.err(key, format!("'{}' has no male mate", o[a].name)));
        }
        if !has(b, super::MateRole::Female) {
            return Err(self.err(key, format!("'{}' has no female mate", o[b].name)));
        }
        Ok(())
    }

    fn skill(&self, i: usize, s: &SkillSpec) -> Result<()> {
        let key = |k: &str| format!("skills[{i}].{k}");
        if s.name.is_empty() {
            return Err(self.err(key("name"), "must not be empty"));
        }
        if self.spec.skills[..i].iter().any(|o| o.name == s.name) {
            return Err(self.err(key("name"), format!("a second skill named '{}'", s.name)));
        }
        self.object(key("object"), &s.object)?;
        if let Some(h) = &s.holds {
            let i = self.object(key("holds"), h)?;
            if self.spec.objects[i].fixed {
                return Err(self.err(key("holds"), format!("'{h}' is fixed: it cannot be held")));
            }
            if self.spec.objects[i].grasp.is_none() {
                return Err(self.err(key("holds"), format!("'{h}' declares no grasp")));
            }
        }
        if s.features.is_empty() {
            return Err(self.err(key("features"), "name at least one feature"));
        }
        let mut columns = BTreeSet::new();
        for (k, f) in s.features.iter().enumerate() {
            let fk = key(&format!("features[{k}]"));
            let feature = Feature::parse(f).map_err(|m| self.err(&fk, m))?;
            if let Some(o) = feature.object() {
                self.object(&fk, o)?;
            }
            if let Feature::HeldIn(_) = feature {
                if s.gripper != GripperState::Closed {
                    return Err(self.err(
                        &fk,
                        "held_in measures a held object: the skill's gripper must be closed",
                    ));
                }
                if s.holds.is_none() {
                    return Err(self.err(
                        &fk,
                        "held_in measures a held object: name it in the skill's `holds`",
                    ));
                }
            }
            for c in feature.columns() {
                if !columns.insert(c.clone()) {
                    return Err(self.err(&fk, format!("column '{c}' appears twice")));
                }
            }
        }
        if s.waypoints == 0 {
            return Err(self.err(key("waypoints"), "must be at least 1"));
        }
        let [lo, hi] = s.timing;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
            return Err(self.err(
                key("timing"),
                format!("{:?} is not a range 0 < low <= high (s)", s.timing),
            ));
        }
        if let Some(c) = s.close_after {
            if !(c.is_finite() && c > 0.0) {
                return Err(self.err(key("close_after"), format!("{c} must be positive")));
            }
        }
        self.literals(&key("requires"), &s.requires)?;
        self.literals(&key("effects"), &s.effects)?;
        if let Some(d) = &s.done {
            self.literals(&key("done"), d)?;
        }
        Ok(())
    }

    /// The value a literal certainly has at the start of a trial (gripper open, jaw open,
    /// nothing held, nothing mated), if it depends on nothing else.
    fn at_start(&self, predicate: &str) -> Option<bool> {
        match self.spec.predicates.get(predicate)? {
            PredicateSpec::Gripper(g) | PredicateSpec::Jaw(g) => Some(*g == GripperState::Open),
            PredicateSpec::Holding(_) | PredicateSpec::Mated(_) => Some(false),
            PredicateSpec::All(ls) => {
                let mut all = Some(true);
                for l in ls {
                    let lit = Literal::parse(l);
                    match self.at_start(&lit.predicate).map(|v| v == lit.value) {
                        Some(false) => return Some(false),
                        None => all = None,
                        Some(true) => {}
                    }
                }
                all
            }
            _ => None,
        }
    }

    fn task(&self) -> Result<()> {
        let spec = self.spec;
        let t = &spec.task;
        if t.chain.is_empty() {
            return Err(self.err("task.chain", "name at least one skill"));
        }
        let skill_names: Vec<&str> = spec.skills.iter().map(|s| s.name.as_str()).collect();
        for (i, c) in t.chain.iter().enumerate() {
            if spec.skill(c).is_none() {
                return Err(self.err(
                    format!("task.chain[{i}]"),
                    format!("unknown skill '{c}' (declared: {})", skill_names.join(", ")),
                ));
            }
        }
        for (i, r) in t.segmentation.iter().enumerate() {
            if !t.chain.contains(&r.skill) {
                return Err(self.err(
                    format!("task.segmentation[{i}].skill"),
                    format!("'{}' is not a skill of the chain", r.skill),
                ));
            }
            self.literals(&format!("task.segmentation[{i}].when"), &r.when)?;
        }
        if t.segmentation.is_empty() {
            return Err(self.err("task.segmentation", "give at least one rule"));
        }
        if t.success.is_empty() {
            return Err(self.err("task.success", "name at least one literal"));
        }
        self.literals("task.success", &t.success)?;
        let f = &t.failure;
        for (key, v) in [("displacement", f.displacement), ("tilt", f.tilt)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(self.err(
                    format!("task.failure.{key}"),
                    format!("{v} must be positive"),
                ));
            }
        }
        // The first skill starts with nothing held and the gripper open.
        let first = spec.skill(&t.chain[0]).expect("checked");
        for l in &first.requires {
            let lit = Literal::parse(l);
            if self.at_start(&lit.predicate) == Some(!lit.value) {
                return Err(self.err(
                    "task.chain[0]",
                    format!(
                        "skill '{}' cannot start a trial: it requires '{l}', which is false with the gripper open and nothing held or mated",
                        first.name
                    ),
                ));
            }
        }
        if first.features.iter().any(|f| f.starts_with("held_in:")) {
            return Err(self.err(
                "task.chain[0]",
                format!(
                    "skill '{}' cannot start a trial: its held_in features need a held object",
                    first.name
                ),
            ));
        }
        Ok(())
    }
}

impl TaskSpec {
    /// The robot the spec names: a shipped one (`ur5`, `wam7`) or its URDF file (relative to
    /// the document's folder), with `package_root` for `package://` meshes.
    pub fn robot_model(&self) -> Result<Robot> {
        let r = &self.robot;
        match r.urdf.as_str() {
            "ur5" => crate::arm::ur5(),
            "wam7" => crate::arm::wam7(),
            path => {
                let root = r.package_root.as_deref().map(|p| self.resolve(p));
                Robot::from_urdf_file(self.resolve(path), root.as_deref())
            }
        }
    }

    /// Checks the spec against itself and its robot (module doc); the loaders call it.
    /// Returns the robot.
    pub fn check(&self) -> Result<Robot> {
        let c = Checker { spec: self };
        let robot = c.robot()?;
        c.scene()?;
        c.objects()?;
        c.predicates()?;
        for (i, s) in self.skills.iter().enumerate() {
            c.skill(i, s)?;
        }
        c.task()?;
        Ok(robot)
    }
}
