//! SAC's own columns of the training log (after the core metrics every algorithm reports,
//! [`crate::agents::log::CORE`]), each defined once here. Losses are means over the
//! iteration's gradient steps (absent before learning starts).

use crate::agents::log::series;

crate::metric_table! {
    /// SAC's metrics of one iteration.
    SacMetrics, METRICS;
    qf_loss: "critic loss ½·Σᵢ mean (Qᵢ(s, a) − y)², mean over the iteration's gradient steps",
        series("Losses", [148, 103, 189]), wall_clock = false;
    actor_loss: "actor loss mean(α·log π(ã|s) − minᵢ Qᵢ(s, ã)), same averaging",
        series("Losses", [214, 39, 40]), wall_clock = false;
    alpha: "entropy coefficient α used by the iteration's last gradient step",
        series("Entropy", [31, 119, 180]), wall_clock = false;
    alpha_loss: "entropy-coefficient loss −log α · mean(log π + H̄), mean over the gradient steps",
        series("Entropy", [23, 190, 207]), wall_clock = false;
    entropy_estimate: "the policy's entropy estimate −mean log π(ã|s) on the sampled batches (nats)",
        series("Entropy", [140, 86, 75]), wall_clock = false;
    q_mean: "mean Q1(s, a) over the sampled batches",
        series("Q values", [44, 160, 44]), wall_clock = false;
    gradient_steps: "gradient steps taken so far",
        series("Optimisation", [127, 127, 127]), wall_clock = false;
    replay_size: "transitions in the replay buffer",
        series("Optimisation", [188, 189, 34]), wall_clock = false;
}
