//! Where a field is written in the TOML text: a field path (`multipath.rover.tau_s`) to its
//! line, a line to its field path, and a toml error to a [`ScenarioError::Parse`] with both.
//!
//! A field's line comes from the spans of toml's document parser ([`toml::de::DeTable`]), so
//! values inside inline tables and arrays (`channel.outages[0].end_s`) are found on their own
//! line; text that does not parse falls back to a line scan that understands `[table]`
//! headers and `key = value` lines only. A value omitted from the file has no line of its
//! own: its enclosing table's (the header, or the inline table) stands in.

use super::ScenarioError;
use std::path::Path;

/// Turn a toml error into a [`ScenarioError::Parse`] with the line and field path.
pub fn parse_error(e: &toml::de::Error, text: &str, file: &Path) -> ScenarioError {
    let message = e.message().trim().to_string();
    let (line, mut field) = match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            (Some(line), path_at_line(text, line))
        }
        None => (None, String::new()),
    };
    // "missing field `x`" points at the enclosing table: append the missing key.
    if let Some(rest) = message.strip_prefix("missing field `") {
        if let Some(name) = rest.split('`').next() {
            let table = table_at_line(text, line.unwrap_or(1));
            field = if table.is_empty() { name.to_string() } else { format!("{table}.{name}") };
        }
    }
    ScenarioError::Parse { file: file.to_path_buf(), line, field, message }
}

/// `(table header, key)` of one line, if it is a header or `key = value` line.
fn classify(line: &str) -> LineKind {
    let l = line.trim();
    if l.starts_with('[') {
        let inner = l.trim_start_matches('[').split(']').next().unwrap_or("");
        return LineKind::Header(
            inner.split('.').map(|s| s.trim().trim_matches('"')).collect::<Vec<_>>().join("."),
        );
    }
    if l.starts_with('#') || l.is_empty() {
        return LineKind::Other;
    }
    match l.split_once('=') {
        Some((k, _)) => LineKind::Key(k.trim().trim_matches('"').to_string()),
        None => LineKind::Other,
    }
}

enum LineKind {
    Header(String),
    Key(String),
    Other,
}

fn join(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_string()
    } else {
        format!("{table}.{key}")
    }
}

/// The table in force at 1-based `line`.
fn table_at_line(text: &str, line: usize) -> String {
    let mut table = String::new();
    for l in text.lines().take(line) {
        if let LineKind::Header(h) = classify(l) {
            table = h;
        }
    }
    table
}

/// Field path written on 1-based `line` (header path for a header line).
fn path_at_line(text: &str, line: usize) -> String {
    let table = table_at_line(text, line);
    match text.lines().nth(line.saturating_sub(1)).map(classify) {
        Some(LineKind::Key(k)) => join(&table, &k),
        _ => table,
    }
}

/// 1-based line where field path `field` is written (its key, else its table header).
/// Path segments are keys separated by `.`, each optionally indexed, `outages[0]`.
pub fn key_line(text: &str, field: &str) -> Option<usize> {
    match toml::de::DeTable::parse(text) {
        Ok(doc) => spanned_line(text, doc.get_ref(), field),
        Err(_) => scanned_key_line(text, field),
    }
}

/// `name[i][j]` → (`name`, [i, j]); `None` if an index is not a number.
fn segment(seg: &str) -> Option<(&str, Vec<usize>)> {
    let (name, mut rest) = seg.split_once('[').unwrap_or((seg, ""));
    let mut idx = Vec::new();
    while !rest.is_empty() {
        let (i, r) = rest.split_once(']')?;
        idx.push(i.trim().parse().ok()?);
        rest = r.strip_prefix('[').unwrap_or(r);
    }
    Some((name, idx))
}

/// Walk `field` through the parsed document: the line of the deepest part of the path that
/// is written (the key itself when present).
fn spanned_line(text: &str, doc: &toml::de::DeTable<'_>, field: &str) -> Option<usize> {
    use toml::de::DeValue;
    let line_of = |pos: usize| text[..pos.min(text.len())].matches('\n').count() + 1;
    let mut table = doc;
    let mut found = None;
    let mut segs = field.split('.').peekable();
    while let Some(seg) = segs.next() {
        let Some((name, idx)) = segment(seg) else { break };
        let Some((key, value)) = table.get_key_value(name) else { break };
        found = Some(line_of(key.span().start));
        let mut v = value;
        for i in idx {
            let DeValue::Array(a) = v.get_ref() else { return found };
            let Some(item) = a.get(i) else { return found };
            found = Some(line_of(item.span().start));
            v = item;
        }
        match v.get_ref() {
            DeValue::Table(t) => table = t,
            _ if segs.peek().is_some() => return found,
            _ => {}
        }
    }
    found
}

/// [`key_line`] by scanning lines, for text toml cannot parse.
fn scanned_key_line(text: &str, field: &str) -> Option<usize> {
    let mut table = String::new();
    let mut header_line = None;
    for (i, l) in text.lines().enumerate() {
        match classify(l) {
            LineKind::Header(h) => {
                if h == field {
                    header_line = Some(i + 1);
                }
                table = h;
            }
            LineKind::Key(k) if join(&table, &k) == field => return Some(i + 1),
            _ => {}
        }
    }
    header_line.or_else(|| {
        // The field is absent: point at its section header if there is one.
        let parent = field.rsplit_once('.').map(|(p, _)| p)?;
        scanned_key_line(text, parent)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_lookup_follows_tables() {
        let text = "seed = 1\n[multipath.rover]\n# c\ntau_s = -1\n[time]\nduration_s = 3\n";
        assert_eq!(key_line(text, "multipath.rover.tau_s"), Some(4));
        assert_eq!(key_line(text, "time.duration_s"), Some(6));
        assert_eq!(key_line(text, "time.start"), Some(5));
        assert_eq!(key_line(text, "base.h_m"), None);
        assert_eq!(path_at_line(text, 4), "multipath.rover.tau_s");
        assert_eq!(scanned_key_line(text, "multipath.rover.tau_s"), Some(4));
        assert_eq!(scanned_key_line(text, "time.start"), Some(5));
    }

    /// Values inside inline tables and arrays are found on their own line.
    #[test]
    fn line_lookup_enters_arrays_and_inline_tables() {
        let text = "seed = 1\n[channel]\noutages = [\n  { start_s = 1.0, end_s = 2.0 },\n  { start_s = 5.0,\n    end_s = 9.0 },\n]\n[faults]\nimu_gap = { start_s = 3.0, end_s = 4.0 }\n[[x.y]]\nz = 1\n[[x.y]]\nz = 2\n";
        assert_eq!(key_line(text, "channel.outages"), Some(3));
        assert_eq!(key_line(text, "channel.outages[0].end_s"), Some(4));
        assert_eq!(key_line(text, "channel.outages[1].start_s"), Some(5));
        assert_eq!(key_line(text, "channel.outages[1].end_s"), Some(6));
        assert_eq!(key_line(text, "channel.outages[1]"), Some(5));
        // Absent: the deepest part written stands in.
        assert_eq!(key_line(text, "channel.outages[7].end_s"), Some(3));
        assert_eq!(key_line(text, "channel.loss"), Some(2));
        assert_eq!(key_line(text, "faults.imu_gap.end_s"), Some(9));
        assert_eq!(key_line(text, "x.y[1].z"), Some(13));
        assert_eq!(key_line(text, "base.h_m"), None);
        assert_eq!(key_line(text, "seed"), Some(1));
    }
}
