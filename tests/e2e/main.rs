//! The slow end-to-end suites (`make test-e2e`; `test = false` in Cargo.toml): the
//! bad-input corpus, kill and resume, the no-op rerun, determinism.

#[path = "../it/support/mod.rs"]
mod support;

mod corpus;
mod determinism;
mod reliability_corpus;
mod reprocess_idempotent;
mod reprocess_kill;

use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

/// `determinism` sets SOURCE_DATE_EPOCH in this process, which a run in this process
/// reads: it takes this lock to write, the tests that run the pipeline in-process take
/// it to read (until the pipeline takes the time as a value).
static SOURCE_DATE_EPOCH: RwLock<()> = RwLock::new(());

/// Held while a test runs the pipeline in this process.
fn env_read() -> RwLockReadGuard<'static, ()> {
    SOURCE_DATE_EPOCH.read().unwrap_or_else(|e| e.into_inner())
}

/// Held while a test changes the environment of this process.
fn env_write() -> RwLockWriteGuard<'static, ()> {
    SOURCE_DATE_EPOCH.write().unwrap_or_else(|e| e.into_inner())
}
