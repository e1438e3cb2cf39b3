//! The integration tests of `make test`, in one binary (one link, not forty), in
//! modules by subject. The slow suites are in `tests/e2e`; a test that needs its
//! process to itself is a binary of its own beside this one (tests/*.rs).

mod support;

mod architecture;
mod calibrate;
mod catalogue;
mod cdf;
mod cli;
mod l1;
mod offsets;
mod orbit;
mod pipeline;
mod plot;
mod products;
mod provenance;
mod sim;
mod spincal;
mod table;
mod tempmodel;
