//! The CLIP ViT-B/32 text encoder (the paper's text tower, 512-d) in burn, loading a Hugging
//! Face `model.safetensors` (`openai/clip-vit-base-patch32` layout: `text_model.*`,
//! `text_projection.weight`; vision keys, `logit_scale` and `position_ids` are ignored and
//! reported as unused) with `config.json` (HF defaults filled in), and the CLIP byte-level BPE
//! tokenizer from the user's `tokenizer.json` or the MIT `bpe_simple_vocab_16e6.txt(.gz)`.
//!
//! No CLIP weights ship with ovexp (none are redistributable through a package registry); parity
//! is tested on a tiny randomly initialised `CLIPTextModelWithProjection` (not CLIP).

use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

use burn::tensor::activation::{gelu, sigmoid, softmax};
use burn::tensor::{Device, Int, Tensor, TensorData};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use unicode_normalization::UnicodeNormalization;

use super::layers::{LayerNorm, Linear, Weights};
use crate::{Error, Result};

/// Context length.
pub const CONTEXT: usize = 77;

/// `CLIPTextConfig` fields with HF defaults (openai/clip-vit-base-patch32's `text_config` sets
/// almost none of them).
#[derive(Debug, Clone, Deserialize)]
#[serde(default)]
pub struct ClipTextConfig {
    pub vocab_size: usize,
    pub hidden_size: usize,
    pub intermediate_size: usize,
    pub num_hidden_layers: usize,
    pub num_attention_heads: usize,
    pub max_position_embeddings: usize,
    pub hidden_act: String,
    pub layer_norm_eps: f64,
    pub projection_dim: usize,
}

impl Default for ClipTextConfig {
    fn default() -> Self {
        ClipTextConfig {
            vocab_size: 49408,
            hidden_size: 512,
            intermediate_size: 2048,
            num_hidden_layers: 12,
            num_attention_heads: 8,
            max_position_embeddings: 77,
            hidden_act: "quick_gelu".into(),
            layer_norm_eps: 1e-5,
            projection_dim: 512,
        }
    }
}

impl ClipTextConfig {
    /// From a `config.json`: a `CLIPModel` config (`text_config` + top-level `projection_dim`) or
    /// a flat `CLIPTextConfig`.
    pub fn from_json(v: &serde_json::Value) -> std::result::Result<Self, String> {
        let mut cfg: ClipTextConfig = match v.get("text_config") {
            Some(t) => serde_json::from_value(t.clone()).map_err(|e| e.to_string())?,
            None => serde_json::from_value(v.clone()).map_err(|e| e.to_string())?,
        };
        if let Some(p) = v.get("projection_dim").and_then(|p| p.as_u64()) {
            cfg.projection_dim = p as usize;
        }
        Ok(cfg)
    }
}

struct Block {
    ln1: LayerNorm,
    q: Linear,
    k: Linear,
    v: Linear,
    out: Linear,
    ln2: LayerNorm,
    fc1: Linear,
    fc2: Linear,
}

/// CLIP text tower + projection.
pub struct ClipTextEncoder {
    pub config: ClipTextConfig,
    /// Model id recorded in tables (from `config.json` `_name_or_path`, else `clip-text`).
    pub id: String,
    pub weights_sha256: String,
    /// Tensors of the file the text tower does not use (vision tower, `logit_scale`, ...).
    pub unused: Vec<String>,
    device: Device,
    token_embedding: Tensor<2>,
    position_embedding: Tensor<2>,
    blocks: Vec<Block>,
    final_norm: LayerNorm,
    projection: Linear,
    tokenizer: Option<ClipTokenizer>,
}

impl ClipTextEncoder {
    /// Loads `dir/model.safetensors`, `dir/config.json` and a tokenizer (`dir/tokenizer.json` or
    /// `dir/bpe_simple_vocab_16e6.txt[.gz]`).
    pub fn load(dir: &Path, device: &Device) -> Result<Self> {
        let cfg_path = dir.join("config.json");
        let v: serde_json::Value = serde_json::from_str(&crate::io::read_text(&cfg_path)?).map_err(|e| Error::format(&cfg_path, e.to_string()))?;
        let config = ClipTextConfig::from_json(&v).map_err(|e| Error::format(&cfg_path, format!("not a CLIP config: {e}")))?;
        let id = v.get("_name_or_path").and_then(|s| s.as_str()).filter(|s| !s.is_empty()).unwrap_or("clip-text").to_string();
        let tokenizer = ClipTokenizer::load_dir(dir)?;
        Self::from_safetensors(&dir.join("model.safetensors"), config, &id, Some(tokenizer), device)
    }

    /// Weights only (token ids given directly; used by the parity fixture).
    pub fn from_safetensors(path: &Path, config: ClipTextConfig, id: &str, tokenizer: Option<ClipTokenizer>, device: &Device) -> Result<Self> {
        let bytes = crate::io::read(path)?;
        let sha = crate::io::hex(&Sha256::digest(&bytes));
        let (h, i) = (config.hidden_size, config.intermediate_size);
        if !matches!(config.hidden_act.as_str(), "quick_gelu" | "gelu") {
            return Err(Error::format(path, format!("hidden_act {:?} is not supported by the CLIP text encoder (quick_gelu or gelu)", config.hidden_act)));
        }
        if config.num_attention_heads == 0 || h % config.num_attention_heads != 0 {
            return Err(Error::format(path, "hidden_size must be a multiple of num_attention_heads"));
        }
        let wt = Weights::new(&bytes, path, device, &[""])?;
        let eps = config.layer_norm_eps;
        let mut blocks = Vec::new();
        for l in 0..config.num_hidden_layers {
            let p = format!("text_model.encoder.layers.{l}");
            blocks.push(Block {
                ln1: wt.norm(&format!("{p}.layer_norm1"), h, eps)?,
                q: wt.linear(&format!("{p}.self_attn.q_proj"), h, h, true)?,
                k: wt.linear(&format!("{p}.self_attn.k_proj"), h, h, true)?,
                v: wt.linear(&format!("{p}.self_attn.v_proj"), h, h, true)?,
                out: wt.linear(&format!("{p}.self_attn.out_proj"), h, h, true)?,
                ln2: wt.norm(&format!("{p}.layer_norm2"), h, eps)?,
                fc1: wt.linear(&format!("{p}.mlp.fc1"), h, i, true)?,
                fc2: wt.linear(&format!("{p}.mlp.fc2"), i, h, true)?,
            });
        }
        let enc = ClipTextEncoder {
            token_embedding: wt.mat("text_model.embeddings.token_embedding.weight", [config.vocab_size, h])?,
            position_embedding: wt.mat("text_model.embeddings.position_embedding.weight", [config.max_position_embeddings, h])?,
            final_norm: wt.norm("text_model.final_layer_norm", h, eps)?,
            projection: wt.linear("text_projection", h, config.projection_dim, false)?,
            blocks,
            unused: Vec::new(),
            id: id.to_string(),
            weights_sha256: sha,
            device: device.clone(),
            tokenizer,
            config,
        };
        Ok(ClipTextEncoder { unused: wt.unused(), ..enc })
    }

    /// Projected text embedding of token ids (`[SOT] … [EOT]`, unpadded: the causal mask makes
    /// padding irrelevant), pooled at the first maximum id (the EOT, HF's legacy pooling).
    ///
    /// # Shapes
    /// ids `[L]` (L ≤ 77) → `[projection_dim]`.
    pub fn embed_ids(&self, ids: &[u32], normalize: bool) -> Result<Vec<f32>> {
        let l = ids.len();
        if l == 0 || l > self.config.max_position_embeddings {
            return Err(Error::Config(format!("{l} tokens; CLIP takes 1..={}", self.config.max_position_embeddings)));
        }
        if let Some(&bad) = ids.iter().find(|&&i| i as usize >= self.config.vocab_size) {
            return Err(Error::Config(format!("token id {bad} is outside the vocabulary ({})", self.config.vocab_size)));
        }
        let (h, nh) = (self.config.hidden_size, self.config.num_attention_heads);
        let hd = h / nh;
        let idx = Tensor::<1, Int>::from_data(TensorData::new(ids.iter().map(|&i| i as i64).collect::<Vec<_>>(), [l]), &self.device);
        let mut x = self.token_embedding.clone().select(0, idx) + self.position_embedding.clone().slice([0..l]); // [L, H]
        let mask: Vec<f32> = (0..l * l).map(|k| if k % l > k / l { f32::NEG_INFINITY } else { 0.0 }).collect();
        let mask = Tensor::<2>::from_data(TensorData::new(mask, [l, l]), &self.device).unsqueeze::<3>(); // [1, L, L]
        let scale = (hd as f64).powf(-0.5);
        for b in &self.blocks {
            let heads = |t: Tensor<2>| t.reshape([l, nh, hd]).swap_dims(0, 1); // [nh, L, hd]
            let y = b.ln1.forward(x.clone());
            let q = heads(b.q.forward(y.clone())) * scale;
            let k = heads(b.k.forward(y.clone()));
            let v = heads(b.v.forward(y));
            let att = softmax(q.matmul(k.swap_dims(1, 2)) + mask.clone(), 2); // [nh, L, L]
            x = x + b.out.forward(att.matmul(v).swap_dims(0, 1).reshape([l, h]));
            let y = b.fc1.forward(b.ln2.forward(x.clone()));
            let y = match self.config.hidden_act.as_str() {
                "gelu" => gelu(y),
                _ => y.clone() * sigmoid(y * 1.702), // quick_gelu (the only other value `from_safetensors` accepts)
            };
            x = x + b.fc2.forward(y);
        }
        let x = self.final_norm.forward(x);
        let eot = ids.iter().enumerate().max_by_key(|&(i, &v)| (v, std::cmp::Reverse(i))).map(|(i, _)| i).unwrap_or(l - 1);
        let pooled = x.slice([eot..eot + 1]); // [1, H]
        let out: Vec<f32> = self.projection.forward(pooled).into_data().try_to_vec::<f32>().map_err(|e| Error::Runtime(format!("reading the embedding: {e:?}")))?;
        if !normalize {
            return Ok(out);
        }
        let n = out.iter().map(|a| a * a).sum::<f32>().sqrt().max(1e-12);
        Ok(out.into_iter().map(|a| a / n).collect())
    }

    /// Embeds a text with the CLIP tokenizer (truncated to 77 tokens).
    pub fn embed(&self, text: &str, normalize: bool) -> Result<Vec<f32>> {
        let tok = self.tokenizer.as_ref().ok_or_else(|| Error::Config("this CLIP encoder was loaded without a tokenizer".into()))?;
        self.embed_ids(&tok.encode(text)?, normalize)
    }
}

/// CLIP's byte-level BPE tokenizer.
#[derive(Debug, Clone)]
pub struct ClipTokenizer {
    encoder: HashMap<String, u32>,
    ranks: HashMap<(String, String), usize>,
    byte_map: Vec<char>,
    sot: u32,
    eot: u32,
}

/// GPT-2's byte order: the printable bytes first, then the rest (`bytes_to_unicode().keys()`).
fn byte_order() -> Vec<u32> {
    let mut bs: Vec<u32> = (b'!' as u32..=b'~' as u32).chain(0xA1..=0xAC).chain(0xAE..=0xFF).collect();
    for b in 0..256u32 {
        if !bs.contains(&b) {
            bs.push(b);
        }
    }
    bs
}

/// GPT-2's `bytes_to_unicode`: printable bytes map to themselves, the rest to 256 + n.
fn bytes_to_unicode() -> Vec<char> {
    let mut map = vec!['\0'; 256];
    let mut n = 0;
    for b in byte_order() {
        let printable = (b'!' as u32..=b'~' as u32).contains(&b) || (0xA1..=0xAC).contains(&b) || (0xAE..=0xFF).contains(&b);
        let c = if printable {
            b
        } else {
            n += 1;
            255 + n
        };
        map[b as usize] = char::from_u32(c).expect("valid code point");
    }
    map
}

impl ClipTokenizer {
    /// From `bpe_simple_vocab_16e6.txt` content (OpenAI's merges file).
    pub fn from_merges_text(text: &str) -> std::result::Result<Self, String> {
        let lines: Vec<&str> = text.lines().collect();
        if lines.len() < 48_895 {
            return Err(format!("{} lines; bpe_simple_vocab_16e6 has 262,146", lines.len()));
        }
        let merges: Vec<(String, String)> = lines[1..48_895]
            .iter()
            .map(|l| l.split_once(' ').map(|(a, b)| (a.to_string(), b.to_string())).ok_or(format!("bad merge line {l:?}")))
            .collect::<std::result::Result<_, _>>()?;
        let byte_map = bytes_to_unicode();
        // OpenAI orders the byte symbols as bytes_to_unicode().values(), i.e. printable first.
        let mut vocab: Vec<String> = byte_order().into_iter().map(|b| byte_map[b as usize].to_string()).collect();
        let with_w: Vec<String> = vocab.iter().map(|v| format!("{v}</w>")).collect();
        vocab.extend(with_w);
        for (a, b) in &merges {
            vocab.push(format!("{a}{b}"));
        }
        vocab.push("<|startoftext|>".into());
        vocab.push("<|endoftext|>".into());
        let encoder: HashMap<String, u32> = vocab.into_iter().enumerate().map(|(i, t)| (t, i as u32)).collect();
        let ranks = merges.into_iter().enumerate().map(|(i, m)| (m, i)).collect();
        Ok(ClipTokenizer { sot: encoder["<|startoftext|>"], eot: encoder["<|endoftext|>"], encoder, ranks, byte_map })
    }

    /// From an HF `tokenizer.json` (BPE model with `vocab` and `merges`).
    pub fn from_tokenizer_json(v: &serde_json::Value) -> std::result::Result<Self, String> {
        let vocab = v["model"]["vocab"].as_object().ok_or("no model.vocab")?;
        let encoder: HashMap<String, u32> = vocab.iter().filter_map(|(k, id)| id.as_u64().map(|i| (k.clone(), i as u32))).collect();
        let merges = v["model"]["merges"].as_array().ok_or("no model.merges")?;
        let mut ranks = HashMap::new();
        for (i, m) in merges.iter().enumerate() {
            let pair = match m {
                serde_json::Value::String(s) => s.split_once(' ').map(|(a, b)| (a.to_string(), b.to_string())),
                serde_json::Value::Array(a) if a.len() == 2 => Some((a[0].as_str().unwrap_or("").to_string(), a[1].as_str().unwrap_or("").to_string())),
                _ => None,
            }
            .ok_or(format!("bad merge {m}"))?;
            ranks.insert(pair, i);
        }
        let id = |t: &str| encoder.get(t).copied().ok_or(format!("vocabulary lacks {t}"));
        Ok(ClipTokenizer { sot: id("<|startoftext|>")?, eot: id("<|endoftext|>")?, encoder, ranks, byte_map: bytes_to_unicode() })
    }

    /// From a folder: `tokenizer.json`, else `bpe_simple_vocab_16e6.txt[.gz]`.
    pub fn load_dir(dir: &Path) -> Result<Self> {
        let tj = dir.join("tokenizer.json");
        if tj.exists() {
            let v: serde_json::Value = serde_json::from_str(&crate::io::read_text(&tj)?).map_err(|e| Error::format(&tj, e.to_string()))?;
            return Self::from_tokenizer_json(&v).map_err(|m| Error::format(&tj, m));
        }
        for name in ["bpe_simple_vocab_16e6.txt.gz", "bpe_simple_vocab_16e6.txt"] {
            let p = dir.join(name);
            if p.exists() {
                return Self::load_merges(&p);
            }
        }
        Err(Error::format(dir, "no CLIP tokenizer: put tokenizer.json or bpe_simple_vocab_16e6.txt.gz beside the weights"))
    }

    /// From a `bpe_simple_vocab_16e6.txt` or `.txt.gz` file.
    pub fn load_merges(path: &Path) -> Result<Self> {
        let bytes = crate::io::read(path)?;
        let text = if path.extension().is_some_and(|e| e == "gz") {
            let mut s = String::new();
            flate2::read::GzDecoder::new(&bytes[..]).read_to_string(&mut s).map_err(|e| Error::format(path, format!("not gzip text: {e}")))?;
            s
        } else {
            String::from_utf8(bytes).map_err(|e| Error::format(path, e.to_string()))?
        };
        Self::from_merges_text(&text).map_err(|m| Error::format(path, m))
    }

    fn bpe(&self, token: &str) -> Vec<String> {
        let chars: Vec<char> = token.chars().collect();
        let mut word: Vec<String> = chars.iter().map(|c| c.to_string()).collect();
        if let Some(last) = word.last_mut() {
            last.push_str("</w>");
        }
        loop {
            if word.len() < 2 {
                break;
            }
            let best = (0..word.len() - 1).filter_map(|i| self.ranks.get(&(word[i].clone(), word[i + 1].clone())).map(|&r| (r, i))).min();
            let Some((_, i)) = best else { break };
            let (first, second) = (word[i].clone(), word[i + 1].clone());
            let mut merged = Vec::with_capacity(word.len());
            let mut i = 0;
            while i < word.len() {
                if i + 1 < word.len() && word[i] == first && word[i + 1] == second {
                    merged.push(format!("{first}{second}"));
                    i += 2;
                } else {
                    merged.push(word[i].clone());
                    i += 1;
                }
            }
            word = merged;
        }
        word
    }

    /// Body ids of a text (no start/end tokens). Cleaning as HF's CLIPTokenizer: NFC, white
    /// space collapsed, lower case (no ftfy, no HTML unescaping).
    ///
    /// A BPE piece the vocabulary lacks is an error (it would otherwise become the end-of-text
    /// id, and pooling at the first end-of-text would embed a truncated text without a word).
    pub fn encode_body(&self, text: &str) -> Result<Vec<u32>> {
        let clean: String = text.nfc().collect::<String>().split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase();
        let mut ids = Vec::new();
        for piece in pre_tokenize(&clean) {
            if piece == "<|startoftext|>" || piece == "<|endoftext|>" {
                ids.push(self.encoder[piece.as_str()]);
                continue;
            }
            let mapped: String = piece.bytes().map(|b| self.byte_map[b as usize]).collect();
            for t in self.bpe(&mapped) {
                let id = self.encoder.get(&t).copied().ok_or_else(|| {
                    Error::Config(format!("CLIP tokenizer: the vocabulary has no id for the BPE piece {t:?} of {text:?}; the tokenizer file is incomplete or not CLIP's"))
                })?;
                ids.push(id);
            }
        }
        Ok(ids)
    }

    /// `[SOT] body [EOT]`, truncated to 77 with the EOT kept last (`clip.tokenize(truncate=True)`).
    pub fn encode(&self, text: &str) -> Result<Vec<u32>> {
        let mut ids = vec![self.sot];
        ids.extend(self.encode_body(text)?);
        ids.push(self.eot);
        if ids.len() > CONTEXT {
            ids.truncate(CONTEXT);
            ids[CONTEXT - 1] = self.eot;
        }
        Ok(ids)
    }
}

/// CLIP's pattern `<|startoftext|>|<|endoftext|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+`.
fn pre_tokenize(text: &str) -> Vec<String> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    let starts = |i: usize, s: &str| chars[i..].iter().take(s.chars().count()).copied().eq(s.chars());
    while i < chars.len() {
        let c = chars[i];
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        if let Some(sp) = ["<|startoftext|>", "<|endoftext|>"].into_iter().find(|s| starts(i, s)) {
            out.push(sp.to_string());
            i += sp.chars().count();
            continue;
        }
        if c == '\'' {
            if let Some(cn) = ["'s", "'t", "'re", "'ve", "'m", "'ll", "'d"].into_iter().find(|s| starts(i, s)) {
                out.push(cn.to_string());
                i += cn.chars().count();
                continue;
            }
        }
        let start = i;
        if c.is_alphabetic() {
            while i < chars.len() && chars[i].is_alphabetic() {
                i += 1;
            }
        } else if c.is_numeric() {
            i += 1;
        } else {
            while i < chars.len() && !chars[i].is_whitespace() && !chars[i].is_alphabetic() && !chars[i].is_numeric() {
                i += 1;
            }
        }
        out.push(chars[start..i].iter().collect());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pre_tokenizer_follows_the_clip_pattern() {
        assert_eq!(pre_tokenize("it's a bed 22!!"), vec!["it", "'s", "a", "bed", "2", "2", "!!"]);
        assert_eq!(pre_tokenize("chest_of_drawers"), vec!["chest", "_", "of", "_", "drawers"]);
        assert_eq!(pre_tokenize("<|endoftext|>x"), vec!["<|endoftext|>", "x"]);
    }

    #[test]
    fn bytes_to_unicode_is_a_bijection() {
        let m = bytes_to_unicode();
        let set: std::collections::HashSet<char> = m.iter().copied().collect();
        assert_eq!(set.len(), 256);
        assert_eq!(m[b'a' as usize], 'a');
        assert_eq!(m[b' ' as usize], 'Ġ');
    }
}
