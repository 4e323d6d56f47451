//! Goal-predictor checkpoints (safetensors) for a small model configuration.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let cfg = ovexp::model::ModelConfig { embed_dim: 8, patch_dim: 16, hidden: 8, heads: 2, feed_forward: 16, crop: 32, decoder_channels: [8, 4], ..Default::default() };
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.safetensors");
    std::fs::write(&p, data).unwrap();
    let _ = ovexp::model::checkpoint::load(&p, &cfg, &burn::tensor::Device::flex());
});
