//! The numeric building blocks every trainer shares: an MLP as a burn module (checkpoints,
//! autodiff), as flat buffers with batched forward and backward passes on fixed-order
//! kernels (the fast training paths), and as a plain-Rust forward pass (evaluation,
//! onboard); Adam over flat buffers with burn's arithmetic; a team of spinning threads.

pub mod adam;
pub mod flat;
pub(crate) mod kernels;
pub mod module;
pub mod plain;
pub mod team;
