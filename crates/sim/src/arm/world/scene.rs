//! A task's scene from its spec: the table and the objects as collision obstacles, and
//! random placements of the objects on the table.
//!
//! Random placements follow the spec's `placement` ranges: each object at a uniform
//! `(x, y, yaw)`, resting upright on the table (its centre its rest height above the top);
//! a draw whose footprints (discs of the objects' horizontal bounding radius plus the
//! scene's clearance) overlap is thrown away whole and the next attempt drawn from
//! `rng::stream(seed, SCENE_STREAM, attempt, 0)`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use skillplan_core::rng;

use super::TaskModel;
use parry3d::query;

use crate::arm::collision::{Body, Obstacle, RobotCollider, StaticScene};
use crate::arm::convert;
use crate::arm::kinematics::fk_unchecked;
use crate::arm::model::Shape;
use crate::arm::spec::SceneSpec;
use crate::error::{Error, Result};

/// Deepest overlap (m) of two objects a scene may have: touching is fine, interpenetrating
/// bodies are not a scene.
pub const PLACEMENT_PENETRATION: f64 = 0.001;

/// The random stream of scene placements.
pub const SCENE_STREAM: u64 = (1 << 63) + 0x5343;
/// Draws of a random scene before giving up.
pub const MAX_ATTEMPTS: u64 = 1000;

fn uniform(r: &mut impl Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo { r.random_range(lo..hi) } else { lo }
}

impl SceneSpec {
    /// The table as an obstacle named `table`: a box of `table_size` whose top is centred at
    /// `table_centre` at height `table_top`.
    pub fn table(&self) -> Obstacle {
        Obstacle::new(
            "table",
            Shape::Box {
                half_extents: Vector3::from(self.table_size) * 0.5,
            },
            Isometry3::translation(
                self.table_centre[0],
                self.table_centre[1],
                self.table_top - 0.5 * self.table_size[2],
            ),
        )
    }
}

impl TaskModel {
    /// The pose of object `o` resting upright on the table at `(x, y)`, turned by `yaw`.
    pub fn resting(&self, o: usize, x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
        let top = self.spec().scene.table_top;
        Isometry3::from_parts(
            Translation3::new(x, y, top + self.objects()[o].geometry.rest_height()),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        )
    }

    /// Object poses of a random scene (module doc). Errors: an object without a
    /// `placement`, or [`MAX_ATTEMPTS`] draws that all overlap.
    pub fn random_scene(&self, seed: u64) -> Result<Vec<Isometry3<f64>>> {
        let spec = self.spec();
        let ranges = spec
            .objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                o.placement.clone().ok_or_else(|| Error::Spec {
                    path: spec.path().to_path_buf(),
                    key: format!("objects[{i}].placement"),
                    message: format!("'{}' has no placement to draw a random scene from", o.name),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let radius: Vec<f64> = self
            .objects()
            .iter()
            .map(|o| o.geometry.footprint_radius())
            .collect();
        for attempt in 0..MAX_ATTEMPTS {
            let mut r = rng::stream(seed, SCENE_STREAM, attempt, 0);
            let mut placed: Vec<Isometry3<f64>> = Vec::with_capacity(ranges.len());
            let mut ok = true;
            for (i, p) in ranges.iter().enumerate() {
                let x = uniform(&mut r, p.x);
                let y = uniform(&mut r, p.y);
                let yaw = uniform(&mut r, p.yaw);
                let pose = self.resting(i, x, y, yaw);
                let overlaps = placed.iter().enumerate().any(|(j, q)| {
                    let d = (pose.translation.vector.xy() - q.translation.vector.xy()).norm();
                    d < radius[i] + radius[j] + spec.scene.clearance
                });
                if overlaps {
                    ok = false;
                    break;
                }
                placed.push(pose);
            }
            if ok {
                return Ok(placed);
            }
        }
        Err(Error::Placement {
            objects: spec.objects.iter().map(|o| o.name.clone()).collect(),
            attempts: MAX_ATTEMPTS,
        })
    }

    /// The table as an obstacle ([`SceneSpec::table`] of the spec's scene).
    pub fn table(&self) -> Obstacle {
        self.spec().scene.table()
    }

    /// The table and every object at `objects` except those in `skip` (a held one) as a
    /// static scene for collision checking: obstacle 0 the table, then the objects in order.
    pub fn static_scene(&self, objects: &[Isometry3<f64>], skip: &[usize]) -> Result<StaticScene> {
        let mut obstacles = vec![self.table()];
        obstacles.extend(
            self.objects()
                .iter()
                .zip(objects)
                .enumerate()
                .filter(|(i, _)| !skip.contains(i))
                .map(|(_, (o, pose))| Obstacle {
                    name: o.name.clone(),
                    pose: *pose,
                    shapes: o
                        .geometry
                        .shapes
                        .iter()
                        .map(|(p, s, _)| (*p, s.clone()))
                        .collect(),
                }),
        );
        StaticScene::new(obstacles)
    }

    /// Why objects at `objects` with the robot at `q` cannot be a trial's scene, if they
    /// cannot: an object whose centre is off the table, two objects that interpenetrate
    /// deeper than [`PLACEMENT_PENETRATION`], or the robot touching the scene at `q`. An
    /// unreachable placement is not caught here; the planner finds it out within its
    /// rejection budget. Errors: `objects` of another length than the spec's objects, an
    /// unusable shape.
    pub fn placement_problem(
        &self,
        collider: &RobotCollider,
        objects: &[Isometry3<f64>],
        q: &[f64],
    ) -> Result<Option<String>> {
        let models = self.objects();
        if objects.len() != models.len() {
            return Err(Error::Dimension {
                what: "object poses (one per object of the task)",
                expected: models.len(),
                got: objects.len(),
            });
        }
        let s = &self.spec().scene;
        for (o, pose) in models.iter().zip(objects) {
            let c = pose.translation.vector;
            let dx = (c.x - s.table_centre[0]).abs() - 0.5 * s.table_size[0];
            let dy = (c.y - s.table_centre[1]).abs() - 0.5 * s.table_size[1];
            if dx > 0.0 || dy > 0.0 {
                return Ok(Some(format!(
                    "'{}' at ({:.3}, {:.3}) is off the table",
                    o.name, c.x, c.y
                )));
            }
        }
        let parts = |i: usize| -> Vec<_> {
            models[i]
                .geometry
                .shapes
                .iter()
                .filter_map(|(local, sh, _)| {
                    convert::shape(sh).map(|(sh, fix)| (sh, objects[i] * local * fix))
                })
                .collect()
        };
        for i in 0..models.len() {
            for j in i + 1..models.len() {
                for (sa, pa) in parts(i) {
                    for (sb, pb) in parts(j) {
                        let c = query::contact(
                            &convert::pose(&pa),
                            &*sa,
                            &convert::pose(&pb),
                            &*sb,
                            0.0,
                        )
                        .ok()
                        .flatten();
                        if let Some(c) =
                            c.filter(|c| convert::real64(c.dist) < -PLACEMENT_PENETRATION)
                        {
                            return Ok(Some(format!(
                                "'{}' and '{}' overlap by {:.1} mm",
                                models[i].name,
                                models[j].name,
                                -1e3 * convert::real64(c.dist)
                            )));
                        }
                    }
                }
            }
        }
        let scene = self.static_scene(objects, &[])?;
        let mut poses = vec![Isometry3::identity(); self.robot().num_links()];
        fk_unchecked(self.robot(), q, &mut poses);
        if let Some((link, body)) = collider.colliding_pairs(&poses, &scene).first() {
            let other = match body {
                Body::Obstacle(k) => scene
                    .obstacles()
                    .get(*k)
                    .map(|o| o.name.clone())
                    .unwrap_or_default(),
                Body::Link(l) => self.robot().link_name(*l).to_string(),
            };
            return Ok(Some(format!(
                "the robot's start touches '{other}' (link '{}')",
                self.robot().link_name(*link)
            )));
        }
        Ok(None)
    }
}
