//! Reading and writing task documents: TOML or JSON, schema errors with their key path.

use std::path::{Path, PathBuf};

use super::{BUILTIN, Origin, SCHEMA, TaskSpec};
use crate::error::{Error, Result};

fn spec_error(path: &Path, key: impl Into<String>, message: impl Into<String>) -> Error {
    Error::Spec {
        path: path.to_path_buf(),
        key: key.into(),
        message: message.into(),
    }
}

/// `a.b[2].c` from serde_path_to_error's path (`.` alone for the document).
fn key_path(path: &serde_path_to_error::Path) -> String {
    let s = path.to_string();
    if s == "." { String::new() } else { s }
}

fn line_of(text: &str, offset: usize) -> usize {
    1 + text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
}

impl TaskSpec {
    /// Reads a task file: `.toml` or `.json` by its extension, then checks it
    /// ([`TaskSpec::check`]). Relative paths in it are resolved against its folder.
    ///
    /// Errors: [`Error::Io`] when it cannot be read, [`Error::Spec`] naming the file and the
    /// key path of anything malformed or inconsistent.
    pub fn load(path: impl AsRef<Path>) -> Result<TaskSpec> {
        let path = path.as_ref();
        let text = crate::error::read_text(path)?;
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("toml") => Self::from_toml_str(&text, path),
            Some("json") => Self::from_json_str(&text, path),
            _ => Err(spec_error(
                path,
                "",
                "a task file is .toml or .json (by its extension)",
            )),
        }
    }

    /// Parses and checks a TOML document; `origin` names it in errors and its folder
    /// resolves relative paths.
    pub fn from_toml_str(text: &str, origin: impl AsRef<Path>) -> Result<TaskSpec> {
        let origin = origin.as_ref();
        let de = toml::de::Deserializer::parse(text).map_err(|e| toml_error(origin, text, &e))?;
        let spec: TaskSpec = serde_path_to_error::deserialize(de).map_err(|e| {
            let key = key_path(e.path());
            let inner = e.into_inner();
            let at = inner
                .span()
                .map(|s| format!(" (line {})", line_of(text, s.start)))
                .unwrap_or_default();
            spec_error(origin, key, format!("{}{at}", inner.message().trim_end()))
        })?;
        spec.finish(origin)
    }

    /// Parses and checks a JSON document (what a Python dict becomes); `origin` names it.
    pub fn from_json_str(text: &str, origin: impl AsRef<Path>) -> Result<TaskSpec> {
        let origin = origin.as_ref();
        let mut de = serde_json::Deserializer::from_str(text);
        let spec: TaskSpec = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let key = key_path(e.path());
            let inner = e.into_inner();
            let mut message = inner.to_string();
            // Lines and columns of the JSON a dict became mean nothing to its author.
            if origin.to_string_lossy().starts_with('<') {
                if let Some(at) = message.rfind(" at line ") {
                    message.truncate(at);
                }
            }
            spec_error(origin, key, message)
        })?;
        de.end()
            .map_err(|e| spec_error(origin, "", format!("after the document: {e}")))?;
        spec.finish(origin)
    }

    /// A shipped task ([`BUILTIN`]: `assembly`, `workshop`).
    pub fn builtin(name: &str) -> Result<TaskSpec> {
        let (_, text) = BUILTIN.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            let known: Vec<&str> = Self::builtin_names().collect();
            Error::Invalid {
                field: "task",
                reason: format!("no shipped task '{name}' (shipped: {})", known.join(", ")),
            }
        })?;
        let mut spec = Self::from_toml_str(text, format!("<builtin:{name}>"))?;
        spec.origin.base = super::super::robots_dir();
        Ok(spec)
    }

    /// The document as JSON (what [`TaskSpec::from_json_str`] reads back to an equal spec).
    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(self).expect("a task spec serialises")
    }

    /// The file (or `<dict>`, ...) it was read from.
    pub fn path(&self) -> &Path {
        &self.origin.path
    }

    /// A path the document gives, resolved against its folder.
    pub fn resolve(&self, p: &str) -> PathBuf {
        let p = Path::new(p);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.origin.base.join(p)
        }
    }

    fn finish(mut self, origin: &Path) -> Result<TaskSpec> {
        if self.schema != SCHEMA {
            return Err(spec_error(
                origin,
                "schema",
                format!(
                    "schema {} is not one this library reads (it reads {SCHEMA})",
                    self.schema
                ),
            ));
        }
        self.origin = Origin {
            path: origin.to_path_buf(),
            base: origin
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."))
                .to_path_buf(),
        };
        self.check()?;
        Ok(self)
    }
}

fn toml_error(origin: &Path, text: &str, e: &toml::de::Error) -> Error {
    let at = e
        .span()
        .map(|s| format!(" (line {})", line_of(text, s.start)))
        .unwrap_or_default();
    spec_error(
        origin,
        "",
        format!("invalid TOML: {}{at}", e.message().trim_end()),
    )
}
