//! Text embeddings: embedding tables (`[K, C]` safetensors with names and encoder id), the text
//! encoders that make them (MiniLM / all-MiniLM-L6-v2 in burn), and the language maps built from
//! categorical maps on the fly (Eq. 1, with the folded fast path) plus vision maps (Eq. 2).

pub mod langmap;
pub mod minilm;
pub mod table;

pub use table::EmbeddingTable;
