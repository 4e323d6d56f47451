//! The training vocabulary: which HM3DSem raw names are which of the N map categories, which are
//! room structure (geometry, never a category) and which goal splits exist.
//!
//! The embedded default, `datasets/vocab/hm3dsem-ovexp92.json`, has the paper's 92 categories
//! (Sec. 3.1 "we curate a list of 92 object categories from HM3DSem") plus `other`; it is derived
//! from HM3DSem v0.2 by `scripts/derive_vocab.py` (provenance inside the file). Goal splits:
//! `objectnav6` (chair, sofa, bed, toilet, plant, tv_monitor; held out in the open-vocabulary
//! setting) and `unseen` (categories that never appear in training: they are `other` in every map).
//!
//! It also names the ten HM3DSem room types ([`RoomType`]) that procedural houses are built from
//! and the model's room head predicts.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;
use std::sync::OnceLock;

use serde::Deserialize;
use sha2::{Digest, Sha256};

use crate::{Error, Result};

/// A room type of HM3DSem's region proposals: the rooms procedural houses are built from and
/// the classes of the model's room head. The order of [`RoomType::ALL`] is the column order of
/// `datasets/vocab/hm3dsem_room_mixes.tsv` and the room head's channel order; it must not change.
///
/// Room names in real HM3DSem scenes and in `layout.json` files are free strings: parse them with
/// [`RoomType::from_name`] (or [`str::parse`]) where they are read, and write [`RoomType::as_str`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RoomType {
    Bathroom,
    Bedroom,
    DiningRoom,
    Garage,
    Hallway,
    Kitchen,
    Laundry,
    LivingRoom,
    Office,
    RecRoom,
}

impl RoomType {
    /// Every room type, in channel order ([`RoomType::index`]).
    pub const ALL: [RoomType; 10] = [
        RoomType::Bathroom,
        RoomType::Bedroom,
        RoomType::DiningRoom,
        RoomType::Garage,
        RoomType::Hallway,
        RoomType::Kitchen,
        RoomType::Laundry,
        RoomType::LivingRoom,
        RoomType::Office,
        RoomType::RecRoom,
    ];

    /// The names of [`RoomType::ALL`], in the same order.
    pub const NAMES: [&'static str; 10] = {
        let mut names = [""; 10];
        let mut i = 0;
        while i < names.len() {
            names[i] = RoomType::ALL[i].as_str();
            i += 1;
        }
        names
    };

    /// The HM3DSem name (`living_room`), as files write it.
    pub const fn as_str(self) -> &'static str {
        match self {
            RoomType::Bathroom => "bathroom",
            RoomType::Bedroom => "bedroom",
            RoomType::DiningRoom => "dining_room",
            RoomType::Garage => "garage",
            RoomType::Hallway => "hallway",
            RoomType::Kitchen => "kitchen",
            RoomType::Laundry => "laundry",
            RoomType::LivingRoom => "living_room",
            RoomType::Office => "office",
            RoomType::RecRoom => "rec_room",
        }
    }

    /// Position in [`RoomType::ALL`] (the room head's channel, the room-mix column).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The room type named exactly `name` (`None` for any other string: HM3DSem's free room
    /// names such as `Unknown room` are no room type).
    pub fn from_name(name: &str) -> Option<RoomType> {
        RoomType::ALL.into_iter().find(|t| t.as_str() == name)
    }
}

impl std::fmt::Display for RoomType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A name that is none of the [`RoomType`]s.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownRoomType(pub String);

impl std::fmt::Display for UnknownRoomType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "unknown room type {:?}; room types are {:?}", self.0, RoomType::NAMES)
    }
}

impl std::error::Error for UnknownRoomType {}

impl std::str::FromStr for RoomType {
    type Err = UnknownRoomType;
    fn from_str(name: &str) -> std::result::Result<Self, Self::Err> {
        RoomType::from_name(name).ok_or_else(|| UnknownRoomType(name.to_string()))
    }
}

/// The embedded vocabulary file.
pub const EMBEDDED_VOCAB_JSON: &str = include_str!("../datasets/vocab/hm3dsem-ovexp92.json");

/// What a raw HM3DSem name is to the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Label {
    /// Room structure (wall, floor, ceiling, door frame, ...): geometry only.
    Structural,
    /// One of the training categories (index into [`Vocabulary::categories`]).
    Category(u16),
    /// A named category of the `unseen` split (index into [`Vocabulary::unseen`]); `other` in maps.
    Unseen(u16),
    /// Anything else: drawn as `other` (explored, no category).
    Other,
}

/// One vocabulary category with the raw names that map to it.
#[derive(Debug, Clone, Deserialize)]
pub struct Category {
    /// Category name as used for text embedding (e.g. `tv_monitor`, `kitchen cabinet`).
    pub name: String,
    /// The mpcat40 class most of its raw names have.
    #[serde(default)]
    pub mpcat40: String,
    /// Instances in HM3DSem v0.2 (all splits).
    #[serde(default)]
    pub instances: u64,
    /// Raw names with their HM3DSem v0.2 instance counts, most frequent first.
    pub raw_names: Vec<(String, u64)>,
}

#[derive(Deserialize)]
struct VocabFile {
    name: String,
    other: String,
    categories: Vec<Category>,
    #[serde(default)]
    unseen_categories: Vec<Category>,
    #[serde(default)]
    structural_raw_names: Vec<String>,
    #[serde(default)]
    splits: BTreeMap<String, Vec<String>>,
}

/// A loaded vocabulary (see the module docs).
#[derive(Debug, Clone)]
pub struct Vocabulary {
    name: String,
    other: String,
    categories: Vec<Category>,
    unseen: Vec<Category>,
    structural: HashSet<String>,
    splits: BTreeMap<String, Vec<String>>,
    raw_index: HashMap<String, Label>,
    hash: String,
}

/// Lower-cases and collapses white space, the normal form raw names are compared in.
pub fn normalize_name(raw: &str) -> String {
    raw.split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase()
}

impl Vocabulary {
    /// The embedded default vocabulary (`hm3dsem-ovexp92`).
    pub fn embedded() -> &'static Vocabulary {
        static V: OnceLock<Vocabulary> = OnceLock::new();
        V.get_or_init(|| Vocabulary::from_json(EMBEDDED_VOCAB_JSON, Path::new("<embedded hm3dsem-ovexp92.json>")).expect("the embedded vocabulary is valid (checked by tests)"))
    }

    /// Loads a vocabulary JSON file (same schema as the embedded one).
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_json(&crate::io::read_text(path)?, path)
    }

    /// Parses a vocabulary from JSON text; `path` is only used in error messages.
    pub fn from_json(text: &str, path: &Path) -> Result<Self> {
        let file: VocabFile = serde_json::from_str(text).map_err(|e| Error::format(path, format!("not a vocabulary file: {e}")))?;
        if file.categories.is_empty() {
            return Err(Error::format(path, "vocabulary has no categories"));
        }
        if file.categories.len() > u16::MAX as usize || file.unseen_categories.len() > u16::MAX as usize {
            return Err(Error::format(path, "too many categories"));
        }
        let mut raw_index = HashMap::new();
        let mut names = HashSet::new();
        for raw in &file.structural_raw_names {
            raw_index.insert(normalize_name(raw), Label::Structural);
        }
        let groups = [(&file.categories, true), (&file.unseen_categories, false)];
        for (cats, train) in groups {
            for (i, c) in cats.iter().enumerate() {
                let name = normalize_name(&c.name);
                if name.is_empty() || name == normalize_name(&file.other) {
                    return Err(Error::format(path, format!("category {i} has an invalid name {:?}", c.name)));
                }
                if !names.insert(name.clone()) {
                    return Err(Error::format(path, format!("category {:?} is listed twice", c.name)));
                }
                let label = if train { Label::Category(i as u16) } else { Label::Unseen(i as u16) };
                raw_index.insert(name, label);
                for (raw, _) in &c.raw_names {
                    raw_index.insert(normalize_name(raw), label);
                }
            }
        }
        for (split, members) in &file.splits {
            for m in members {
                if !names.contains(&normalize_name(m)) {
                    return Err(Error::format(path, format!("split {split:?} names {m:?}, which is not a category")));
                }
            }
        }
        let hash = category_hash(file.categories.iter().map(|c| c.name.as_str()), &file.other);
        Ok(Vocabulary {
            name: file.name,
            other: file.other,
            categories: file.categories,
            unseen: file.unseen_categories,
            structural: file.structural_raw_names.iter().map(|s| normalize_name(s)).collect(),
            splits: file.splits,
            raw_index,
            hash,
        })
    }

    /// Vocabulary name (e.g. `hm3dsem-ovexp92`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The background class name used for explored cells without a category (`other`).
    pub fn other(&self) -> &str {
        &self.other
    }

    /// The N training categories, in map channel order (channel `2 + i`).
    pub fn categories(&self) -> &[Category] {
        &self.categories
    }

    /// Categories of the `unseen` split (never in training maps).
    pub fn unseen(&self) -> &[Category] {
        &self.unseen
    }

    /// Number of training categories N (maps have N + 2 channels).
    pub fn len(&self) -> usize {
        self.categories.len()
    }

    /// Always false: a vocabulary has at least one category.
    pub fn is_empty(&self) -> bool {
        self.categories.is_empty()
    }

    /// sha256 over the category names in order and `other`: identifies the channel layout.
    pub fn hash(&self) -> &str {
        &self.hash
    }

    /// What a raw HM3DSem name is to the map. Unmapped names are [`Label::Other`].
    pub fn classify(&self, raw: &str) -> Label {
        let n = normalize_name(raw);
        if let Some(l) = self.raw_index.get(&n) {
            return *l;
        }
        // habitat-style suffixes ("chair /otherroom") and plurals fall back to their stem.
        if let Some((stem, _)) = n.split_once(" /") {
            if let Some(l) = self.raw_index.get(stem.trim()) {
                return *l;
            }
        }
        if self.structural.contains(&n) { Label::Structural } else { Label::Other }
    }

    /// Name of a label's category (`other` for [`Label::Other`], `structure` for structure).
    pub fn label_name(&self, label: Label) -> &str {
        match label {
            Label::Category(i) => &self.categories[i as usize].name,
            Label::Unseen(i) => &self.unseen[i as usize].name,
            Label::Other => &self.other,
            Label::Structural => "structure",
        }
    }

    /// Index of a training category by name.
    pub fn category_index(&self, name: &str) -> Option<u16> {
        match self.find(name) {
            Some((Label::Category(i), _)) => Some(i),
            _ => None,
        }
    }

    /// Looks a category (training or unseen) up by name.
    pub fn find(&self, name: &str) -> Option<(Label, &Category)> {
        let n = normalize_name(name);
        self.categories
            .iter()
            .enumerate()
            .find(|(_, c)| normalize_name(&c.name) == n)
            .map(|(i, c)| (Label::Category(i as u16), c))
            .or_else(|| self.unseen.iter().enumerate().find(|(_, c)| normalize_name(&c.name) == n).map(|(i, c)| (Label::Unseen(i as u16), c)))
    }

    /// Names of the split `name`, or an error listing the known splits.
    pub fn split(&self, name: &str) -> Result<&[String]> {
        self.splits
            .get(name)
            .map(|v| v.as_slice())
            .ok_or_else(|| Error::Config(format!("unknown goal split {name:?}; vocabulary {} has {:?}", self.name, self.splits.keys().collect::<Vec<_>>())))
    }

    /// Names of all goal splits.
    pub fn split_names(&self) -> impl Iterator<Item = &str> {
        self.splits.keys().map(|s| s.as_str())
    }
}

/// The vocabulary hash ([`Vocabulary::hash`]): SHA-256 of the category names in channel order,
/// each followed by a NUL, then the `other` name. A dataset's manifest records it beside the
/// names, so `ovexp-data verify` can recompute it.
pub fn category_hash<'a>(names: impl IntoIterator<Item = &'a str>, other: &str) -> String {
    let mut h = Sha256::new();
    for n in names {
        h.update(n.as_bytes());
        h.update([0u8]);
    }
    h.update(other.as_bytes());
    crate::io::hex(&h.finalize())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_vocabulary_has_92_categories_and_both_splits() {
        let v = Vocabulary::embedded();
        assert_eq!(v.len(), 92);
        assert_eq!(v.other(), "other");
        let on6 = v.split("objectnav6").unwrap();
        assert_eq!(on6.len(), 6);
        for goal in ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"] {
            assert!(on6.iter().any(|g| g == goal), "{goal}");
            assert!(v.category_index(goal).is_some(), "{goal}");
        }
        let unseen = v.split("unseen").unwrap();
        assert!(unseen.len() >= 20);
        for u in unseen {
            assert!(matches!(v.find(u), Some((Label::Unseen(_), _))), "{u} must not be a training category");
        }
        assert!(v.split("nope").is_err());
    }

    #[test]
    fn raw_names_classify_into_groups_and_structure() {
        let v = Vocabulary::embedded();
        let sofa = Label::Category(v.category_index("sofa").unwrap());
        assert_eq!(v.classify("couch"), sofa);
        assert_eq!(v.classify("  Sofa "), sofa);
        assert_eq!(v.classify("toliet"), Label::Category(v.category_index("toilet").unwrap()));
        assert_eq!(v.classify("tv"), Label::Category(v.category_index("tv_monitor").unwrap()));
        for s in ["wall", "floor", "ceiling", "door frame", "window frame"] {
            assert_eq!(v.classify(s), Label::Structural, "{s}");
        }
        assert_eq!(v.classify("definitely not an hm3d name"), Label::Other);
        assert_eq!(v.classify("chair /otherroom"), Label::Category(v.category_index("chair").unwrap()));
    }

    #[test]
    fn room_types_round_trip_through_their_names() {
        for (i, t) in RoomType::ALL.into_iter().enumerate() {
            assert_eq!(t.index(), i);
            assert_eq!(RoomType::NAMES[i], t.as_str());
            assert_eq!(t.to_string(), t.as_str());
            assert_eq!(RoomType::from_name(t.as_str()), Some(t));
            assert_eq!(t.as_str().parse::<RoomType>(), Ok(t));
            assert_eq!(serde_json::to_string(&t).unwrap(), format!("{:?}", t.as_str()));
            assert_eq!(serde_json::from_str::<RoomType>(&format!("{:?}", t.as_str())).unwrap(), t);
        }
        assert!(RoomType::ALL.windows(2).all(|w| w[0] < w[1]), "ALL is sorted by name and by index");
        for bad in ["Unknown room", "Living_Room", "living room", ""] {
            assert_eq!(RoomType::from_name(bad), None);
            let e = bad.parse::<RoomType>().unwrap_err().to_string();
            assert!(e.contains("unknown room type") && e.contains("rec_room"), "{e}");
        }
    }

    #[test]
    fn room_types_are_the_columns_of_the_room_mixes_and_the_rows_of_the_room_stats() {
        let mixes = include_str!("../datasets/vocab/hm3dsem_room_mixes.tsv");
        let header = mixes.lines().find(|l| !l.starts_with('#')).expect("a header line");
        let columns: Vec<&str> = header.split('\t').collect();
        assert_eq!(columns[..10], RoomType::NAMES, "column order of hm3dsem_room_mixes.tsv");
        assert_eq!(columns[10..], ["scenes"]);
        let stats = include_str!("../datasets/vocab/room_object_stats.tsv");
        let rows: std::collections::BTreeSet<&str> = stats.lines().filter(|l| !l.starts_with('#') && !l.starts_with("room_type")).filter_map(|l| l.split('\t').next()).collect();
        assert_eq!(rows.into_iter().collect::<Vec<_>>(), RoomType::NAMES, "room types of room_object_stats.tsv");
    }

    #[test]
    fn duplicate_category_is_rejected_with_the_file_named() {
        let bad = r#"{"name":"x","other":"other","categories":[{"name":"a","raw_names":[]},{"name":"a","raw_names":[]}]}"#;
        let e = Vocabulary::from_json(bad, Path::new("v.json")).unwrap_err().to_string();
        assert!(e.contains("v.json") && e.contains("twice"), "{e}");
    }
}
