//! Embedding tables: a `[K, C]` f32 matrix of text embeddings with the K names in order, stored
//! as safetensors (tensor `embeddings`) with metadata: `names` (JSON list), `encoder` (model
//! name), `weights_sha256`, `prompt` (template with `{}`), `normalized` (`true` if rows are
//! L2-normalised) and `command` (how it was made).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use crate::{Error, Result};

/// A loaded embedding table.
#[derive(Debug, Clone, PartialEq)]
pub struct EmbeddingTable {
    pub names: Vec<String>,
    /// Row-major `[K, C]`.
    pub vectors: Vec<f32>,
    pub dim: usize,
    /// Encoder id: model name (e.g. `sentence-transformers/all-MiniLM-L6-v2`).
    pub encoder: String,
    pub weights_sha256: String,
    pub prompt: String,
    pub normalized: bool,
    /// The command that made the table (provenance).
    pub command: String,
    index: HashMap<String, usize>,
}

impl EmbeddingTable {
    /// Builds a table, checking shape, finiteness and duplicate names.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        names: Vec<String>,
        vectors: Vec<f32>,
        dim: usize,
        encoder: &str,
        weights_sha256: &str,
        prompt: &str,
        normalized: bool,
        command: &str,
    ) -> std::result::Result<Self, String> {
        if dim == 0 || vectors.len() != names.len() * dim {
            return Err(format!("{} values for {} names of dimension {dim}", vectors.len(), names.len()));
        }
        if let Some(i) = vectors.iter().position(|v| !v.is_finite()) {
            return Err(format!("row {} ({:?}) holds a NaN or infinite value", i / dim, names[i / dim]));
        }
        let mut index = HashMap::new();
        for (i, n) in names.iter().enumerate() {
            if index.insert(n.clone(), i).is_some() {
                return Err(format!("name {n:?} is listed twice"));
            }
        }
        Ok(EmbeddingTable {
            names,
            vectors,
            dim,
            encoder: encoder.into(),
            weights_sha256: weights_sha256.into(),
            prompt: prompt.into(),
            normalized,
            command: command.into(),
            index,
        })
    }

    /// The embedding of `name`, or an error that says how to add it.
    pub fn get(&self, name: &str) -> Result<&[f32]> {
        match self.index.get(name) {
            Some(&i) => Ok(&self.vectors[i * self.dim..(i + 1) * self.dim]),
            None => Err(Error::Config(format!(
                "{name:?} is not in the embedding table (encoder {}, {} names); add it with \
                 `ovexp-data embed --encoder … --weights DIR --names FILE --out TABLE` listing every name you need",
                self.encoder,
                self.names.len()
            ))),
        }
    }

    /// True if `name` has a row.
    pub fn contains(&self, name: &str) -> bool {
        self.index.contains_key(name)
    }

    /// Cosine similarity of two names' embeddings.
    pub fn cosine(&self, a: &str, b: &str) -> Result<f32> {
        let (x, y) = (self.get(a)?, self.get(b)?);
        let dot: f32 = x.iter().zip(y).map(|(p, q)| p * q).sum();
        let nx: f32 = x.iter().map(|v| v * v).sum::<f32>().sqrt();
        let ny: f32 = y.iter().map(|v| v * v).sum::<f32>().sqrt();
        Ok(dot / (nx * ny).max(1e-12))
    }

    /// Serialises to safetensors bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut meta = BTreeMap::new();
        meta.insert("names".to_string(), serde_json::to_string(&self.names).expect("strings serialise"));
        meta.insert("encoder".to_string(), self.encoder.clone());
        meta.insert("weights_sha256".to_string(), self.weights_sha256.clone());
        meta.insert("prompt".to_string(), self.prompt.clone());
        meta.insert("normalized".to_string(), self.normalized.to_string());
        meta.insert("command".to_string(), self.command.clone());
        crate::io::f32_safetensors(&[("embeddings", vec![self.names.len(), self.dim], &self.vectors)], Some(meta.into_iter().collect()))
    }

    /// Writes the table atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, &self.to_bytes())
    }

    /// Loads a table, naming the file in every error.
    pub fn load(path: &Path) -> Result<Self> {
        Self::from_bytes(&crate::io::read(path)?).map_err(|m| Error::format(path, m))
    }

    /// Parses safetensors bytes.
    pub fn from_bytes(bytes: &[u8]) -> std::result::Result<Self, String> {
        let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| format!("not a safetensors file: {e}"))?;
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| format!("not a safetensors file: {e}"))?;
        let t = st.tensor("embeddings").map_err(|_| "no `embeddings` tensor; is this an ovexp embedding table?".to_string())?;
        if t.dtype() != safetensors::Dtype::F32 || t.shape().len() != 2 {
            return Err(format!("`embeddings` must be F32 [K, C], found {:?} {:?}", t.dtype(), t.shape()));
        }
        let (k, c) = (t.shape()[0], t.shape()[1]);
        let vectors = crate::io::f32_from_le(t.data());
        let m = meta.metadata().clone().unwrap_or_default();
        let get = |k: &str| m.get(k).cloned().unwrap_or_default();
        let names: Vec<String> = serde_json::from_str(&get("names")).map_err(|e| format!("metadata `names` is not a JSON list of strings: {e}"))?;
        if names.len() != k {
            return Err(format!("{} names for {k} rows", names.len()));
        }
        Self::new(names, vectors, c, &get("encoder"), &get("weights_sha256"), &get("prompt"), get("normalized") == "true", &get("command"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> EmbeddingTable {
        EmbeddingTable::new(vec!["a".into(), "b".into()], vec![1.0, 0.0, 0.6, 0.8], 2, "test-encoder", "00", "{}", true, "test").unwrap()
    }

    #[test]
    fn safetensors_round_trip() {
        let t = table();
        let u = EmbeddingTable::from_bytes(&t.to_bytes()).unwrap();
        assert_eq!(t, u);
        assert!((u.cosine("a", "b").unwrap() - 0.6).abs() < 1e-6);
    }

    #[test]
    fn bad_tables_are_rejected() {
        assert!(EmbeddingTable::new(vec!["a".into(), "a".into()], vec![0.0; 4], 2, "", "", "", false, "").unwrap_err().contains("twice"));
        assert!(EmbeddingTable::new(vec!["a".into()], vec![f32::NAN, 0.0], 2, "", "", "", false, "").unwrap_err().contains("NaN"));
        assert!(EmbeddingTable::new(vec!["a".into()], vec![0.0; 3], 2, "", "", "", false, "").is_err());
        assert!(EmbeddingTable::from_bytes(b"garbage").is_err());
        let e = table().get("zebra").unwrap_err().to_string();
        assert!(e.contains("zebra") && e.contains("ovexp-data embed"), "{e}");
        let bytes = table().to_bytes();
        for cut in [0, 8, bytes.len() / 2, bytes.len() - 1] {
            assert!(EmbeddingTable::from_bytes(&bytes[..cut]).is_err());
        }
    }
}
