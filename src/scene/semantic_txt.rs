//! `<scene>.semantic.txt`, HM3DSem's semantic scene descriptor: a header line containing
//! `HM3D Semantic Annotations`, then one object per line, `id,RRGGBB,"raw name",region`
//! (habitat-sim `HM3DSemanticScene.cpp`). Names are always quoted and may contain commas.
//! Instance id 0 is habitat's implicit "Unknown" (black); it is added if the file lacks it.

use std::collections::HashMap;
use std::path::Path;

use crate::{Error, Result};

/// The header substring habitat-sim requires on line 1.
pub const HEADER_TAG: &str = "HM3D Semantic Annotations";

/// One object instance of a semantic descriptor.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SemanticEntry {
    /// HM3DSem instance id (0 = Unknown).
    pub id: u16,
    /// Packed colour `R << 16 | G << 8 | B`.
    pub color: u32,
    /// Raw category name, verbatim.
    pub raw_name: String,
    /// Region (room) id; -1 for Unknown.
    pub region: i32,
}

/// A parsed `semantic.txt`.
#[derive(Debug, Clone, Default)]
pub struct SemanticTable {
    /// Entries in file order, with id 0 (Unknown) first.
    pub entries: Vec<SemanticEntry>,
    by_color: HashMap<u32, u16>,
    by_id: HashMap<u16, usize>,
    /// Colours listed by more than one entry (the first entry keeps the colour).
    pub duplicate_colors: usize,
}

/// Largest instance id accepted (ids are u16 downstream, as in habitat-sim; 65535 is reserved).
pub const MAX_INSTANCE_ID: u16 = u16::MAX - 1;

impl SemanticTable {
    /// Parses descriptor text; `path` names the file in errors (with 1-based line numbers).
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut lines = text.split('\n').enumerate();
        let bad = |line: usize, msg: String| Error::Parse { path: path.to_path_buf(), line, msg };
        match lines.next() {
            Some((_, h)) if h.contains(HEADER_TAG) => {}
            Some((_, h)) => return Err(bad(1, format!("header {:?} does not contain {HEADER_TAG:?}; is this an HM3DSem semantic.txt?", h.trim_end()))),
            None => return Err(bad(1, "empty file".into())),
        }
        let mut table = SemanticTable::default();
        table.push(SemanticEntry { id: 0, color: 0, raw_name: "Unknown".into(), region: -1 });
        for (i, line) in lines {
            let n = i + 1;
            let line = line.trim_end_matches('\r');
            if line.trim().is_empty() {
                continue;
            }
            let entry = parse_line(line).map_err(|m| bad(n, format!("{m} in line {line:?}; expected id,RRGGBB,\"name\",region")))?;
            if entry.id == 0 {
                // An explicit Unknown entry replaces the implicit one.
                table.entries[0] = entry;
                continue;
            }
            if table.by_id.contains_key(&entry.id) {
                return Err(bad(n, format!("instance id {} is listed twice", entry.id)));
            }
            table.push(entry);
        }
        Ok(table)
    }

    fn push(&mut self, e: SemanticEntry) {
        self.by_id.insert(e.id, self.entries.len());
        if e.color != 0 {
            if self.by_color.contains_key(&e.color) {
                self.duplicate_colors += 1;
            } else {
                self.by_color.insert(e.color, e.id);
            }
        }
        self.entries.push(e);
    }

    /// Instance id for a packed colour; black and unlisted colours are `None`.
    #[inline]
    pub fn id_for_color(&self, color: u32) -> Option<u16> {
        self.by_color.get(&color).copied()
    }

    /// The entry with instance id `id`.
    pub fn get(&self, id: u16) -> Option<&SemanticEntry> {
        self.by_id.get(&id).map(|&i| &self.entries[i])
    }

    /// Number of entries including Unknown.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True if only Unknown is present.
    pub fn is_empty(&self) -> bool {
        self.entries.len() <= 1
    }

    /// Serialises the table in HM3DSem format (header + one line per entry, Unknown omitted).
    pub fn to_text(&self) -> String {
        let mut s = String::from(HEADER_TAG);
        s.push('\n');
        for e in self.entries.iter().filter(|e| e.id != 0) {
            s.push_str(&format!("{},{:06X},\"{}\",{}\n", e.id, e.color, e.raw_name, e.region));
        }
        s
    }

    /// Builds a table from entries (id 0 is added if missing). Used by the house generator.
    pub fn from_entries(entries: impl IntoIterator<Item = SemanticEntry>) -> Self {
        let mut t = SemanticTable::default();
        t.push(SemanticEntry { id: 0, color: 0, raw_name: "Unknown".into(), region: -1 });
        for e in entries {
            if e.id != 0 {
                t.push(e);
            }
        }
        t
    }
}

fn parse_line(line: &str) -> std::result::Result<SemanticEntry, String> {
    let open = line.find('"').ok_or("no quoted name")?;
    let close = line.rfind('"').filter(|&c| c > open).ok_or("unterminated quoted name")?;
    let head = &line[..open];
    let raw_name = line[open + 1..close].to_string();
    let tail = line[close + 1..].trim();
    let mut fields = head.split(',').map(str::trim);
    let id_s = fields.next().unwrap_or("");
    let color_s = fields.next().ok_or("missing colour")?;
    if fields.next().map(|s| !s.is_empty()).unwrap_or(true) || fields.next().is_some() {
        return Err("expected `id,RRGGBB,` before the name".into());
    }
    let id: u32 = id_s.parse().map_err(|_| format!("instance id {id_s:?} is not a non-negative integer"))?;
    if id > MAX_INSTANCE_ID as u32 {
        return Err(format!("instance id {id} exceeds {MAX_INSTANCE_ID}"));
    }
    if color_s.len() != 6 || !color_s.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!("colour {color_s:?} is not 6 hex digits"));
    }
    let color = u32::from_str_radix(color_s, 16).map_err(|e| e.to_string())?;
    let region_s = tail.strip_prefix(',').ok_or("missing `,region` after the name")?.trim();
    let region: i32 = region_s.parse().map_err(|_| format!("region {region_s:?} is not an integer"))?;
    Ok(SemanticEntry { id: id as u16, color, raw_name, region })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<SemanticTable> {
        SemanticTable::parse(s, Path::new("x.semantic.txt"))
    }

    #[test]
    fn parses_quotes_commas_and_crlf() {
        let t = parse("HM3D Semantic Annotations\r\n1,C9C373,\"door\",0\r\n313,23694c,\"refrigerator, cabinet\",9\r\n\r\n").unwrap();
        assert_eq!(t.len(), 3);
        let e = t.get(313).unwrap();
        assert_eq!(e.raw_name, "refrigerator, cabinet");
        assert_eq!(e.color, 0x23694C);
        assert_eq!(e.region, 9);
        assert_eq!(t.id_for_color(0xC9C373), Some(1));
        assert_eq!(t.id_for_color(0), None);
        assert_eq!(t.get(0).unwrap().raw_name, "Unknown");
    }

    #[test]
    fn bad_line_reports_its_line_number() {
        let e = parse("HM3D Semantic Annotations\n1,C9C373,\"door\",0\n2,XYZ,\"wall\",1\n").unwrap_err().to_string();
        assert!(e.starts_with("x.semantic.txt:3:"), "{e}");
        assert!(e.contains("hex"), "{e}");
        let e = parse("HM3D Semantic Annotations\n1,C9C373,\"door,0\n").unwrap_err().to_string();
        assert!(e.contains(":2:") && e.contains("unterminated"), "{e}");
        let e = parse("HM3D Semantic Annotations\n1,C9C373,\"door\",0\n1,C9C374,\"door\",0\n").unwrap_err().to_string();
        assert!(e.contains(":3:") && e.contains("twice"), "{e}");
        let e = parse("something else\n").unwrap_err().to_string();
        assert!(e.contains(":1:") && e.contains("header"), "{e}");
        assert!(parse("HM3D Semantic Annotations\n70000,000001,\"a\",0\n").is_err());
        assert!(parse("HM3D Semantic Annotations\n1,000001,\"a\"\n").is_err());
    }

    #[test]
    fn text_round_trip() {
        let t = SemanticTable::from_entries([
            SemanticEntry { id: 1, color: 0x0000FF, raw_name: "chair".into(), region: 2 },
            SemanticEntry { id: 2, color: 0xABCDEF, raw_name: "a, b".into(), region: 0 },
        ]);
        let u = parse(&t.to_text()).unwrap();
        assert_eq!(t.entries, u.entries);
    }
}
