//! The `straight` baseline: turn toward the goal as fast as allowed, cruise at the initial
//! speed. From the initial heading (at the goal) it flies the straight segment.

use crate::agents::Policy;
use crate::sim::{UasEnv, wrap_angle};

/// Fly at the goal, ignore every hazard.
#[derive(Debug, Clone, Copy, Default)]
pub struct Straight;

impl Policy for Straight {
    fn name(&self) -> String {
        "straight".into()
    }

    fn fork(&self) -> Option<Box<dyn Policy + Send>> {
        Some(Box::new(*self))
    }

    fn act(&mut self, env: &UasEnv, _obs: &[f32], action: &mut [f32]) {
        let to_goal = env.goal() - env.position();
        let error = wrap_angle(to_goal.y.atan2(to_goal.x) - env.heading());
        action[0] = env.heading_action(error);
        if action.len() > 1 {
            action[1] = env.speed_action(env.scenario().dynamics.initial_speed_mps as f32);
        }
    }
}
