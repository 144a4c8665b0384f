//! Every integration test of polarad in one test binary, one module per file of tests/:
//! the library is linked once instead of once per file, code shared by the files is
//! compiled once, and the tests of all files share the test threads. Run one file's tests
//! with `cargo test --release --test integration NAME::` (e.g. `hierarchical::`), one test
//! with its path (`cargo test --release --test integration solvers::gmres`). tests/mpi.rs
//! (cargo feature `mpi`) is a test binary of its own.

mod common;

mod adjoint;
mod algebra;
mod attached_occluders;
mod benchmark_cases;
mod cli;
mod cli_reference;
mod closed_box;
mod clusters;
mod compare;
mod dense_error_columns;
mod estimators;
mod example_scenes;
mod export;
mod form_factors;
mod frames;
mod fresnel_table;
mod fuzz_agreement;
mod fuzz_inputs;
mod fuzz_scene;
mod hierarchical;
mod hierarchical_family;
mod hostile;
mod hostile_numerics;
mod luminaire_geometry;
mod montecarlo;
mod output_sets;
mod photometry;
mod process_words;
mod radiosity;
mod scene_validation;
mod shaft;
mod solvers;
mod suite;
mod sweep;
mod target_err;
mod target_unlit;
mod work_plane;
