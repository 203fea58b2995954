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
use crate::arm::collision::{Obstacle, StaticScene};
use crate::arm::model::Shape;
use crate::error::{Error, Result};

/// The random stream of scene placements.
pub const SCENE_STREAM: u64 = (1 << 63) + 0x5343;
/// Draws of a random scene before giving up.
pub const MAX_ATTEMPTS: u64 = 1000;

fn uniform(r: &mut impl Rng, [lo, hi]: [f64; 2]) -> f64 {
    if hi > lo { r.random_range(lo..hi) } else { lo }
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

    /// The table as an obstacle.
    pub fn table(&self) -> Obstacle {
        let s = &self.spec().scene;
        Obstacle::new(
            "table",
            Shape::Box {
                half_extents: Vector3::from(s.table_size) * 0.5,
            },
            Isometry3::translation(
                s.table_centre[0],
                s.table_centre[1],
                s.table_top - 0.5 * s.table_size[2],
            ),
        )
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
}
