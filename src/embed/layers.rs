//! Inference building blocks shared by the text encoders: weights read from Hugging Face
//! safetensors by name (PyTorch layouts), linear layers and layer norms as burn tensors.

use std::collections::BTreeSet;
use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};

use crate::{Error, Result};

/// A linear layer. HF stores `weight` as `[out, in]`; it is kept transposed, `[in, out]`.
pub struct Linear {
    pub w: Tensor<2>,
    pub b: Option<Tensor<1>>,
}

impl Linear {
    /// # Shapes
    /// `[L, in]` → `[L, out]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let y = x.matmul(self.w.clone());
        match &self.b {
            Some(b) => y + b.clone().unsqueeze::<2>(),
            None => y,
        }
    }
}

/// Layer normalisation over the last dimension.
pub struct LayerNorm {
    pub gamma: Tensor<1>,
    pub beta: Tensor<1>,
    pub eps: f64,
}

impl LayerNorm {
    /// # Shapes
    /// `[L, H]` → `[L, H]`, each row normalised.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let mean = x.clone().mean_dim(1);
        let centered = x - mean;
        let var = centered.clone().powf_scalar(2.0).mean_dim(1);
        centered / (var + self.eps).sqrt() * self.gamma.clone().unsqueeze::<2>() + self.beta.clone().unsqueeze::<2>()
    }
}

/// Named F32 tensors of one safetensors file, with bookkeeping of what was used.
pub struct Weights<'a> {
    st: safetensors::SafeTensors<'a>,
    path: &'a Path,
    device: &'a Device,
    /// Name prefixes tried in order (e.g. `""`, `"bert."`).
    prefixes: &'a [&'a str],
    used: std::cell::RefCell<BTreeSet<String>>,
}

impl<'a> Weights<'a> {
    pub fn new(bytes: &'a [u8], path: &'a Path, device: &'a Device, prefixes: &'a [&'a str]) -> Result<Self> {
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| Error::format(path, format!("not a safetensors file: {e}")))?;
        Ok(Weights { st, path, device, prefixes, used: Default::default() })
    }

    fn raw(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        for p in self.prefixes {
            let full = format!("{p}{name}");
            if let Ok(t) = self.st.tensor(&full) {
                if t.dtype() != safetensors::Dtype::F32 {
                    return Err(Error::format(self.path, format!("tensor {full} is {:?}; convert the weights to F32", t.dtype())));
                }
                if t.shape() != shape {
                    return Err(Error::format(self.path, format!("tensor {full} has shape {:?}, the config implies {shape:?}", t.shape())));
                }
                self.used.borrow_mut().insert(full);
                return Ok(crate::io::f32_from_le(t.data()));
            }
        }
        Err(Error::format(self.path, format!("missing tensor {}{name}; the file does not match the expected model layout", self.prefixes[0])))
    }

    pub fn mat(&self, name: &str, shape: [usize; 2]) -> Result<Tensor<2>> {
        Ok(Tensor::<2>::from_data(TensorData::new(self.raw(name, &shape)?, shape), self.device))
    }

    pub fn vec(&self, name: &str, n: usize) -> Result<Tensor<1>> {
        Ok(Tensor::<1>::from_data(TensorData::new(self.raw(name, &[n])?, [n]), self.device))
    }

    /// `prefix.weight` `[out, in]` (+ `prefix.bias` `[out]` when `bias`).
    pub fn linear(&self, prefix: &str, n_in: usize, n_out: usize, bias: bool) -> Result<Linear> {
        Ok(Linear { w: self.mat(&format!("{prefix}.weight"), [n_out, n_in])?.transpose(), b: if bias { Some(self.vec(&format!("{prefix}.bias"), n_out)?) } else { None } })
    }

    /// `prefix.weight` / `prefix.bias` `[n]`.
    pub fn norm(&self, prefix: &str, n: usize, eps: f64) -> Result<LayerNorm> {
        Ok(LayerNorm { gamma: self.vec(&format!("{prefix}.weight"), n)?, beta: self.vec(&format!("{prefix}.bias"), n)?, eps })
    }

    /// Tensors in the file that no layer read.
    pub fn unused(&self) -> Vec<String> {
        let used = self.used.borrow();
        let mut v: Vec<String> = self.st.names().into_iter().filter(|n| !used.contains(*n)).map(String::from).collect();
        v.sort();
        v
    }
}
