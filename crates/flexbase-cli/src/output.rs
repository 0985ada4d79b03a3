//! The `--out DIR` of `simulate`, `paper` and `sweep`: every file of a run is written into
//! a hidden staging directory inside DIR and moved into DIR by `rename` only once all of
//! them are complete, the run's record (`summary.json`, `sweep.json`) last.
//!
//! What this guarantees without catching a signal:
//! - an interrupted run (SIGINT, SIGKILL, a crash) never leaves a truncated `trace.csv`,
//!   a 0-byte PNG or a torn GIF in DIR: partial files exist only in
//!   `DIR/.flexbase-partial-<pid>/`, which the next run in DIR removes;
//! - DIR never shows a record of one run beside the files of another: committing removes
//!   the record of the previous run first and moves the new record in last, so an
//!   interruption during the (short) commit leaves files without a record, which does not
//!   look like a finished run;
//! - a failed run removes the previous run's outputs (listed in `DIR/.flexbase-outputs`),
//!   so they cannot be taken for this run's;
//! - a read-only DIR is found before anything runs (the staging directory is created up
//!   front), and a non-empty DIR that holds no flexbase output is refused unless `--force`.

use std::path::{Path, PathBuf};

use crate::failure::Failure;
use crate::text::quoted_path;

/// The list of files of the last committed run, one name a line.
pub const MANIFEST: &str = ".flexbase-outputs";

/// The staging directories' name prefix (a process id follows).
const STAGING_PREFIX: &str = ".flexbase-partial-";

/// Files whose presence marks a directory written by flexbase before manifests existed.
const RECORDS: [&str; 2] = ["summary.json", "sweep.json"];

/// An output directory being written; see the module docs.
pub struct Output {
    dir: PathBuf,
    staging: PathBuf,
    committed: bool,
}

impl Output {
    /// Prepares `dir` (created if missing): refuses a non-empty directory without
    /// flexbase output unless `force`, removes staging directories of dead runs, and
    /// creates this run's staging directory (so an unwritable `dir` fails here).
    pub fn prepare(dir: &Path, force: bool) -> Result<Self, Failure> {
        let shown = quoted_path(dir);
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::input(format!("--out {shown}: cannot create it: {e}")))?;
        let entries = std::fs::read_dir(dir)
            .map_err(|e| Failure::input(format!("--out {shown}: cannot read it: {e}")))?;
        let mut foreign = false;
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if let Some(pid) = name.strip_prefix(STAGING_PREFIX) {
                if !process_alive(pid) {
                    let _ = std::fs::remove_dir_all(entry.path());
                }
                continue;
            }
            if name != MANIFEST && !RECORDS.contains(&name.as_str()) {
                foreign = true;
            }
        }
        let ours = dir.join(MANIFEST).exists() || RECORDS.iter().any(|r| dir.join(r).exists());
        if foreign && !ours {
            if !force {
                return Err(Failure::input(format!(
                    "--out {shown}: the directory is not empty and holds no flexbase output \
                     (no {MANIFEST}, summary.json or sweep.json); choose an empty or new \
                     directory, or pass --force to write into it anyway"
                )));
            }
        } else if ours {
            eprintln!("flexbase: replacing the outputs of the previous run in {shown}");
        }
        let staging = dir.join(format!("{STAGING_PREFIX}{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&staging);
        std::fs::create_dir(&staging)
            .map_err(|e| Failure::input(format!("--out {shown}: cannot write into it: {e}")))?;
        Ok(Self { dir: dir.to_path_buf(), staging, committed: false })
    }

    /// The directory to write this run's files into (the staging directory).
    pub fn staging(&self) -> &Path {
        &self.staging
    }

    /// Moves every staged file into the directory, `record` last, after removing the
    /// previous run's files; then removes the staging directory.
    pub fn commit(mut self, record: &str) -> Result<(), Failure> {
        let io = |what: &str, e: std::io::Error| {
            Failure::run(format!("--out {}: {what}: {e}", quoted_path(&self.dir)))
        };
        let mut names: Vec<String> = std::fs::read_dir(&self.staging)
            .map_err(|e| io("cannot list the staged files", e))?
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names.retain(|n| n != record);
        self.remove_previous();
        for name in &names {
            std::fs::rename(self.staging.join(name), self.dir.join(name))
                .map_err(|e| io(&format!("cannot move `{name}` into place"), e))?;
        }
        let mut listed = names.clone();
        if self.staging.join(record).exists() {
            listed.push(record.to_string());
        }
        let manifest = self.staging.join(MANIFEST);
        std::fs::write(&manifest, listed.join("\n") + "\n")
            .map_err(|e| io("cannot write the output list", e))?;
        std::fs::rename(&manifest, self.dir.join(MANIFEST))
            .map_err(|e| io("cannot move the output list into place", e))?;
        if self.staging.join(record).exists() {
            std::fs::rename(self.staging.join(record), self.dir.join(record))
                .map_err(|e| io(&format!("cannot move `{record}` into place"), e))?;
        }
        self.committed = true;
        let _ = std::fs::remove_dir_all(&self.staging);
        Ok(())
    }

    /// Removes the previous run's outputs: its records first, then the files its manifest
    /// lists (plain names only), then the manifest.
    fn remove_previous(&self) {
        for record in RECORDS {
            let _ = std::fs::remove_file(self.dir.join(record));
        }
        if let Ok(list) = std::fs::read_to_string(self.dir.join(MANIFEST)) {
            for name in list.lines() {
                let plain = !name.is_empty()
                    && Path::new(name).file_name().map(|f| f == name).unwrap_or(false)
                    && !name.starts_with('.');
                if plain {
                    let _ = std::fs::remove_file(self.dir.join(name));
                }
            }
        }
        let _ = std::fs::remove_file(self.dir.join(MANIFEST));
    }
}

impl Drop for Output {
    /// A run that ends without committing (an error) leaves neither its partial files
    /// nor the previous run's outputs, which would pass for this run's.
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
            self.remove_previous();
        }
    }
}

/// Whether process `pid` (decimal text) still runs; `false` for anything else. Linux's
/// `/proc`; where it does not exist every staging directory counts as abandoned.
fn process_alive(pid: &str) -> bool {
    !pid.is_empty()
        && pid.bytes().all(|b| b.is_ascii_digit())
        && Path::new("/proc").join(pid).exists()
}
