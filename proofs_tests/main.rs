//! The theorem-level tests, linked as one test target (`cargo test --test
//! proofs`): each file of `proofs_tests/` is one module below, and the
//! helpers they share are in `common/`. A file must be declared here to be
//! compiled at all; [`every_file_of_proofs_tests_is_declared`] fails when
//! one is not. Run one file's tests with a filter on its module path, e.g.
//! `cargo test --test proofs verify_plans::`.
#![allow(non_snake_case)]

mod common;

mod campaigns;
mod chance_bound;
mod coincident_generators;
mod controller;
mod deployment;
mod experiment;
mod fast_routes;
mod fuzz;
mod geometry_chebyshev;
mod geometry_partition;
mod geometry_reference;
mod large_fleets;
mod library_inputs;
mod model_observer;
mod offset_free;
mod offset_free_runs;
mod prediction;
mod prop2_degenerate_edges;
mod qp_backends;
mod quadrotor;
mod runner;
mod safeguard;
mod scenario_inputs;
mod shards;
mod soft_constraints;
mod soft_policy;
mod tightening;
mod vehicles;
mod verify_coverage;
mod verify_plans;
mod verify_propositions;

use std::collections::BTreeSet;
use std::path::Path;

/// The modules that `source` declares with lines `mod name;` or
/// `pub mod name;`.
fn declared_modules(source: &str) -> BTreeSet<String> {
    source
        .lines()
        .filter_map(|line| {
            let line = line.trim();
            let line = line.strip_prefix("pub ").unwrap_or(line);
            Some(line.strip_prefix("mod ")?.strip_suffix(';')?.to_owned())
        })
        .collect()
}

/// The modules that the files of `dir` are, other than `root` (the file
/// that declares them): `name.rs`, and `name/` with a `mod.rs`.
fn module_files(dir: &Path, root: &str) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .filter_map(|path| {
            let name = path.file_name()?.to_str()?.to_owned();
            if path.is_dir() {
                path.join("mod.rs").is_file().then_some(name)
            } else if name == root {
                None
            } else {
                name.strip_suffix(".rs").map(str::to_owned)
            }
        })
        .collect()
}

/// Every `proofs_tests/*.rs` is declared as a module in this file and
/// every `proofs_tests/common/*.rs` in `common/mod.rs` (a file that is not
/// would silently never run), and every `*.proptest-regressions` file sits
/// beside the module whose failing cases it keeps.
#[test]
fn every_file_of_proofs_tests_is_declared() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("proofs_tests");
    let declared = declared_modules(include_str!("main.rs"));
    assert_eq!(
        module_files(&dir, "main.rs"),
        declared,
        "the files of proofs_tests/ and the modules declared in proofs_tests/main.rs differ"
    );
    assert_eq!(
        module_files(&dir.join("common"), "mod.rs"),
        declared_modules(include_str!("common/mod.rs")),
        "the files of proofs_tests/common/ and the modules declared in its mod.rs differ"
    );
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        if let Some(stem) = name.strip_suffix(".proptest-regressions") {
            assert!(
                declared.contains(stem),
                "proofs_tests/{name} belongs to no module of this target"
            );
        }
    }
}
