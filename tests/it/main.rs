//! Integration tests, one binary (faster to link): each module says what it covers.

mod util;

mod cli_data;
mod detector;
mod docs;
mod embed;
mod episodes;
mod eval_cli;
mod exit_codes;
mod explore;
mod factory;
mod faults;
mod glb_reader;
mod habitat;
mod info;
mod layering;
mod learning;
mod memory;
mod model;
mod mutation;
mod nav;
mod open_vocab;
mod scripts;
mod storeys;
mod synth_roundtrip;
mod train;
mod vision;
