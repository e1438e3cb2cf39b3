//! Orbit bookkeeping (placeholder).
