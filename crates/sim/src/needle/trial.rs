//! Trials: the game's recording `trial_<L>_<unix-ms>.csv` of one attempt.
//!
//! No header; one row per tick while the finger moves: `t_ms, x, y, w, movement, rotation`,
//! the pre-move tip in screen pixels (y down), the heading `w`, and the raw commands before
//! any clipping.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, read_text, write_text};

/// One recorded tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialRow {
    /// Milliseconds since the level was created.
    pub t_ms: i64,
    /// Tip x, screen pixels.
    pub x: f64,
    /// Tip y, screen pixels, y down.
    pub y: f64,
    /// Heading `w`, radians.
    pub w: f64,
    /// Raw movement command (negative is forward).
    pub movement: f64,
    /// Raw rotation command.
    pub rotation: f64,
}

/// A recorded attempt: its rows in order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    /// The rows.
    pub rows: Vec<TrialRow>,
}

impl Trial {
    /// Parses the text of a trial file; `path` names it in errors. An empty trial is an
    /// error.
    pub fn parse(text: &str, path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let err = |line: usize, message: String| Error::Parse {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut rows = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let n = i + 1;
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            if f.len() != 6 {
                return Err(err(
                    n,
                    format!(
                        "expected 6 fields (t_ms, x, y, w, movement, rotation), found {}",
                        f.len()
                    ),
                ));
            }
            let t_ms: i64 = f[0]
                .parse()
                .map_err(|_| err(n, format!("t_ms is not a whole number: {:?}", f[0])))?;
            let mut v = [0.0; 5];
            for (k, name) in ["x", "y", "w", "movement", "rotation"].iter().enumerate() {
                let x: f64 = f[k + 1]
                    .parse()
                    .map_err(|_| err(n, format!("{name} is not a number: {:?}", f[k + 1])))?;
                if !x.is_finite() {
                    return Err(err(n, format!("{name} is not finite: {:?}", f[k + 1])));
                }
                v[k] = x;
            }
            rows.push(TrialRow {
                t_ms,
                x: v[0],
                y: v[1],
                w: v[2],
                movement: v[3],
                rotation: v[4],
            });
        }
        if rows.is_empty() {
            return Err(err(0, "the trial has no rows".into()));
        }
        Ok(Self { rows })
    }

    /// Reads a trial file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Self::parse(&read_text(path)?, path)
    }

    /// The file's text (floats in shortest round-trip form, so reading it back gives the
    /// same bits).
    pub fn to_text(&self) -> String {
        let mut s = String::with_capacity(self.rows.len() * 96);
        for r in &self.rows {
            let _ = writeln!(
                s,
                "{},{:?},{:?},{:?},{:?},{:?}",
                r.t_ms, r.x, r.y, r.w, r.movement, r.rotation
            );
        }
        s
    }

    /// Writes the trial file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        write_text(path.as_ref(), &self.to_text())
    }

    /// The level number in a file name `trial_<L>_<ms>.csv`, if it has that form.
    pub fn level_of(path: impl AsRef<Path>) -> Option<usize> {
        let name = path.as_ref().file_stem()?.to_str()?;
        let mut parts = name.strip_prefix("trial_")?.split('_');
        let l = parts.next()?.parse().ok()?;
        parts.next()?.parse::<u64>().ok()?;
        Some(l)
    }
}
