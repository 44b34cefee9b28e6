//! The rapier2d world of one environment: static obstacles as fixed colliders (balls and
//! cuboids), intruders as ball colliders whose radius is the separation standard (their
//! protected zone), moved each step. (They were kinematic bodies carrying the ball; a body
//! adds nothing to the queries and its pose update — mass properties, collider propagation —
//! was a fifth of a multi-agent step.) Conflicts and distances come from parry's
//! queries on these colliders, not from hand-written shape geometry.

use rapier2d::geometry::{ColliderBuilder, ColliderHandle, ColliderSet};
use rapier2d::math::{Pose, Vector};
use rapier2d::parry::query::PointQuery;
use rapier2d::parry::query::{self, Ray, ShapeCastOptions};
use rapier2d::parry::shape::{Ball, Segment};

use crate::sim::scenario::{Obstacle, Scenario};

/// Obstacle colliders and intruder zones of one environment instance.
#[derive(Clone)]
pub struct Airspace {
    colliders: ColliderSet,
    obstacles: Vec<ObstacleSlot>,
    intruders: Vec<IntruderSlot>,
    /// Radius of every intruder's protected-zone collider (the separation standard).
    zone_radius: f32,
}

#[derive(Clone, Copy)]
struct ObstacleSlot {
    collider: ColliderHandle,
    /// The obstacle's centre: P^i of the static state representation.
    center: Vector,
}

#[derive(Clone, Copy)]
struct IntruderSlot {
    zone: ColliderHandle,
}

impl Airspace {
    /// Builds the colliders of an experiment. Intruders start at the origin until
    /// [`Airspace::set_intruder_positions`] places them.
    pub fn new(exp: &Scenario) -> Self {
        let mut colliders = ColliderSet::new();
        let obstacles = exp
            .obstacles
            .iter()
            .map(|o| {
                let c = o.center();
                let center = Vector::new(c[0] as f32, c[1] as f32);
                let builder = match o {
                    Obstacle::Circle { radius_m, .. } => ColliderBuilder::ball(*radius_m as f32),
                    Obstacle::Rectangle { x_m, y_m } => ColliderBuilder::cuboid(
                        ((x_m[1] - x_m[0]) / 2.0) as f32,
                        ((y_m[1] - y_m[0]) / 2.0) as f32,
                    ),
                };
                let collider = colliders.insert(builder.translation(center).build());
                ObstacleSlot { collider, center }
            })
            .collect();
        let zone_radius = exp.safety.separation_m as f32;
        let intruders = exp
            .intruders
            .iter()
            .map(|_| {
                let zone =
                    colliders.insert(ColliderBuilder::ball(zone_radius).sensor(true).build());
                IntruderSlot { zone }
            })
            .collect();
        Airspace {
            colliders,
            obstacles,
            intruders,
            zone_radius,
        }
    }

    /// Number of static obstacles.
    pub fn obstacle_count(&self) -> usize {
        self.obstacles.len()
    }

    /// Centre of obstacle `i`.
    pub fn obstacle_center(&self, i: usize) -> Vector {
        self.obstacles[i].center
    }

    /// Distance from `p` to the boundary of obstacle `i`; 0 inside it.
    pub fn obstacle_distance(&self, i: usize, p: Vector) -> f32 {
        let c = &self.colliders[self.obstacles[i].collider];
        c.shape().distance_to_point(c.position(), p, true)
    }

    /// The point of obstacle `i` nearest to `p` (`p` itself inside it).
    pub fn obstacle_closest_point(&self, i: usize, p: Vector) -> Vector {
        let c = &self.colliders[self.obstacles[i].collider];
        c.shape().project_point(c.position(), p, true).point
    }

    /// Smallest distance from the straight path `a → b` to obstacle `i`'s boundary; 0 when the
    /// path touches or crosses it. Positions between two steps are taken on this segment, so a
    /// flight that cuts an obstacle's corner between samples is still seen.
    pub fn obstacle_path_distance(&self, i: usize, a: Vector, b: Vector) -> f32 {
        let c = &self.colliders[self.obstacles[i].collider];
        if (b - a).length_squared() < 1e-8 {
            return c.shape().distance_to_point(c.position(), b, true);
        }
        match query::distance(
            &Pose::IDENTITY,
            &Segment::new(a, b),
            c.position(),
            c.shape(),
        ) {
            Ok(d) => d.distance,
            // Every shape we build (balls, cuboids) is supported; keep the end point as a
            // fallback rather than panicking.
            Err(_) => c.shape().distance_to_point(c.position(), b, true),
        }
    }

    /// Smallest distance between the ownship flying `a → b` and intruder `j` flying from
    /// `intruder_before` to its current position during the same step (both linear in time:
    /// the ownship's path relative to the intruder is a segment).
    pub fn intruder_path_distance(
        &self,
        j: usize,
        a: Vector,
        b: Vector,
        intruder_before: Vector,
    ) -> f32 {
        let now = self.intruder_position(j);
        let rel = Segment::new(a - intruder_before, b - now);
        if (rel.b - rel.a).length_squared() < 1e-8 {
            return rel.b.length();
        }
        rel.distance_to_point(&Pose::IDENTITY, Vector::ZERO, true)
    }

    /// Radius of the intruders' protected zones (the separation standard).
    pub fn zone_radius(&self) -> f32 {
        self.zone_radius
    }

    /// Makes room for at least `n` intruders (new ones at the origin until placed): a
    /// multi-agent aircraft's traffic is the scripted intruders and the other aircraft.
    pub fn ensure_intruders(&mut self, n: usize) {
        while self.intruders.len() < n {
            let zone = self
                .colliders
                .insert(ColliderBuilder::ball(self.zone_radius).sensor(true).build());
            self.intruders.push(IntruderSlot { zone });
        }
    }

    /// Moves the intruders' zone colliders.
    pub fn set_intruder_positions(&mut self, positions: impl IntoIterator<Item = Vector>) {
        for (slot, p) in self.intruders.iter().zip(positions) {
            if let Some(c) = self.colliders.get_mut(slot.zone) {
                c.set_translation(p);
            }
        }
    }

    /// Position of intruder `j` (its zone collider's translation).
    pub fn intruder_position(&self, j: usize) -> Vector {
        self.colliders[self.intruders[j].zone].translation()
    }

    /// Whether `p` lies inside intruder `j`'s protected zone (closer than the separation).
    pub fn in_intruder_zone(&self, j: usize, p: Vector) -> bool {
        if self.zone_radius <= 0.0 {
            return false;
        }
        let c = &self.colliders[self.intruders[j].zone];
        c.shape().contains_point(c.position(), p)
    }

    /// Time (s) until a point leaving `origin` with velocity `vel` comes within `margin` of
    /// obstacle `i`, if that happens within `horizon_s` — the velocity-obstacle test.
    /// Impacts at time 0 while moving away are discarded.
    pub fn obstacle_time_to_conflict(
        &self,
        i: usize,
        origin: Vector,
        vel: Vector,
        margin: f32,
        horizon_s: f32,
    ) -> Option<f32> {
        let c = &self.colliders[self.obstacles[i].collider];
        if margin <= 0.0 {
            let speed = vel.length();
            if speed <= 0.0 {
                return None;
            }
            let ray = Ray::new(origin, vel / speed);
            return c
                .shape()
                .cast_ray(c.position(), &ray, speed * horizon_s, true)
                .map(|toi| toi / speed);
        }
        cast(
            origin,
            vel,
            margin,
            c.position(),
            Vector::ZERO,
            c.shape(),
            horizon_s,
        )
    }

    /// Time (s) until a point leaving `origin` with velocity `vel` comes within `margin` of
    /// intruder `j`'s protected zone while the intruder moves with `intruder_vel`.
    pub fn intruder_time_to_conflict(
        &self,
        j: usize,
        origin: Vector,
        vel: Vector,
        intruder_vel: Vector,
        margin: f32,
        horizon_s: f32,
    ) -> Option<f32> {
        let c = &self.colliders[self.intruders[j].zone];
        cast(
            origin,
            vel,
            margin.max(1e-3),
            c.position(),
            intruder_vel,
            c.shape(),
            horizon_s,
        )
    }
}

fn cast(
    origin: Vector,
    vel: Vector,
    radius: f32,
    other_pos: &Pose,
    other_vel: Vector,
    other: &dyn rapier2d::parry::shape::Shape,
    horizon_s: f32,
) -> Option<f32> {
    let options = ShapeCastOptions {
        max_time_of_impact: horizon_s,
        target_distance: 0.0,
        stop_at_penetration: false,
        compute_impact_geometry_on_penetration: false,
    };
    query::cast_shapes(
        &Pose::from_translation(origin),
        vel,
        &Ball::new(radius),
        other_pos,
        other_vel,
        other,
        options,
    )
    .ok()
    .flatten()
    .map(|hit| hit.time_of_impact)
}
