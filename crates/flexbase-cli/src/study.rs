//! The outputs of a sweep or sampled study, and `flexbase sweep merge DIR… --out DIR`.
//!
//! Every output is written from the `sweep.json` document and the CSV rows alone, so a
//! merge of shards, which has only the shards' files, writes the same bytes as the
//! unsharded run (`serde_json`'s `float_roundtrip` re-reads every number exactly).
//!
//! A sampled study also gets `study.json` and `study.md`: per controller variant, the
//! 5/50/95/99th percentiles (linear interpolation between order statistics) of e_t (m),
//! |e_r| (rad; e_r is signed on a planar task) and ‖x_b − x̄_b‖ (the Euclidean norm over the base coordinates, m or rad)
//! over its successful runs, and the fractions of runs that failed or whose platform
//! breaks Assumption 1 or 2; and `study_cdf.png/.svg`, the empirical distribution of e_t.

use std::path::{Path, PathBuf};

use flexbase::sampling::{Distribution, MatrixNormal, SampleAxis, Study};
use flexbase::sweep::SweepAxis;
use serde_json::{json, Value};

use crate::failure::Failure;
use crate::figures::{self, Series};
use crate::identify::matrix_rows;
use crate::scenario_arg;
use crate::simulate::write_json;

/// The percentiles a study reports.
const PERCENTILES: [f64; 4] = [5.0, 50.0, 95.0, 99.0];

/// `normal(1, 0.1)` etc., as the flag takes it.
pub fn describe_distribution(d: &Distribution) -> String {
    match *d {
        Distribution::Normal { mean, std_dev } => format!("normal({mean}, {std_dev})"),
        Distribution::Uniform { low, high } => format!("uniform({low}, {high})"),
        Distribution::LogNormal { log_mean, log_std_dev } => {
            format!("lognormal({log_mean}, {log_std_dev})")
        }
        _ => format!("{d:?}"),
    }
}

/// The `--sample` flags: scalar `KEY=DIST` and at most one `KEY=identify(PATH)`, a
/// multivariate normal over the matrix key from an `identify.json` ([`MatrixNormal`]).
/// `flag` prefixes messages (`--sample`, or `sweep merge: ` for a rebuilt study).
pub fn parse_samples(
    flags: &[String],
    flag: &str,
) -> Result<(Vec<SampleAxis>, Option<MatrixNormal>), Failure> {
    let mut scalars = Vec::new();
    let mut matrix: Option<MatrixNormal> = None;
    for a in flags {
        let identify = a.split_once('=').and_then(|(key, dist)| {
            let path = dist.trim().strip_prefix("identify(")?.strip_suffix(')')?;
            Some((key.trim(), path.trim()))
        });
        let Some((key, path)) = identify else {
            scalars.push(SampleAxis::parse(a).map_err(|e| Failure::input(format!("{flag} {e}")))?);
            continue;
        };
        if let Some(m) = &matrix {
            return Err(Failure::input(format!(
                "{flag} `{a}`: one identify(...) key per study (`{}` is sampled already)",
                m.key()
            )));
        }
        matrix = Some(read_identify(key, path, flag)?);
    }
    Ok((scalars, matrix))
}

/// The multivariate normal of `key` from the `identify.json` at `path`.
fn read_identify(key: &str, path: &str, flag: &str) -> Result<MatrixNormal, Failure> {
    let text = crate::model_arg::read(Path::new(path), "identify.json")?;
    let bad = |m: String| Failure::input(format!("{flag} `{key}=identify({path})`: {m}"));
    let doc: Value = serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let strings = |field: &str| -> Result<Vec<String>, Failure> {
        doc[field]
            .as_array()
            .and_then(|a| {
                a.iter()
                    .map(|v| v.as_str().or_else(|| v["name"].as_str()).map(String::from))
                    .collect()
            })
            .ok_or_else(|| bad(format!("`{field}`: expected a list of names")))
    };
    let matrix = |field: &str| -> Result<nalgebra::DMatrix<f64>, Failure> {
        let rows: Vec<Vec<f64>> = serde_json::from_value(doc[field].clone())
            .map_err(|e| bad(format!("`{field}`: expected rows of numbers ({e})")))?;
        let n = rows.len();
        if rows.iter().any(|r| r.len() != n) {
            return Err(bad(format!("`{field}`: not square")));
        }
        Ok(nalgebra::DMatrix::from_fn(n, n, |i, j| rows[i][j]))
    };
    MatrixNormal::new(
        key,
        path,
        &strings("base_joints")?,
        matrix("stiffness")?,
        &strings("parameters")?,
        matrix("covariance")?,
    )
    .map_err(|e| Failure::input(format!("{flag} {e}")))
}

/// The `sampled` object of `sweep.json` and `study.json`: key → distribution.
pub fn sampled_description(study: &Study) -> serde_json::Map<String, Value> {
    let mut map: serde_json::Map<String, Value> = study
        .sampled()
        .iter()
        .map(|s| (s.key.clone(), json!(describe_distribution(&s.distribution))))
        .collect();
    if let Some(m) = study.matrix() {
        map.insert(m.key().to_string(), describe_matrix(m));
    }
    map
}

/// How `sweep.json` and `study.json` describe a matrix key's distribution: its source,
/// entries, mean and covariance (so shards of studies over different files differ).
pub fn describe_matrix(m: &MatrixNormal) -> Value {
    json!({
        "distribution": format!("identify({})", m.source()),
        "entries": m.names(),
        "mean": matrix_rows(m.mean()),
        "covariance": matrix_rows(m.covariance()),
    })
}

/// Writes `sweep.csv` and `sweep.json` into `out`; for a whole study (not a shard) also
/// the figure and, when sampled, the study summary.
pub fn write_outputs(
    out: &Path,
    study: &Study,
    header: &str,
    rows: &[&str],
    doc: &Value,
) -> Result<(), Failure> {
    let mut text =
        String::with_capacity(header.len() + rows.iter().map(|r| r.len() + 1).sum::<usize>() + 1);
    text.push_str(header);
    text.push('\n');
    for row in rows {
        text.push_str(row);
        text.push('\n');
    }
    let csv = out.join("sweep.csv");
    std::fs::write(&csv, text)
        .map_err(|e| Failure::run(format!("cannot write `{}`: {e}", csv.display())))?;
    write_json(&out.join("sweep.json"), doc)?;
    if doc.get("shard").is_some() {
        return Ok(());
    }
    let runs = doc["runs"].as_array().map_or(&[][..], |r| r.as_slice());
    let name = doc["scenario"].as_str().unwrap_or("scenario");
    if !study.axes().is_empty() {
        let e_t: Vec<Option<f64>> = runs.iter().map(|r| ok_number(r, "e_t")).collect();
        crate::sweep::figure(out, name, study, &e_t)?;
    }
    if study.is_sampled() {
        let summary = summarise(name, study, runs);
        write_json(&out.join("study.json"), &summary)?;
        let md = out.join("study.md");
        std::fs::write(&md, markdown(&summary))
            .map_err(|e| Failure::run(format!("cannot write `{}`: {e}", md.display())))?;
        cdf_figure(out, name, runs)?;
    }
    Ok(())
}

/// `steady_state.<key>` of a successful run.
fn ok_number(run: &Value, key: &str) -> Option<f64> {
    (run["status"] == "ok").then(|| run["steady_state"][key].as_f64()).flatten()
}

/// ‖x_b − x̄_b‖ of a successful run.
fn base_error(run: &Value) -> Option<f64> {
    if run["status"] != "ok" {
        return None;
    }
    let s = &run["steady_state"];
    let (a, b) = (s["x_b"].as_array()?, s["x_b_estimate"].as_array()?);
    let mut sum = 0.0;
    for (x, y) in a.iter().zip(b) {
        sum += (x.as_f64()? - y.as_f64()?).powi(2);
    }
    Some(sum.sqrt())
}

/// The variant a run belongs to: `proposed (N = 3)`, `reference`, `ideal`.
fn variant_label(run: &Value) -> String {
    let controller = run["controller"].as_str().unwrap_or("?");
    match (controller, run["iterations"].as_u64()) {
        ("proposed", Some(n)) => format!("proposed (N = {n})"),
        _ => controller.to_string(),
    }
}

/// The `p`-th percentile (0–100) of sorted finite values, interpolating linearly between
/// order statistics (Hyndman and Fan's type 7); `None` for no values.
fn percentile(sorted: &[f64], p: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let h = (n - 1) as f64 * p / 100.0;
    let (lo, frac) = (h.floor() as usize, h - h.floor());
    let hi = (lo + 1).min(n - 1);
    Some(sorted[lo] + frac * (sorted[hi] - sorted[lo]))
}

fn sorted(values: impl Iterator<Item = Option<f64>>) -> Vec<f64> {
    let mut v: Vec<f64> = values.flatten().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

fn percentiles(sorted: &[f64]) -> Value {
    PERCENTILES
        .iter()
        .map(|&p| (format!("p{p}"), json!(percentile(sorted, p))))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// Runs grouped by variant, in order of first appearance.
fn by_variant(runs: &[Value]) -> Vec<(String, Vec<&Value>)> {
    let mut groups: Vec<(String, Vec<&Value>)> = Vec::new();
    for run in runs {
        let label = variant_label(run);
        match groups.iter_mut().find(|(l, _)| *l == label) {
            Some((_, g)) => g.push(run),
            None => groups.push((label, vec![run])),
        }
    }
    groups
}

/// The `study.json` document.
fn summarise(name: &str, study: &Study, runs: &[Value]) -> Value {
    let variants: Vec<Value> = by_variant(runs)
        .into_iter()
        .map(|(label, group)| {
            let n = group.len();
            let failed = group.iter().filter(|r| r["status"] != "ok").count();
            let fails = |k: &str| {
                group.iter().filter(|r| r["assumptions_on_plant"][k] == Value::Bool(false)).count()
            };
            let unchecked = group.iter().filter(|r| r["assumptions_on_plant"].is_null()).count();
            let fraction = |k: usize| k as f64 / n as f64;
            let (a1, a2) = (fails("assumption1"), fails("assumption2"));
            json!({
                "variant": label,
                "runs": n,
                "failed": failed,
                "fraction_failed": fraction(failed),
                "assumption1_fails": a1,
                "fraction_assumption1_fails": fraction(a1),
                "assumption2_fails": a2,
                "fraction_assumption2_fails": fraction(a2),
                "assumptions_unchecked": unchecked,
                "e_t_m": percentiles(&sorted(group.iter().map(|r| ok_number(r, "e_t")))),
                "e_r_rad": percentiles(&sorted(
                    group.iter().map(|r| ok_number(r, "e_r").map(f64::abs))
                )),
                "base_estimate_error": percentiles(&sorted(group.iter().map(|r| base_error(r)))),
            })
        })
        .collect();
    json!({
        "scenario": name,
        "runs": runs.len(),
        "samples": study.samples(),
        "seed": study.seed(),
        "grid": study.axes().iter().map(|a| a.key.as_str()).collect::<Vec<_>>(),
        "sampled": sampled_description(study),
        "percentiles": PERCENTILES,
        "assumptions": "Assumptions 1 and 2 checked on each sampled plant (its K_b and masses) with the controller's task and gains: 100 configurations per target, base box ±0.05, seed 2006",
        "variants": variants,
    })
}

fn fmt(x: &Value) -> String {
    x.as_f64().map_or("–".into(), |x| format!("{x:.3e}"))
}

/// `study.md`: the summary as tables.
fn markdown(summary: &Value) -> String {
    let mut md = format!(
        "# Study of `{}`: {} runs, {} samples (seed {})\n\nSampled: {}.\n\n",
        summary["scenario"].as_str().unwrap_or("?"),
        summary["runs"],
        summary["samples"],
        summary["seed"],
        summary["sampled"]
            .as_object()
            .map(|m| m
                .iter()
                .map(|(k, v)| format!(
                    "`{k}` ~ {}",
                    v.as_str().or_else(|| v["distribution"].as_str()).unwrap_or("?")
                ))
                .collect::<Vec<_>>()
                .join(", "))
            .unwrap_or_default()
    );
    let variants = summary["variants"].as_array().map_or(&[][..], |v| v.as_slice());
    for (title, key) in [
        ("Steady-state translational error e_t (m)", "e_t_m"),
        ("Steady-state orientation error |e_r| (rad)", "e_r_rad"),
        ("Base estimate error ‖x_b − x̄_b‖ (m or rad)", "base_estimate_error"),
    ] {
        md += &format!("## {title}\n\n| variant | p5 | p50 | p95 | p99 |\n|---|---|---|---|---|\n");
        for v in variants {
            let p = &v[key];
            md += &format!(
                "| {} | {} | {} | {} | {} |\n",
                v["variant"].as_str().unwrap_or("?"),
                fmt(&p["p5"]),
                fmt(&p["p50"]),
                fmt(&p["p95"]),
                fmt(&p["p99"])
            );
        }
        md.push('\n');
    }
    md += "## Failures\n\n| variant | runs | failed | Assumption 1 fails | Assumption 2 fails |\n|---|---|---|---|---|\n";
    for v in variants {
        let pct = |k: &str| format!("{:.1} %", 100.0 * v[k].as_f64().unwrap_or(f64::NAN));
        md += &format!(
            "| {} | {} | {} | {} | {} |\n",
            v["variant"].as_str().unwrap_or("?"),
            v["runs"],
            pct("fraction_failed"),
            pct("fraction_assumption1_fails"),
            pct("fraction_assumption2_fails")
        );
    }
    md += &format!("\n{}.\n", summary["assumptions"].as_str().unwrap_or(""));
    md
}

/// `study_cdf.png/.svg`: per variant, the sorted e_t against the fraction of runs at or
/// below it (the empirical CDF with its axes exchanged, so e_t can be on a log axis).
fn cdf_figure(out: &Path, name: &str, runs: &[Value]) -> Result<(), Failure> {
    let groups: Vec<(String, Vec<f64>, Vec<f64>)> = by_variant(runs)
        .into_iter()
        .map(|(label, group)| {
            let e = sorted(group.iter().map(|r| ok_number(r, "e_t")));
            let n = e.len() as f64;
            let f: Vec<f64> = (1..=e.len()).map(|k| k as f64 / n).collect();
            (label, f, e)
        })
        .collect();
    let series: Vec<Series> = groups
        .iter()
        .map(|(label, f, e)| Series { label: label.clone(), x: f, y: e, dashed: false })
        .collect();
    let title = format!("{name}: steady-state error over {} sampled runs", runs.len());
    figures::line_plot(
        &out.join("study_cdf"),
        &title,
        "empirical distribution of e_t per controller variant: the fraction of successful runs with e_t at or below the curve",
        "fraction of runs",
        "e_t [m]",
        &series,
        true,
    )
    .map_err(|e| Failure::Run(e.context("writing the study figure")))
}

/// Reads `dir/file`, naming the file in the error.
fn read(dir: &Path, file: &str) -> Result<String, Failure> {
    let path = dir.join(file);
    std::fs::read_to_string(&path)
        .map_err(|e| Failure::input(format!("sweep merge: cannot read `{}`: {e}", path.display())))
}

/// `flexbase sweep merge DIR… --out OUT`: joins the shard directories into the files the
/// unsharded run writes (staged and moved into `out` as a run's outputs are, see
/// [`crate::output`]; `force` as for a run). Refuses a directory that is not a shard, shards of different
/// studies or shard counts, a shard given twice and missing shards.
pub fn merge(dirs: &[PathBuf], out: &Path, force: bool) -> Result<(), Failure> {
    if dirs.is_empty() {
        return Err(Failure::input("sweep merge: give the shard directories to merge"));
    }
    struct Part {
        dir: PathBuf,
        index: usize,
        start: usize,
        end: usize,
        doc: Value,
        rows: Vec<String>,
        header: String,
    }
    let mut parts: Vec<Part> = Vec::new();
    let mut reference: Option<(PathBuf, Value, usize, usize)> = None;
    for dir in dirs {
        let mut doc: Value = serde_json::from_str(&read(dir, "sweep.json")?).map_err(|e| {
            Failure::input(format!("sweep merge: `{}/sweep.json`: {e}", dir.display()))
        })?;
        let shard = doc.as_object_mut().and_then(|o| o.remove("shard")).ok_or_else(|| {
            Failure::input(format!(
                "sweep merge: `{}` is not a shard (its sweep.json has no `shard`)",
                dir.display()
            ))
        })?;
        let field = |k: &str| shard[k].as_u64().map(|x| x as usize);
        let (Some(index), Some(count), Some(total), Some(start), Some(end)) =
            (field("index"), field("count"), field("total"), field("start"), field("end"))
        else {
            return Err(Failure::input(format!(
                "sweep merge: `{}/sweep.json`: malformed `shard` {shard}",
                dir.display()
            )));
        };
        let mut described = doc.clone();
        described["runs"] = Value::Null;
        match &reference {
            None => reference = Some((dir.clone(), described, count, total)),
            Some((first, r, c, t)) => {
                if (*c, *t) != (count, total) {
                    return Err(Failure::input(format!(
                        "sweep merge: `{}` is shard {index} of {count} ({total} points), but `{}` is of {c} ({t} points)",
                        dir.display(),
                        first.display()
                    )));
                }
                if *r != described {
                    let key = r
                        .as_object()
                        .into_iter()
                        .flatten()
                        .find(|(k, v)| described.get(k.as_str()) != Some(v))
                        .map_or("?".to_string(), |(k, _)| k.clone());
                    return Err(Failure::input(format!(
                        "sweep merge: `{}` is a shard of another study than `{}` (`{key}` differs)",
                        dir.display(),
                        first.display()
                    )));
                }
            }
        }
        if let Some(other) = parts.iter().find(|p| p.index == index) {
            return Err(Failure::input(format!(
                "sweep merge: shard {index} of {count} given twice (`{}` and `{}`)",
                other.dir.display(),
                dir.display()
            )));
        }
        let csv = read(dir, "sweep.csv")?;
        let mut lines = csv.lines();
        let header = lines.next().unwrap_or_default().to_string();
        let rows: Vec<String> = lines.map(String::from).collect();
        let runs = doc["runs"].as_array().map_or(0, |r| r.len());
        if runs != end - start || rows.len() != end - start {
            return Err(Failure::input(format!(
                "sweep merge: `{}` should hold points {start}..{end} but has {runs} runs and {} CSV rows (an unfinished shard?)",
                dir.display(),
                rows.len()
            )));
        }
        parts.push(Part { dir: dir.clone(), index, start, end, doc, rows, header });
    }
    let (_, _, count, total) = reference.expect("at least one directory");
    let missing: Vec<String> = (0..count)
        .filter(|i| !parts.iter().any(|p| p.index == *i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(Failure::input(format!(
            "sweep merge: missing shard{} {} of {count}",
            if missing.len() == 1 { "" } else { "s" },
            missing.join(", ")
        )));
    }
    parts.sort_by_key(|p| p.index);
    let mut next = 0;
    for p in &parts {
        if p.start != next || p.header != parts[0].header {
            return Err(Failure::input(format!(
                "sweep merge: `{}` does not continue the previous shard (points {}..{}, expected from {next}, or another CSV header)",
                p.dir.display(),
                p.start,
                p.end
            )));
        }
        next = p.end;
    }
    if next != total {
        return Err(Failure::input(format!(
            "sweep merge: the shards hold {next} of {total} points"
        )));
    }

    let study = rebuild_study(&parts[0].doc)?;
    let mut doc = parts[0].doc.clone();
    doc["runs"] = Value::Array(
        parts.iter().flat_map(|p| p.doc["runs"].as_array().cloned().unwrap_or_default()).collect(),
    );
    let rows: Vec<&str> = parts.iter().flat_map(|p| p.rows.iter().map(String::as_str)).collect();
    let output = crate::output::Output::prepare(out, force)?;
    write_outputs(output.staging(), &study, &parts[0].header, &rows, &doc)?;
    output.commit("sweep.json")?;
    println!("merged {count} shards ({total} runs) into {}", out.display());
    Ok(())
}

/// The study a shard's `sweep.json` describes, from its scenario (which must still read
/// the same: its FNV-1a hash is compared) and its flags.
fn rebuild_study(doc: &Value) -> Result<Study, Failure> {
    let s = &doc["study"];
    let source = s["source"].as_str().unwrap_or_default();
    let (text, _, label) = scenario_arg::read(source)
        .map_err(|_| Failure::input(format!("sweep merge: cannot re-read the scenario `{source}` the shards ran (run merge where the scenario path is valid)")))?;
    let hash = format!("{:016x}", crate::sweep::fnv1a(text.as_bytes()));
    if s["scenario_fnv1a"].as_str() != Some(hash.as_str()) {
        return Err(Failure::input(format!(
            "sweep merge: {label} changed since the shards ran (its hash is {hash}, the shards' {})",
            s["scenario_fnv1a"]
        )));
    }
    let strings = |k: &str| -> Vec<String> {
        s[k].as_array().into_iter().flatten().filter_map(|v| v.as_str().map(String::from)).collect()
    };
    let bad = |e: String| Failure::input(format!("sweep merge: {e}"));
    let axes = strings("set")
        .iter()
        .map(|a| SweepAxis::parse(a).map_err(|e| bad(e.to_string())))
        .collect::<Result<Vec<_>, _>>()?;
    let (sampled, matrix) = parse_samples(&strings("sample"), "sweep merge: --sample")?;
    if let Some(m) = &matrix {
        if doc["sampled"][m.key()] != describe_matrix(m) {
            return Err(bad(format!(
                "`{}` changed since the shards ran (its mean or covariance differs)",
                m.source()
            )));
        }
    }
    let samples = doc["samples"].as_u64().unwrap_or(1) as usize;
    let seed = doc["seed"].as_u64().unwrap_or(1);
    Study::with_matrix(&text, axes, sampled, matrix, samples, seed).map_err(|e| bad(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::percentile;

    #[test]
    fn percentiles_interpolate_between_order_statistics() {
        let v: Vec<f64> = (0..=100).map(f64::from).collect();
        for p in [0.0, 5.0, 50.0, 95.0, 99.0, 100.0] {
            assert_eq!(percentile(&v, p), Some(p));
        }
        assert_eq!(percentile(&[1.0, 2.0], 50.0), Some(1.5));
        assert_eq!(percentile(&[3.0], 99.0), Some(3.0));
        assert_eq!(percentile(&[], 50.0), None);
    }
}
