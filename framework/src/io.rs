//! Safe file output: atomic writes that never replace a file unless asked to.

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
