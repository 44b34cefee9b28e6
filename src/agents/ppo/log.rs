//! PPO's own columns of the training log (after the core metrics every algorithm reports,
//! [`crate::agents::log::CORE`]), each defined once here.

use crate::agents::log::series;

crate::metric_table! {
    /// PPO's metrics of one iteration.
    PpoMetrics, METRICS;
    policy_loss: "clipped surrogate loss, mean over the last epoch's minibatches",
        series("Losses", [214, 39, 40]), wall_clock = false;
    value_loss: "value loss (½·squared error, clipped if enabled), same averaging",
        series("Losses", [148, 103, 189]), wall_clock = false;
    entropy: "Gaussian policy entropy (nats)",
        series("Policy statistics", [140, 86, 75]), wall_clock = false;
    approx_kl: "approximate KL(old‖new), k3 estimator, last epoch",
        series("Policy statistics", [227, 119, 194]), wall_clock = false;
    clip_fraction: "share of samples whose ratio left [1−ε, 1+ε], last epoch",
        series("Policy statistics", [127, 127, 127]), wall_clock = false;
    explained_variance: "1 − Var(returns − values) / Var(returns) of the rollout",
        series("Policy statistics", [188, 189, 34]), wall_clock = false;
    learning_rate: "Adam learning rate used in this iteration",
        series("Optimisation", [31, 119, 180]), wall_clock = false;
    grad_norm: "global gradient norm before clipping, mean over the iteration's minibatch steps",
        series("Optimisation", [23, 190, 207]), wall_clock = false;
    action_std: "standard deviation of the Gaussian policy after the update, mean over action components",
        series("Optimisation", [90, 90, 90]), wall_clock = false;
}
