//! The static airspace: bounds, obstacles, separation rings, the goal.

use super::*;

impl Recorder {
    pub(super) fn log_world(&self, exp: &Experiment) -> Result<()> {
        let rec = &self.rec;
        self.check(rec.log_static("map", &Transform3D::from_scale([1.0, -1.0, 1.0])))?;
        let [x0, x1] = exp.scenario.map.x_m.map(|v| v as f32);
        let [y0, y1] = exp.scenario.map.y_m.map(|v| v as f32);
        self.check(
            rec.log_static(
                "map/bounds",
                &LineStrips2D::new([[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]])
                    .with_colors([rgba(GREY)])
                    .with_radii([ui(1.0)]),
            ),
        )?;
        let circles: Vec<(&[f64; 2], f64)> = exp
            .scenario
            .obstacles
            .iter()
            .filter_map(|o| match o {
                Obstacle::Circle { center_m, radius_m } => Some((center_m, *radius_m)),
                _ => None,
            })
            .collect();
        if !circles.is_empty() {
            self.check(
                rec.log_static(
                    "map/obstacles/circles",
                    &Points2D::new(circles.iter().map(|(c, _)| [c[0] as f32, c[1] as f32]))
                        .with_radii(circles.iter().map(|(_, r)| *r as f32))
                        .with_colors([rgba(OBSTACLE)]),
                ),
            )?;
        }
        let rects: Vec<(&[f64; 2], &[f64; 2])> = exp
            .scenario
            .obstacles
            .iter()
            .filter_map(|o| match o {
                Obstacle::Rectangle { x_m, y_m } => Some((x_m, y_m)),
                _ => None,
            })
            .collect();
        if !rects.is_empty() {
            self.check(
                rec.log_static(
                    "map/obstacles/rectangles",
                    &Boxes2D::from_mins_and_sizes(
                        rects.iter().map(|(x, y)| [x[0] as f32, y[0] as f32]),
                        rects
                            .iter()
                            .map(|(x, y)| [(x[1] - x[0]) as f32, (y[1] - y[0]) as f32]),
                    )
                    .with_colors([rgba(OBSTACLE)])
                    .with_radii([ui(1.0)]),
                ),
            )?;
        }
        let sep = exp.scenario.safety.separation_m;
        if sep > 0.0 && !exp.scenario.obstacles.is_empty() {
            let rings: Vec<Vec<[f32; 2]>> = exp
                .scenario
                .obstacles
                .iter()
                .map(|o| match o {
                    Obstacle::Circle { center_m, radius_m } => ring(*center_m, radius_m + sep),
                    Obstacle::Rectangle { x_m, y_m } => {
                        let (a, b, c, d) = (x_m[0] - sep, x_m[1] + sep, y_m[0] - sep, y_m[1] + sep);
                        [[a, c], [b, c], [b, d], [a, d], [a, c]]
                            .map(|p| [p[0] as f32, p[1] as f32])
                            .to_vec()
                    }
                })
                .collect();
            self.check(
                rec.log_static(
                    "map/obstacles/separation",
                    &LineStrips2D::new(rings)
                        .with_colors([rgba(RED)])
                        .with_radii([ui(1.0)]),
                ),
            )?;
        }
        // Every aircraft's goal (its centre before the jitter) in a multi-agent scenario; the
        // one goal otherwise.
        let goals: Vec<[f64; 2]> = if exp.scenario.is_multi() {
            (0..exp.scenario.aircraft.len())
                .map(|k| exp.scenario.aircraft_goal(k))
                .collect()
        } else {
            vec![exp.scenario.goal.position_m]
        };
        let labels: Vec<String> = if exp.scenario.is_multi() {
            (0..goals.len()).map(|k| format!("goal {k}")).collect()
        } else {
            vec!["goal".into()]
        };
        self.check(
            rec.log_static(
                "map/goal/region",
                &LineStrips2D::new(goals.iter().map(|&g| ring(g, exp.scenario.goal.radius_m)))
                    .with_colors([rgba(GREEN)])
                    .with_radii([ui(1.0)]),
            ),
        )?;
        self.check(
            rec.log_static(
                "map/goal/point",
                &Points2D::new(goals.iter().map(|g| [g[0] as f32, g[1] as f32]))
                    .with_radii([15.0])
                    .with_colors([rgba(GREEN)])
                    .with_labels(labels),
            ),
        )?;
        Ok(())
    }
}
