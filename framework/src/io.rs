//! Files and JSON documents: atomic writes that never replace a file unless asked to, reading
//! text (without a UTF-8 byte-order mark), parsing JSON text with errors that say what to write
//! instead of a `NaN` or `Infinity`, and the one mapping of a typed JSON read's error to the field
//! it names.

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

/// Reads a whole text file, naming the file in the error. A UTF-8 byte-order mark at the start
/// (which some Windows editors write) is dropped, so that every file format reads the same with or
/// without one.
pub fn read_text(path: &Path) -> Result<String> {
    let mut text = fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mark = text.len() - without_bom(&text).len();
    text.drain(..mark);
    Ok(text)
}

/// `text` without a leading UTF-8 byte-order mark (U+FEFF), the one place one is dropped: JSON
/// does not allow it, and serde_json would refuse it as `expected value at line 1 column 1`.
pub fn without_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

/// Parses JSON `text` (a leading byte-order mark dropped) into `T`; `place` names the source in
/// errors, which give the line and column. See [`json_error`] for a `NaN` or `Infinity`.
pub fn parse_json<T: serde::de::DeserializeOwned>(text: &str, place: &str) -> Result<T> {
    let text = without_bom(text);
    serde_json::from_str(text).map_err(|e| json_error(place, text, &e))
}

/// A serde_json error on `text`, placed in `place` ([`Error::json`]), except that a syntax error
/// at a bare `NaN`, `Infinity` or `-Infinity` (which Python's `json.dump` writes, but JSON does
/// not have) says so and what to write instead, at the token's line and column.
pub fn json_error(place: &str, text: &str, err: &serde_json::Error) -> Error {
    if err.classify() == serde_json::error::Category::Syntax
        && let Some((token, column)) = non_finite_token(text, err.line(), err.column())
    {
        return Error::Json {
            place: place.into(),
            line: err.line(),
            column,
            message: format!(
                "`{token}` is not a number in JSON (JSON has no NaN or Infinity, and every \
                 number must be finite); for a missing value, remove the step or the field; for \
                 an unbounded side of a space, write null (Python's json.dump writes NaN unless \
                 given allow_nan=False)"
            ),
        };
    }
    Error::json(place, err)
}

/// The word at 1-based `line` and byte `column` of `text` (letters with a leading sign), and the
/// column where it starts, when it is a spelling of NaN or an infinity.
fn non_finite_token(text: &str, line: usize, column: usize) -> Option<(String, usize)> {
    let row = text.split('\n').nth(line.checked_sub(1)?)?.as_bytes();
    let at = column.saturating_sub(1).min(row.len());
    let in_word = |b: u8| b.is_ascii_alphabetic() || b == b'+' || b == b'-';
    let start = row[..at]
        .iter()
        .rposition(|b| !in_word(*b))
        .map_or(0, |i| i + 1);
    let end = row[at..]
        .iter()
        .position(|b| !in_word(*b))
        .map_or(row.len(), |i| at + i);
    let word = std::str::from_utf8(&row[start..end]).ok()?;
    let bare = word.trim_start_matches(['+', '-']).to_ascii_lowercase();
    matches!(bare.as_str(), "nan" | "infinity" | "inf").then(|| (word.to_string(), start + 1))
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

    #[test]
    fn a_byte_order_mark_is_dropped() {
        let dir = std::env::temp_dir().join(format!("optinf-io-bom-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bom.json");
        fs::write(&p, "\u{feff}{\"a\": 1}").unwrap();
        assert_eq!(read_text(&p).unwrap(), "{\"a\": 1}");
        fs::remove_dir_all(&dir).unwrap();
        let v: serde_json::Value = parse_json("\u{feff}[1]", "x.json").unwrap();
        assert_eq!(v, serde_json::json!([1]));
        // Only a leading mark: one inside the text is still an error.
        assert!(parse_json::<serde_json::Value>("[1,\u{feff}2]", "x.json").is_err());
    }

    fn non_finite_message(text: &str) -> Option<(usize, usize, String)> {
        match parse_json::<serde_json::Value>(text, "x.json").unwrap_err() {
            Error::Json {
                line,
                column,
                message,
                ..
            } => message
                .contains("has no NaN or Infinity")
                .then_some((line, column, message)),
            other => panic!("{other}"),
        }
    }

    #[test]
    fn nan_and_infinity_tokens_are_named() {
        for (text, line, column, token) in [
            ("[NaN]", 1, 2, "`NaN`"),
            ("{\"a\": Infinity}", 1, 7, "`Infinity`"),
            ("[1, -Infinity]", 1, 5, "`-Infinity`"),
            ("{\"a\":\n  [1,\n   nan]}", 3, 4, "`nan`"),
            ("[1, 2, inf", 1, 8, "`inf`"),
        ] {
            let (l, c, m) = non_finite_message(text).unwrap_or_else(|| panic!("{text}"));
            assert_eq!((l, c), (line, column), "{text}: {m}");
            assert!(m.contains(token) && m.contains("remove the step"), "{m}");
        }
        for text in ["[nope]", "[1,]", "[1 2]", "{\"a\": -x}"] {
            assert!(non_finite_message(text).is_none(), "{text}");
        }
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
