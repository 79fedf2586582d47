//! The pipeline's integration tests, in one binary (one link of tract instead of one per
//! file): the learned estimators against independent references, and the pipeline driven
//! by the simulator, alone and on a hub.

mod hub_timing;
mod learned_batched;
mod learned_estimators;
mod learned_fallback;
mod learned_fixtures;
mod learned_metadata;
mod learned_support;
mod pipeline_sim;
