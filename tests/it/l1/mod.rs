//! The L1 reader: contract §5 bad inputs, the fast chunk reader, an independent writer.

mod bad_inputs;
mod chunk_read;
mod independent_writer;
