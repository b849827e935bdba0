//! Files and JSON documents: atomic writes that never replace a file unless asked to, reading
//! text, and the one mapping of a typed JSON read's error to the field it names.

use std::fs;
use std::io::Write;
use std::path::Path;

use crate::error::{Error, Result};

/// What to do when the target file exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overwrite {
    /// Refuse with [`Error::AlreadyExists`].
    Never,
    /// Replace it (atomically).
    Replace,
}

/// Writes `bytes` to `path` atomically: the data goes to a temporary file in the same folder, is
/// flushed to disk, and is then renamed over the target, so a reader never sees a half-written file
/// and an interrupted write leaves the old file (or none) in place. Missing parent folders are
/// created.
pub fn write_atomic(path: &Path, bytes: &[u8], overwrite: Overwrite) -> Result<()> {
    if overwrite == Overwrite::Never && path.exists() {
        return Err(Error::AlreadyExists {
            path: path.to_path_buf(),
        });
    }
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => Path::new(".").to_path_buf(),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        fs::create_dir_all(&dir)?;
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        if overwrite == Overwrite::Never && path.exists() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "appeared while writing",
            ));
        }
        fs::rename(&tmp, path)
    })();
    match result {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                Err(Error::AlreadyExists {
                    path: path.to_path_buf(),
                })
            } else {
                Err(Error::io(path, e))
            }
        }
    }
}

/// Reads a whole text file, naming the file in the error.
pub fn read_text(path: &Path) -> Result<String> {
    fs::read_to_string(path).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn never_overwrites_unless_asked() {
        let dir = std::env::temp_dir().join(format!("optinf-io-test-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        let _ = fs::remove_file(&p);
        write_atomic(&p, b"one", Overwrite::Never).unwrap();
        let err = write_atomic(&p, b"two", Overwrite::Never).unwrap_err();
        assert!(matches!(err, Error::AlreadyExists { .. }));
        assert_eq!(fs::read_to_string(&p).unwrap(), "one");
        write_atomic(&p, b"two", Overwrite::Replace).unwrap();
        assert_eq!(fs::read_to_string(&p).unwrap(), "two");
        let leftovers: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(leftovers.is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }
}

/// A typed JSON read that failed: the path of the field (`em.tolerance`, `trajectories[2].states`)
/// and serde's message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    /// The field's path, `None` for the document itself.
    pub path: Option<String>,
    /// What was wrong.
    pub message: String,
}

impl FieldError {
    /// `place: field `path`: message`, or `place: message` for the document itself.
    pub fn at(&self, place: &str) -> String {
        match &self.path {
            Some(p) => format!("{place}: field `{p}`: {}", self.message),
            None => format!("{place}: {}", self.message),
        }
    }

    /// `field `path`: message`, or the message alone for the document itself.
    pub fn message_with_field(&self) -> String {
        match &self.path {
            Some(p) => format!("field `{p}`: {}", self.message),
            None => self.message.clone(),
        }
    }
}

impl std::fmt::Display for FieldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message_with_field())
    }
}

/// Deserialises `value` into `T`, naming the field that failed (the project's one use of
/// `serde_path_to_error`; every typed read of a spec or record goes through it).
pub fn from_value<T: serde::de::DeserializeOwned>(
    value: serde_json::Value,
) -> std::result::Result<T, FieldError> {
    serde_path_to_error::deserialize::<_, T>(value).map_err(|e| {
        let path = e.path().to_string();
        FieldError {
            path: (path != "." && !path.is_empty()).then_some(path),
            message: e.into_inner().to_string(),
        }
    })
}
