//! `--set PATH=VALUE`: overrides applied to the TOML text before it is parsed, keeping
//! its layout, with a map from each line of the result to the line of the file (or the
//! override) it comes from, so that later messages still name the file as written.

use crate::error::{at_span, Error, Result};
use std::path::Path;

/// Applies `PATH=VALUE` overrides to the TOML text, keeping its layout (so that line
/// numbers in later messages still match the file).
pub fn apply_overrides(text: &str, path: &Path, overrides: &[String]) -> Result<String> {
    Ok(apply_overrides_mapped(text, path, overrides)?.0)
}

/// Where a line of the overridden text comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Line {
    /// This (0-based) line of the file.
    File(usize),
    /// Added by the override with this index (a key the file does not have).
    Set(usize),
    /// This (0-based) line of the file, changed by the override with this index.
    Changed(usize, usize),
}

/// [`apply_overrides`], and (when there are overrides) the origin of each line of the
/// result: an override can add lines (a new key) or remove some (a multi-line value
/// replaced by a one-line one), and messages must still name lines of the file.
pub(super) fn apply_overrides_mapped(
    text: &str,
    path: &Path,
    overrides: &[String],
) -> Result<(String, Option<Vec<Line>>)> {
    if overrides.is_empty() {
        return Ok((text.to_string(), None));
    }
    let mut doc: toml_edit::DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
        let msg = e.message().trim().to_string();
        match e.span() {
            Some(span) => at_span(path, text, span, &msg),
            None => Error::input(format!("{}: {msg}", path.display())),
        }
    })?;
    // toml_edit may normalize line endings and the final newline, but keeps the lines.
    let mut out = doc.to_string();
    let n = text.split('\n').count();
    let mut lines: Vec<Line> = (0..out.split('\n').count())
        .map(|i| Line::File(i.min(n - 1)))
        .collect();
    for (i, o) in overrides.iter().enumerate() {
        let (key, value) = parse_override(o)?;
        let segs: Vec<&str> = key.split('.').collect();
        set_in_table(doc.as_table_mut(), &segs, value, o)?;
        // Each override changes one run of lines: map the new text onto the previous one.
        let next = doc.to_string();
        let (a, b): (Vec<&str>, Vec<&str>) =
            (out.split('\n').collect(), next.split('\n').collect());
        let pre = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
        let room = a.len().min(b.len()) - pre;
        let suf = a
            .iter()
            .rev()
            .zip(b.iter().rev())
            .take(room)
            .take_while(|(x, y)| x == y)
            .count();
        let (old_run, new_end) = (a.len() - suf - pre, b.len() - suf);
        lines = (0..b.len())
            .map(|j| match j {
                j if j < pre => lines[j],
                j if j >= new_end => lines[j + a.len() - b.len()],
                _ if old_run == 0 => Line::Set(i),
                j => match lines[pre + (j - pre).min(old_run - 1)] {
                    Line::File(l) | Line::Changed(l, _) => Line::Changed(l, i),
                    Line::Set(_) => Line::Set(i),
                },
            })
            .collect();
        out = next;
    }
    Ok((out, Some(lines)))
}

/// Splits "PATH=VALUE" and parses VALUE as a TOML value (a bare word becomes a string).
pub fn parse_override(o: &str) -> Result<(String, toml_edit::Value)> {
    let (key, value) = o.split_once('=').ok_or_else(|| {
        Error::input(format!(
            "--set '{o}': expected PATH=VALUE, e.g. materials.wall.fresnel_fraction=0.3"
        ))
    })?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|s| s.is_empty()) {
        return Err(Error::input(format!(
            "--set '{o}': the path '{key}' has an empty part"
        )));
    }
    let value = value.trim();
    let v = value
        .parse::<toml_edit::Value>()
        .unwrap_or_else(|_| toml_edit::Value::from(value));
    Ok((key.to_string(), v))
}

fn set_in_table(
    t: &mut toml_edit::Table,
    segs: &[&str],
    val: toml_edit::Value,
    o: &str,
) -> Result<()> {
    let (seg, rest) = segs.split_first().expect("non-empty path");
    if rest.is_empty() {
        return match t.get_mut(seg) {
            Some(toml_edit::Item::Value(v)) => replace_value(v, val, o),
            Some(_) => Err(Error::input(format!(
                "--set '{o}': '{seg}' is a table, not a value"
            ))),
            None => {
                t.insert(seg, toml_edit::Item::Value(val));
                Ok(())
            }
        };
    }
    let keys: Vec<String> = t.iter().map(|(k, _)| k.to_string()).collect();
    match t.get_mut(seg) {
        Some(toml_edit::Item::Table(child)) => set_in_table(child, rest, val, o),
        Some(toml_edit::Item::ArrayOfTables(arr)) => {
            let n = arr.len();
            let idx = parse_index(rest[0], n, o)?;
            let child = arr.get_mut(idx).expect("index checked");
            if rest.len() == 1 {
                return Err(Error::input(format!(
                    "--set '{o}': cannot replace a whole table"
                )));
            }
            set_in_table(child, &rest[1..], val, o)
        }
        Some(toml_edit::Item::Value(v)) => set_in_value(v, rest, val, o),
        _ => Err(Error::input(format!(
            "--set '{o}': there is no '{seg}' here (keys present: {})",
            keys.join(", ")
        ))),
    }
}

fn set_in_value(
    v: &mut toml_edit::Value,
    segs: &[&str],
    val: toml_edit::Value,
    o: &str,
) -> Result<()> {
    let (seg, rest) = segs.split_first().expect("non-empty path");
    let child = match v {
        toml_edit::Value::InlineTable(t) => {
            if rest.is_empty() && !t.contains_key(seg) {
                t.insert(*seg, val);
                return Ok(());
            }
            t.get_mut(seg)
                .ok_or_else(|| Error::input(format!("--set '{o}': there is no '{seg}' here")))?
        }
        toml_edit::Value::Array(a) => {
            let idx = parse_index(seg, a.len(), o)?;
            a.get_mut(idx).expect("index checked")
        }
        _ => {
            return Err(Error::input(format!(
                "--set '{o}': '{seg}' is below a plain value"
            )))
        }
    };
    if rest.is_empty() {
        replace_value(child, val, o)
    } else {
        set_in_value(child, rest, val, o)
    }
}

fn parse_index(seg: &str, n: usize, o: &str) -> Result<usize> {
    match seg.parse::<usize>() {
        Ok(i) if i < n => Ok(i),
        _ => Err(Error::input(format!(
            "--set '{o}': '{seg}' must be an index from 0 to {} here",
            n.saturating_sub(1)
        ))),
    }
}

fn replace_value(slot: &mut toml_edit::Value, mut val: toml_edit::Value, o: &str) -> Result<()> {
    if matches!(slot, toml_edit::Value::InlineTable(_)) {
        return Err(Error::input(format!(
            "--set '{o}': the target is a table, not a value"
        )));
    }
    *val.decor_mut() = slot.decor().clone();
    *slot = val;
    Ok(())
}
