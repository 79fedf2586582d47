//! The sans-IO pipeline core.

pub mod clock;
pub mod node;
