//! The slow end-to-end suites (`make test-e2e`; `test = false` in Cargo.toml): the
//! bad-input corpus, kill and resume, the no-op rerun, determinism.

#[path = "../it/support/mod.rs"]
mod support;

mod corpus;
mod determinism;
mod reliability_corpus;
mod reprocess_idempotent;
mod reprocess_kill;
