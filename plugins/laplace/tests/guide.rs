//! The plugin guide (`docs/plugins.md`) shows this crate's code, and this test keeps the two the
//! same: every block of Rust or TOML in the guide is preceded by a marker
//! `<!-- guide: PATH#REGION -->` and equals, byte for byte, the lines of PATH (from the
//! repository root) between `guide: begin REGION` and `guide: end REGION`; and every region of
//! the crate's files is shown. The crate builds and passes the conformance kit in CI, so the
//! guide's code does too.

use std::collections::BTreeSet;
use std::path::Path;

const MARKER: &str = "<!-- guide: ";

/// The lines of `text` between the `guide: begin REGION` and `guide: end REGION` lines.
fn region(text: &str, name: &str) -> Option<String> {
    let mut out: Option<Vec<&str>> = None;
    for line in text.lines() {
        let trimmed = line.trim();
        if trimmed.ends_with(&format!("guide: begin {name}")) {
            out = Some(Vec::new());
        } else if trimmed.ends_with(&format!("guide: end {name}")) {
            return out.map(|lines| lines.join("\n"));
        } else if let Some(lines) = out.as_mut() {
            lines.push(line);
        }
    }
    None
}

/// The names of every region of `text`.
fn regions(text: &str) -> BTreeSet<String> {
    text.lines()
        .filter_map(|l| {
            l.trim()
                .split_once("guide: begin ")
                .map(|(_, r)| r.to_string())
        })
        .collect()
}

/// What is wrong with `guide` given the files `read` returns (by path from the repository
/// root): one message per problem, empty when the guide shows exactly the crate's regions.
fn problems(guide: &str, files: &[&str], read: impl Fn(&str) -> Option<String>) -> Vec<String> {
    let lines: Vec<&str> = guide.lines().collect();
    let mut out = Vec::new();
    let mut shown = BTreeSet::new();
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        if let Some(rest) = line.strip_prefix(MARKER) {
            let target = rest.trim_end_matches("-->").trim();
            let Some((path, name)) = target.split_once('#') else {
                out.push(format!("line {}: a marker names PATH#REGION", i + 1));
                i += 1;
                continue;
            };
            shown.insert((path.to_string(), name.to_string()));
            let fence = lines.get(i + 1).copied().unwrap_or_default();
            if !fence.starts_with("```") {
                out.push(format!(
                    "line {}: the marker is not followed by a code block",
                    i + 1
                ));
                i += 1;
                continue;
            }
            let end = (i + 2..lines.len()).find(|&j| lines[j] == "```");
            let Some(end) = end else {
                out.push(format!("line {}: the code block does not end", i + 2));
                break;
            };
            let block = lines[i + 2..end].join("\n");
            match read(path).and_then(|text| region(&text, name)) {
                None => out.push(format!(
                    "line {}: {path} has no region `{name}` (guide: begin/end lines)",
                    i + 1
                )),
                Some(code) if code != block => out.push(format!(
                    "line {}: the block differs from {path}#{name}; copy the region into the guide",
                    i + 2
                )),
                Some(_) => {}
            }
            i = end + 1;
            continue;
        }
        if (line.starts_with("```rust") || line.starts_with("```toml"))
            && !lines
                .get(i.wrapping_sub(1))
                .is_some_and(|l| l.starts_with(MARKER))
        {
            out.push(format!(
                "line {}: a code block without a `{MARKER}PATH#REGION -->` marker is not compiled",
                i + 1
            ));
        }
        i += 1;
    }
    for path in files {
        for name in regions(&read(path).unwrap_or_default()) {
            if !shown.contains(&(path.to_string(), name.clone())) {
                out.push(format!("the guide does not show {path}#{name}"));
            }
        }
    }
    out
}

/// The crate's files that hold regions, from the repository root.
const FILES: &[&str] = &[
    "plugins/laplace/Cargo.toml",
    "plugins/laplace/src/lib.rs",
    "plugins/laplace/tests/conformance.rs",
    "plugins/laplace/tests/contexts.rs",
];

fn read_from_root(path: &str) -> Option<String> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::read_to_string(root.join(path)).ok()
}

#[test]
fn the_guide_shows_the_crate_as_it_is() {
    let guide = read_from_root("docs/plugins.md").expect("docs/plugins.md is readable");
    let found = problems(&guide, FILES, read_from_root);
    assert!(found.is_empty(), "docs/plugins.md:\n{}", found.join("\n"));
}

#[test]
fn the_check_fails_on_a_changed_line_an_unmarked_block_and_a_missing_region() {
    let file = "// guide: begin a\nfn a() {}\n// guide: end a\n// guide: begin b\nfn b() {}\n// guide: end b\n";
    let read = |p: &str| (p == "x.rs").then(|| file.to_string());
    let good = "<!-- guide: x.rs#a -->\n```rust\nfn a() {}\n```\n<!-- guide: x.rs#b -->\n```rust\nfn b() {}\n```\n";
    assert!(problems(good, &["x.rs"], read).is_empty());
    let changed = good.replace("fn b() {}", "fn b() { }");
    assert!(problems(&changed, &["x.rs"], read)[0].contains("differs from x.rs#b"));
    let unmarked = format!("{good}```rust\nfn c() {{}}\n```\n");
    assert!(problems(&unmarked, &["x.rs"], read)[0].contains("without a"));
    let missing = good.split("<!-- guide: x.rs#b").next().unwrap().to_string();
    assert!(problems(&missing, &["x.rs"], read)[0].contains("does not show x.rs#b"));
    let unknown = good.replace("x.rs#b", "x.rs#c");
    assert!(problems(&unknown, &["x.rs"], read)[0].contains("no region `c`"));
}
