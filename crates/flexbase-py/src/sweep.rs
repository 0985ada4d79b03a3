//! `sweep(scenario, set=…, sample=…, …)` and `sweep_merge(dirs, out)`: `flexbase sweep` and
//! `flexbase sweep merge` as functions. They call the CLI's own code
//! ([`flexbase_cli::sweep::run`], [`flexbase_cli::study::merge`]), so the files are the
//! command's, byte for byte, and bad input fails with the command's message.
//!
//! The GIL is released for the whole run (its thread pool and the files), so other Python
//! threads, and Ray's worker machinery, keep running. The lines the command prints on
//! stdout are off in the module ([`flexbase_cli::text::set_quiet`]); on stderr, progress
//! bars are drawn only when it is a terminal, as for the command, and the command's notice
//! that a previous run's outputs are replaced is kept.

use std::path::{Path, PathBuf};

use flexbase_cli::sweep::{self as cli_sweep, SweepArgs};
use flexbase_cli::{text, Failure};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;

/// A [`Failure`] as the exception the CLI's exit code stands for: bad input (2) is
/// `ValueError`, a failed run (1) [`errors::RunError`]; the message is the one the command
/// prints after `flexbase: error: `.
fn exception(failure: Failure) -> PyErr {
    let message = text::sanitize_error(&format!("{:#}", failure.error()));
    match failure {
        Failure::Input(_) => errors::value(message),
        Failure::Run(_) => errors::run(message),
    }
}

/// `--shard`: `"i/n"` as the flag takes it, or a tuple `(i, n)`.
#[derive(FromPyObject)]
pub enum ShardArg {
    /// `"i/n"`.
    Text(String),
    /// `(i, n)`, written as `"i/n"` for the command's parser.
    Pair(usize, usize),
}

/// Parses `dir/file` (JSON) with Python's `json` module; `None` when the file is absent.
fn read_json<'py>(py: Python<'py>, dir: &Path, file: &str) -> PyResult<Option<Bound<'py, PyAny>>> {
    let path = dir.join(file);
    if !path.is_file() {
        return Ok(None);
    }
    let text = errors::read_text(&path, file)?;
    Ok(Some(py.import("json")?.call_method1("loads", (text,))?))
}

/// The returned dict: `"dir"` (the directory written, str), `"sweep"` (its `sweep.json`)
/// and `"study"` (its `study.json`, or `None`).
fn result<'py>(py: Python<'py>, dir: &Path) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("dir", dir.to_string_lossy())?;
    d.set_item("sweep", read_json(py, dir, "sweep.json")?)?;
    d.set_item("study", read_json(py, dir, "study.json")?)?;
    Ok(d)
}

/// Runs `scenario` over a grid and/or sampled platforms, as `flexbase sweep` does, and
/// writes its files into `out` (`out/shard-i-of-n` for a shard).
///
/// The arguments after `scenario` are keywords, the command's flags: `set` a list of `--set KEY=V1,V2,…` (the grid is
/// their Cartesian product, the first key slowest), `sample` a list of `--sample KEY=DIST`
/// (`normal(μ, σ)`, `uniform(a, b)`, `lognormal(μ, σ)` in the key's unit), `samples` the
/// number of sampled platforms, `seed` the study's seed, `shard` `"i/n"` or `(i, n)`
/// (default: the Slurm array's task when `SLURM_ARRAY_TASK_ID` and `_COUNT` are set, else
/// the whole study), `threads` the worker threads (default: the CPUs), `force` to write
/// into a non-empty directory without flexbase output. `scenario` is a built-in name or a
/// `.toml` path (str or path); it is recorded in `sweep.json` as given, and shards merge
/// only with their own study, so give every shard, and a run to compare with, the same
/// string.
///
/// Returns a dict: `"dir"` (str, the directory written), `"sweep"` (the parsed
/// `sweep.json`) and `"study"` (the parsed `study.json` of a whole sampled study, else
/// `None`).
///
/// Raises `ValueError` for bad input (a flag, the scenario, a point, `out`) and
/// `flexbase.RunError` when runs failed (their files are written; `sweep.json` names the
/// failures), each with the command's message.
#[pyfunction]
#[pyo3(signature = (scenario, *, out, set=Vec::new(), sample=Vec::new(), samples=None, seed=1, shard=None, threads=None, force=false))]
pub fn sweep<'py>(
    py: Python<'py>,
    scenario: PathBuf,
    out: PathBuf,
    set: Vec<String>,
    sample: Vec<String>,
    samples: Option<usize>,
    seed: u64,
    shard: Option<ShardArg>,
    threads: Option<usize>,
    force: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let scenario = scenario
        .to_str()
        .ok_or_else(|| {
            errors::value(format!("scenario: `{}` is not valid UTF-8", scenario.display()))
        })?
        .to_string();
    let shard = shard.map(|s| match s {
        ShardArg::Text(text) => text,
        ShardArg::Pair(i, n) => format!("{i}/{n}"),
    });
    let args = SweepArgs {
        scenario,
        dirs: Vec::new(),
        set,
        sample,
        samples,
        seed,
        shard,
        out,
        force,
        threads,
    };
    let dir = py.detach(|| cli_sweep::run(&args)).map_err(exception)?;
    result(py, &dir)
}

/// Joins the shard directories `dirs` (any order) into `out`, as `flexbase sweep merge
/// DIR… --out OUT` does: the files the unsharded run writes, byte for byte, summary and
/// figures included. `force` as for [`sweep`].
///
/// Returns the dict [`sweep`] returns, for `out`. Raises `ValueError`, with the command's
/// message, for a directory that is not a shard, a shard given twice, missing shards,
/// shards of another study and an unfinished shard.
#[pyfunction]
#[pyo3(signature = (dirs, out, force=false))]
pub fn sweep_merge<'py>(
    py: Python<'py>,
    dirs: Vec<PathBuf>,
    out: PathBuf,
    force: bool,
) -> PyResult<Bound<'py, PyDict>> {
    py.detach(|| flexbase_cli::study::merge(&dirs, &out, force)).map_err(exception)?;
    result(py, &out)
}
