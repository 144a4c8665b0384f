//! The product's files speak of the product: no tracked file (code, comments, tests,
//! docs, scenes) refers to how its development was organised. The test lists the files
//! with `git ls-files` and fails, naming every `file:line`, on any of these (ASCII case
//! ignored):
//!
//! - the word "stop" or "stops" followed by a space and a number;
//! - the word for a working sitting (s-e-s-s-i-o-n, singular or plural);
//! - "issue" or "issues" followed by a number (with or without a hash sign), and the
//!   phrase "the" + "issue" as a whole word (which covers its possessive);
//! - a hash sign followed by one to four digits at the start of a word, as in a ticket
//!   reference (colours such as `#1f77b4` and attributes such as `#[test]` do not match).
//!
//! The patterns are spelled out in pieces below so that this file does not match itself.
//! Binary files (any NUL byte) are skipped. Without git, or outside a git checkout, the
//! test fails and says so: it cannot check what it cannot list.

use std::path::Path;
use std::process::Command;

/// `git ls-files` of the repository holding this crate, relative paths.
fn tracked_files(root: &Path) -> Vec<String> {
    let out = match Command::new("git")
        .arg("-C")
        .arg(root)
        .args(["ls-files", "-z"])
        .output()
    {
        Ok(out) => out,
        Err(e) => panic!(
            "tests/process_words.rs needs git to list the tracked files, and running `git` \
             failed: {e}. Install git, or run the suite from a git checkout."
        ),
    };
    assert!(
        out.status.success(),
        "`git ls-files` in {} failed ({}): {}. tests/process_words.rs checks the tracked \
         files and must run in a git checkout.",
        root.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr).trim()
    );
    out.stdout
        .split(|&b| b == 0)
        .filter(|p| !p.is_empty())
        .map(|p| String::from_utf8_lossy(p).into_owned())
        .collect()
}

fn is_word_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

/// Whether `line[at..]` starts a whole word (nothing word-like just before it).
fn word_start(line: &[u8], at: usize) -> bool {
    at == 0 || !is_word_byte(line[at - 1])
}

/// Every start of `needle` in `hay`.
fn starts<'a>(hay: &'a [u8], needle: &'a [u8]) -> impl Iterator<Item = usize> + 'a {
    (0..hay.len().saturating_sub(needle.len() - 1)).filter(move |&i| hay[i..].starts_with(needle))
}

/// After `word` at `at` (and an optional plural `s`): a space, an optional `#`, a digit.
fn followed_by_number(line: &[u8], at: usize, word: &[u8]) -> bool {
    let mut i = at + word.len();
    if line.get(i) == Some(&b's') {
        i += 1;
    }
    if line.get(i) != Some(&b' ') {
        return false;
    }
    i += 1;
    if line.get(i) == Some(&b'#') {
        i += 1;
    }
    line.get(i).is_some_and(u8::is_ascii_digit)
}

/// The reason `line` (ASCII-lowercased) is a hit, if it is one.
fn hit(line: &[u8]) -> Option<&'static str> {
    let stop: &[u8] = b"stop";
    let sitting: Vec<u8> = [b"ses".as_slice(), b"sion"].concat();
    let issue: Vec<u8> = [b"is".as_slice(), b"sue"].concat();
    let the_issue: Vec<u8> = [b"the ".as_slice(), &issue].concat();

    for at in starts(line, stop) {
        if word_start(line, at) && followed_by_number(line, at, stop) {
            return Some("a numbered stop");
        }
    }
    for at in starts(line, &sitting) {
        let mut end = at + sitting.len();
        if line.get(end) == Some(&b's') {
            end += 1;
        }
        if word_start(line, at) && !line.get(end).is_some_and(|&b| is_word_byte(b)) {
            return Some("the word for a working sitting");
        }
    }
    for at in starts(line, &issue) {
        if word_start(line, at) && followed_by_number(line, at, &issue) {
            return Some("a numbered issue");
        }
    }
    for at in starts(line, &the_issue) {
        let end = at + the_issue.len();
        if word_start(line, at) && !line.get(end).is_some_and(|&b| is_word_byte(b)) {
            return Some("a reference to the ticket text");
        }
    }
    for at in starts(line, b"#") {
        let digits = line[at + 1..]
            .iter()
            .take_while(|b| b.is_ascii_digit())
            .count();
        let after = line.get(at + 1 + digits);
        let before_ok = at == 0 || matches!(line[at - 1], b' ' | b'\t' | b'(' | b',' | b'[');
        if before_ok && (1..=4).contains(&digits) && !after.is_some_and(|&b| is_word_byte(b)) {
            return Some("a ticket number");
        }
    }
    None
}

/// Every `file:line: reason: text` of the given file contents.
fn hits_in(path: &str, bytes: &[u8]) -> Vec<String> {
    if bytes.contains(&0) {
        return Vec::new();
    }
    bytes
        .split(|&b| b == b'\n')
        .enumerate()
        .filter_map(|(k, raw)| {
            let line = raw.to_ascii_lowercase();
            hit(&line).map(|why| {
                let text = String::from_utf8_lossy(raw);
                format!("{path}:{}: {why}: {}", k + 1, text.trim())
            })
        })
        .collect()
}

#[test]
fn the_patterns_catch_what_they_are_meant_to_and_nothing_else() {
    let w = |parts: &[&str]| parts.concat();
    let caught = [
        w(&["measured at st", "op 30, before"]),
        w(&["St", "ops 28 and 29"]),
        w(&["one ", "ses", "sion, quiet machine"]),
        w(&["other ", "ses", "sions ran"]),
        w(&["Is", "sue 11, finding 9"]),
        w(&["see is", "sue #", "12"]),
        w(&["as th", "e is", "sue asks"]),
        w(&["Th", "e is", "sue's target"]),
        w(&["fixed in ", "#", "42"]),
        w(&["(", "#", "7)"]),
    ];
    for text in &caught {
        assert!(
            hit(text.to_ascii_lowercase().as_bytes()).is_some(),
            "not caught: {text}"
        );
    }
    let passed = [
        "--set x=START:STOP:STEP",
        "the walks stop at checkpoints after 2 blocks",
        "stopped by 3 checks",
        "color = \"#1f77b4\"",
        "#[test]",
        "#!/bin/bash",
        "#SBATCH --array=0-99",
        "# a comment",
        "x[#]",
        "docs/reference/known-issues.md",
        "a tissue 3 mm thick",
        "the issuer",
    ];
    for text in passed {
        assert!(
            hit(text.to_ascii_lowercase().as_bytes()).is_none(),
            "wrongly caught: {text}"
        );
    }
    let file = w(&["line one\nmeasured in one ", "ses", "sion\nline three\n"]);
    let hits = hits_in("x.md", file.as_bytes());
    assert_eq!(hits.len(), 1, "{hits:?}");
    assert!(hits[0].starts_with("x.md:2: "), "{hits:?}");
    let png = [b"\x89PNG\0 st".as_slice(), b"op 3"].concat();
    assert!(hits_in("x.png", &png).is_empty());
}

#[test]
fn no_tracked_file_speaks_of_the_development_process() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let files = tracked_files(root);
    assert!(
        files.iter().any(|f| f == "Cargo.toml"),
        "`git ls-files` in {} did not list Cargo.toml: not this crate's checkout?",
        root.display()
    );
    let mut hits = Vec::new();
    for path in &files {
        // A file deleted in the work tree but not yet in the index has nothing to check.
        let Ok(bytes) = std::fs::read(root.join(path)) else {
            continue;
        };
        hits.extend(hits_in(path, &bytes));
    }
    assert!(
        hits.is_empty(),
        "{} line(s) speak of how the work was organised rather than of the product; \
         name a commit or a date, or state the fact (see tests/process_words.rs):\n{}",
        hits.len(),
        hits.join("\n")
    );
}
