//! MCAP logs ([`skillplan_sim::record`]): writing and reading needle demonstrations,
//! converting trial files, as thin wrappers. A trial is the `(n, 6)` float64 array of
//! [`crate::needle`].

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::PyDict;
use skillplan_sim::record::needle as rn;

use crate::errors::detached_sim;
use crate::needle::{PyLevel, trial_arg, trial_to_py};

fn stats_to_py<'py>(py: Python<'py>, s: &rn::WriteStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("messages", s.messages)?;
    d.set_item("steps", s.steps)?;
    d.set_item("bytes", s.bytes)?;
    Ok(d)
}

/// Writes a needle trial of `level` as an MCAP log (GIL released); `labels`, one action
/// name per row, override the predicates' labels. Returns `{messages, steps, bytes}`.
#[pyfunction]
#[pyo3(signature = (path, level, rows, labels=None))]
pub(crate) fn record_write_needle_trial<'py>(
    py: Python<'py>,
    path: PathBuf,
    level: &PyLevel,
    rows: &Bound<'_, PyAny>,
    labels: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyDict>> {
    let trial = trial_arg(rows, "rows")?;
    let lv = &level.inner;
    let s = detached_sim(py, || {
        let mut w = skillplan_sim::record::LogWriter::create(&path)?;
        rn::write_trial(&mut w, lv, &trial, labels.as_deref())?;
        let messages = w.messages();
        w.finish()?;
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        Ok(rn::WriteStats {
            messages,
            steps: trial.rows.len(),
            bytes,
        })
    })?;
    stats_to_py(py, &s)
}

/// Reads a needle demonstration from an MCAP log: `{level: NativeLevel, trial: (n, 6)
/// array, labels: [str], steps_expected: int or None, warning: str or None}` (the warning
/// says how much a damaged file lost).
#[pyfunction]
pub(crate) fn record_read_needle<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<Bound<'py, PyDict>> {
    let demo = detached_sim(py, || rn::read_trial(&path))?;
    let d = PyDict::new(py);
    d.set_item("warning", demo.warning(&path))?;
    d.set_item("trial", trial_to_py(py, &demo.trial)?)?;
    d.set_item("labels", &demo.labels)?;
    d.set_item("steps_expected", demo.steps_expected)?;
    d.set_item("level", Bound::new(py, PyLevel { inner: demo.level })?)?;
    Ok(d)
}

/// Converts a trial `.csv` to `.mcap` (needs `level`, the level file) or an `.mcap` to
/// `.csv` (writes the stored level to `level` if given). Returns `{steps, warning}`.
#[pyfunction]
#[pyo3(signature = (input, output, level=None))]
pub(crate) fn record_convert<'py>(
    py: Python<'py>,
    input: PathBuf,
    output: PathBuf,
    level: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let c = detached_sim(py, || rn::convert(&input, &output, level.as_deref()))?;
    let d = PyDict::new(py);
    d.set_item("steps", c.steps)?;
    d.set_item("warning", c.warning)?;
    Ok(d)
}

/// The channels of an MCAP log: `{channels: [(topic, schema, schema_encoding,
/// message_encoding, n_messages)], profile, warning}`.
#[pyfunction]
pub(crate) fn record_channels<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let log = detached_sim(py, || skillplan_sim::record::Log::read(&path))?;
    let mut counts = vec![0usize; log.channels.len()];
    for m in &log.messages {
        counts[m.channel] += 1;
    }
    let ch: Vec<(String, String, String, String, usize)> = log
        .channels
        .iter()
        .zip(counts)
        .map(|(c, n)| {
            (
                c.topic.clone(),
                c.schema_name.clone(),
                c.schema_encoding.clone(),
                c.message_encoding.clone(),
                n,
            )
        })
        .collect();
    let d = PyDict::new(py);
    d.set_item("channels", ch)?;
    d.set_item("profile", &log.profile)?;
    d.set_item(
        "warning",
        log.damage
            .as_ref()
            .map(|dm| format!("{}: {dm}", path.display())),
    )?;
    Ok(d)
}

/// Registers this module's functions.
pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(record_write_needle_trial, m)?)?;
    m.add_function(wrap_pyfunction!(record_read_needle, m)?)?;
    m.add_function(wrap_pyfunction!(record_convert, m)?)?;
    m.add_function(wrap_pyfunction!(record_channels, m)?)?;
    Ok(())
}
