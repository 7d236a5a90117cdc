//! Where each field of a TOML document is written, from the spans of toml's own parser
//! (`toml::de::DeTable::parse`): what the located errors of scenario and fleet files are made of.

use std::ops::Range;

use toml::de::{DeTable, DeValue};

/// One key of the document.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Entry {
    /// Dotted path from the root (`dwell.epsilon`; an array of tables adds no index).
    path: String,
    /// Index of the element of the outermost array of tables the key is in (`[[robots]]`).
    index: Option<usize>,
    /// Byte range of the key, and of its value.
    key: Range<usize>,
    value: Range<usize>,
    /// Whether the value is a table (a `[header]`, an inline table or a dotted key's parent).
    table: bool,
}

/// Every key of a document with its place in the text.
#[derive(Debug, Clone, Default)]
pub(crate) struct Spans {
    entries: Vec<Entry>,
    /// Byte offset of the start of each line.
    lines: Vec<usize>,
}

impl Spans {
    /// The keys of `text`; empty when it is not valid TOML (its parse error then says where).
    pub fn of(text: &str) -> Self {
        let lines = std::iter::once(0).chain(text.match_indices('\n').map(|(i, _)| i + 1)).collect();
        let mut spans = Self { entries: Vec::new(), lines };
        if let Ok(doc) = DeTable::parse(text) {
            spans.walk(doc.get_ref(), "", None);
        }
        spans
    }

    fn walk(&mut self, table: &DeTable<'_>, prefix: &str, index: Option<usize>) {
        for (k, v) in table {
            let path = if prefix.is_empty() { k.get_ref().to_string() } else { format!("{prefix}.{}", k.get_ref()) };
            let is_table = matches!(v.get_ref(), DeValue::Table(_));
            self.entries.push(Entry { path: path.clone(), index, key: k.span(), value: v.span(), table: is_table });
            match v.get_ref() {
                DeValue::Table(t) => self.walk(t, &path, index),
                DeValue::Array(a) => {
                    for (i, el) in a.iter().enumerate() {
                        if let DeValue::Table(t) = el.get_ref() {
                            let index = Some(index.unwrap_or(i));
                            // The element itself (its `[[header]]`), so a field it lacks is
                            // placed at its header.
                            let span = el.span();
                            self.entries.push(Entry {
                                path: path.clone(),
                                index,
                                key: span.clone(),
                                value: span,
                                table: true,
                            });
                            self.walk(t, &path, index);
                        }
                    }
                }
                _ => {}
            }
        }
    }

    /// 1-based line of byte `offset`.
    pub fn line_of_offset(&self, offset: usize) -> usize {
        self.lines.partition_point(|&start| start <= offset).max(1)
    }

    /// 1-based line where dotted `field` is written (in element `index` of an array of tables,
    /// when given), or else where its nearest parent is.
    pub fn line_of(&self, field: &str, index: Option<usize>) -> Option<usize> {
        let mut path = field;
        loop {
            let found = self.entries.iter().find(|e| e.path == path && (index.is_none() || e.index == index));
            if let Some(e) = found {
                return Some(self.line_of_offset(e.key.start));
            }
            path = &path[..path.rfind('.')?];
        }
    }

    /// The table in force at byte `offset`, and the key written there (if any): the innermost
    /// key whose own span, or whose value's, holds the offset.
    pub fn table_and_key_at(&self, offset: usize) -> (String, Option<String>) {
        let holds = |r: &Range<usize>| r.start <= offset && offset < r.end.max(r.start + 1);
        let innermost = self
            .entries
            .iter()
            .filter(|e| holds(&e.key) || holds(&e.value))
            .min_by_key(|e| (e.value.end - e.value.start, std::cmp::Reverse(e.path.len())));
        if let Some(e) = innermost {
            let (table, key) = match e.path.rsplit_once('.') {
                Some((t, k)) => (t.to_owned(), k.to_owned()),
                None => (String::new(), e.path.clone()),
            };
            return if e.table { (e.path.clone(), None) } else { (table, Some(key)) };
        }
        // Between keys: the last table whose header is at or before the offset.
        let table = self
            .entries
            .iter()
            .filter(|e| e.table && e.key.start <= offset)
            .max_by_key(|e| e.key.start)
            .map(|e| e.path.clone())
            .unwrap_or_default();
        (table, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "name = \"x\"\nagents = 3\n\n[dwell]\nn0 = 1.0\nepsilon = 0.3\n\n[[robots]]\nid = 0\noffset = { x = 1.0, y = 2.0 }\n\n[[robots]]\nid = 1\n[robots.limits]\nv_max = 0.2\n";

    #[test]
    fn fields_are_found_on_their_lines_and_missing_ones_at_their_parent() {
        let s = Spans::of(DOC);
        assert_eq!(s.line_of("agents", None), Some(2));
        assert_eq!(s.line_of("dwell", None), Some(4));
        assert_eq!(s.line_of("dwell.epsilon", None), Some(6));
        assert_eq!(s.line_of("dwell.mu", None), Some(4), "not written: its table");
        assert_eq!(s.line_of("robots.id", Some(1)), Some(13));
        assert_eq!(s.line_of("robots.offset.y", Some(0)), Some(10));
        assert_eq!(s.line_of("robots.limits.v_max", Some(1)), Some(15));
        assert_eq!(s.line_of("nothing", None), None);
    }

    #[test]
    fn an_offset_names_the_table_and_key_written_there() {
        let s = Spans::of(DOC);
        let at = |needle: &str| s.table_and_key_at(DOC.find(needle).unwrap());
        assert_eq!(at("0.3"), ("dwell".to_owned(), Some("epsilon".to_owned())));
        assert_eq!(at("agents"), (String::new(), Some("agents".to_owned())));
        assert_eq!(at("y = 2.0"), ("robots.offset".to_owned(), Some("y".to_owned())));
        assert_eq!(s.line_of_offset(DOC.find("v_max").unwrap()), 15);
        assert_eq!(s.line_of_offset(0), 1);
    }
}
