//! Reprocess runs: incremental reprocessing and the cluster task graph.

mod incremental;
mod plan_tasks;
