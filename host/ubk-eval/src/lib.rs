//! ubk-eval: research code kept apart from the product.
//!
//! The BROAD evaluator ([`broad`]), the workplace's shared folder ([`shared_dir`]) and the
//! implementations of the `ubk bench …` and `ubk eval …` commands, one module per command,
//! each with its clap `Args` and a `run`. The `ubk` binary only dispatches to them; capturing,
//! solving and exporting need none of this (ubk-host does not depend on this crate).

pub mod bench_firmware;
pub mod bench_fusion;
pub mod bench_ik;
pub mod bench_pipeline;
pub mod bench_proto;
pub mod bench_solve;
pub mod broad;
pub mod eval_fusion;
pub mod eval_paper;

/// The workplace's shared folder (BROAD data, tools), read in place and never copied into the
/// repository: `UBK_SHARED_DIR` if set, else the repository's sibling `shared/`
/// (`repo_root/../shared`).
pub fn shared_dir(repo_root: &std::path::Path) -> std::path::PathBuf {
    match std::env::var_os("UBK_SHARED_DIR") {
        Some(dir) => std::path::PathBuf::from(dir),
        None => repo_root.join("../shared"),
    }
}
