//! Run folders: one new folder per run holding its spec, models, data, metrics and plots. A run
//! folder is never overwritten: an existing path is refused unless the caller passes `--force`,
//! and every file is written atomically.

use std::fs;
use std::path::{Path, PathBuf};

use optinf_framework::error::{Error, Result};
use optinf_framework::io::{Overwrite, write_atomic};
use serde::Serialize;

/// A run folder.
#[derive(Debug, Clone)]
pub struct RunFolder {
    root: PathBuf,
}

/// A timestamp `YYYYmmdd-HHMMSS` (UTC) for folder names.
pub fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let (days, rem) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

impl RunFolder {
    /// Creates `path`. An existing path is refused unless `force`, in which case it is kept and its
    /// files are replaced as they are written.
    pub fn create(path: &Path, force: bool) -> Result<Self> {
        if path.exists() && !force {
            return Err(Error::AlreadyExists {
                path: path.to_path_buf(),
            });
        }
        fs::create_dir_all(path).map_err(|e| Error::io(path, e))?;
        Ok(RunFolder {
            root: path.to_path_buf(),
        })
    }

    /// Opens an existing run folder (for `optinf plot`).
    pub fn open(path: &Path) -> Result<Self> {
        if !path.join("spec.json").is_file() {
            return Err(Error::input(
                path.display().to_string(),
                "not a run folder (it has no spec.json); give a folder written by `optinf run`",
            ));
        }
        Ok(RunFolder {
            root: path.to_path_buf(),
        })
    }

    /// A fresh folder `base/name-timestamp` (with `-2`, `-3`, … if that exists).
    pub fn fresh(base: &Path, name: &str) -> Result<Self> {
        let stamp = timestamp();
        let mut path = base.join(format!("{name}-{stamp}"));
        let mut i = 2;
        while path.exists() {
            path = base.join(format!("{name}-{stamp}-{i}"));
            i += 1;
        }
        RunFolder::create(&path, false)
    }

    /// The folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// A path inside the folder.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.root.join(rel)
    }

    /// Writes `value` as pretty JSON to `rel`, replacing what a forced run left there.
    pub fn write_json(&self, rel: &str, value: &impl Serialize) -> Result<PathBuf> {
        let p = self.path(rel);
        let text = serde_json::to_string_pretty(value).unwrap_or_default();
        write_atomic(&p, text.as_bytes(), Overwrite::Replace)?;
        Ok(p)
    }

    /// Writes text to `rel`.
    pub fn write_text(&self, rel: &str, text: &str) -> Result<PathBuf> {
        let p = self.path(rel);
        write_atomic(&p, text.as_bytes(), Overwrite::Replace)?;
        Ok(p)
    }

    /// Writes JSON lines to `rel`, atomically (a temporary file, then a rename).
    pub fn write_lines(&self, rel: &str, lines: &[serde_json::Value]) -> Result<PathBuf> {
        let mut buf = String::new();
        for l in lines {
            buf.push_str(&l.to_string());
            buf.push('\n');
        }
        self.write_text(rel, &buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_civil_dates() {
        let t = timestamp();
        assert_eq!(t.len(), 15);
        assert!(t.starts_with("20"));
    }

    #[test]
    fn an_existing_folder_is_refused_without_force() {
        let dir = std::env::temp_dir().join(format!("optinf-run-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let f = RunFolder::create(&dir, false).unwrap();
        f.write_text("a.txt", "x").unwrap();
        assert!(matches!(
            RunFolder::create(&dir, false),
            Err(Error::AlreadyExists { .. })
        ));
        assert!(RunFolder::create(&dir, true).is_ok());
        let g = RunFolder::fresh(&dir, "exp").unwrap();
        let h = RunFolder::fresh(&dir, "exp").unwrap();
        assert_ne!(g.root(), h.root());
        let _ = fs::remove_dir_all(&dir);
    }
}
