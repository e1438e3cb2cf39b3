//! Reprocess runs: incremental reprocessing, one pass against the stages one by one,
//! and the cluster task graph.

mod incremental;
mod one_pass;
mod plan_tasks;
