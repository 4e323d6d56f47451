//! Checkpoints: `model.safetensors` with PyTorch names and layouts (a PyTorch user can
//! `load_state_dict` it into `tests/reference/ovexp_model.py`'s module) and `config.json` beside
//! it (model config plus whatever the caller records: training config, vocabulary, encoder id).

use std::collections::HashMap;
use std::path::Path;

use burn::module::Param;
use burn::tensor::{Device, Tensor, TensorData};

use super::{Conv, ConvT, Dense, GoalPredictor, ModelConfig, Norm};
use crate::{Error, Result};

fn read<const D: usize>(t: &Tensor<D>) -> Vec<f32> {
    t.to_data().convert::<f32>().try_to_vec::<f32>().expect("converted to f32 just above")
}

/// `(name, shape, values)` of every parameter, PyTorch names.
pub fn state_dict(m: &GoalPredictor) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    let mut out = Vec::new();
    let mut put = |name: String, dims: Vec<usize>, v: Vec<f32>| out.push((name, dims, v));
    macro_rules! p {
        ($name:expr, $param:expr) => {{
            let t = $param.val();
            put($name.to_string(), t.dims().to_vec(), read(&t));
        }};
    }
    {
        let t = m.patch_embed.torch_weight();
        put("patch_embed.weight".into(), t.dims().to_vec(), read(&t));
    }
    p!("patch_embed.bias", m.patch_embed.bias);
    p!("pos_embed", m.pos_embed);
    for (n, d) in [("h", &m.film.h), ("gamma", &m.film.gamma), ("beta", &m.film.beta)] {
        p!(format!("film.{n}.weight"), d.weight);
        p!(format!("film.{n}.bias"), d.bias);
    }
    for (i, l) in m.encoder.layers.iter().enumerate() {
        let pre = format!("encoder.layers.{i}");
        p!(format!("{pre}.self_attn.in_proj_weight"), l.self_attn.in_proj_weight);
        p!(format!("{pre}.self_attn.in_proj_bias"), l.self_attn.in_proj_bias);
        p!(format!("{pre}.self_attn.out_proj.weight"), l.self_attn.out_proj.weight);
        p!(format!("{pre}.self_attn.out_proj.bias"), l.self_attn.out_proj.bias);
        for (n, d) in [("linear1", &l.linear1), ("linear2", &l.linear2)] {
            p!(format!("{pre}.{n}.weight"), d.weight);
            p!(format!("{pre}.{n}.bias"), d.bias);
        }
        for (n, d) in [("norm1", &l.norm1), ("norm2", &l.norm2)] {
            p!(format!("{pre}.{n}.weight"), d.weight);
            p!(format!("{pre}.{n}.bias"), d.bias);
        }
    }
    if let Some(a) = &m.affinity {
        p!("affinity.u.weight", a.u);
        p!("affinity.v.weight", a.v.weight);
        p!("affinity.v.bias", a.v.bias);
        p!("affinity.alpha", a.alpha);
        p!("affinity.c", a.c);
        p!("affinity.embed.weight", a.embed.weight);
        p!("affinity.embed.bias", a.embed.bias);
    }
    p!("decoder.conv.weight", m.decoder.conv.weight);
    p!("decoder.conv.bias", m.decoder.conv.bias);
    for (n, d) in [("up1", &m.decoder.up1), ("up2", &m.decoder.up2)] {
        p!(format!("decoder.{n}.weight"), d.weight);
        p!(format!("decoder.{n}.bias"), d.bias);
    }
    if let Some(r) = &m.decoder.rooms {
        p!("decoder.rooms.weight", r.weight);
        p!("decoder.rooms.bias", r.bias);
    }
    out
}

/// Safetensors bytes of a model's state dict.
pub fn to_safetensors(m: &GoalPredictor) -> Vec<u8> {
    let sd = state_dict(m);
    let tensors: Vec<(&str, Vec<usize>, &[f32])> = sd.iter().map(|(n, s, v)| (n.as_str(), s.clone(), v.as_slice())).collect();
    let meta: HashMap<String, String> = [("format".to_string(), "pt".to_string())].into_iter().collect();
    crate::io::f32_safetensors(&tensors, Some(meta))
}

/// Writes `dir/<stem>.safetensors` and, if given, `dir/config.json` (atomically).
pub fn save(m: &GoalPredictor, path: &Path) -> Result<()> {
    crate::io::write_atomic(path, &to_safetensors(m))
}

/// Builds a model of `cfg` on `device` and loads `path` into it. Every tensor must be present
/// with the shape `cfg` implies; errors name the file and the tensor.
pub fn load(path: &Path, cfg: &ModelConfig, device: &Device) -> Result<GoalPredictor> {
    cfg.validate()?;
    let bytes = crate::io::read(path)?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| Error::format(path, format!("not a safetensors checkpoint: {e}; is the file truncated?")))?;
    let mut m = cfg.init(device);
    let get = |name: &str, dims: &[usize]| -> Result<TensorData> {
        let t = st.tensor(name).map_err(|_| Error::format(path, format!("missing tensor {name}; the checkpoint does not match the model config")))?;
        if t.dtype() != safetensors::Dtype::F32 || t.shape() != dims {
            return Err(Error::format(path, format!("tensor {name} is {:?} {:?}, the config needs F32 {dims:?}", t.dtype(), t.shape())));
        }
        let v = crate::io::f32_from_le(t.data());
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::format(path, format!("tensor {name} holds NaN or infinite values")));
        }
        Ok(TensorData::new(v, dims.to_vec()))
    };
    fn set<const D: usize>(p: &mut Param<Tensor<D>>, data: TensorData, device: &Device) {
        *p = Param::from_tensor(Tensor::<D>::from_data(data, device));
    }
    macro_rules! l {
        ($param:expr, $name:expr) => {{
            let dims = $param.val().dims().to_vec();
            let data = get(&$name, &dims)?;
            set(&mut $param, data, device);
        }};
    }
    /// `pre.weight` and `pre.bias`, shapes as the model has them.
    fn weight_bias<const D: usize>(
        w: &mut Param<Tensor<D>>,
        b: &mut Param<Tensor<1>>,
        pre: &str,
        get: &dyn Fn(&str, &[usize]) -> Result<TensorData>,
        device: &Device,
    ) -> Result<()> {
        let (wd, bd) = (w.val().dims().to_vec(), b.val().dims().to_vec());
        set(w, get(&format!("{pre}.weight"), &wd)?, device);
        set(b, get(&format!("{pre}.bias"), &bd)?, device);
        Ok(())
    }
    let dense = |d: &mut Dense, pre: &str| weight_bias(&mut d.weight, &mut d.bias, pre, &get, device);
    let norm = |d: &mut Norm, pre: &str| weight_bias(&mut d.weight, &mut d.bias, pre, &get, device);
    let conv = |d: &mut Conv, pre: &str| weight_bias(&mut d.weight, &mut d.bias, pre, &get, device);
    let convt = |d: &mut ConvT, pre: &str| weight_bias(&mut d.weight, &mut d.bias, pre, &get, device);
    {
        let [cin, pp, d] = m.patch_embed.weight.val().dims();
        let p = (pp as f64).sqrt().round() as usize;
        let w = Tensor::<4>::from_data(get("patch_embed.weight", &[d, cin, p, p])?, device);
        m.patch_embed.weight = Param::from_tensor(super::PatchEmbed::from_torch_layout(w));
        set(&mut m.patch_embed.bias, get("patch_embed.bias", &[d])?, device);
    }
    l!(m.pos_embed, "pos_embed".to_string());
    dense(&mut m.film.h, "film.h")?;
    dense(&mut m.film.gamma, "film.gamma")?;
    dense(&mut m.film.beta, "film.beta")?;
    for (i, layer) in m.encoder.layers.iter_mut().enumerate() {
        let pre = format!("encoder.layers.{i}");
        l!(layer.self_attn.in_proj_weight, format!("{pre}.self_attn.in_proj_weight"));
        l!(layer.self_attn.in_proj_bias, format!("{pre}.self_attn.in_proj_bias"));
        dense(&mut layer.self_attn.out_proj, &format!("{pre}.self_attn.out_proj"))?;
        dense(&mut layer.linear1, &format!("{pre}.linear1"))?;
        dense(&mut layer.linear2, &format!("{pre}.linear2"))?;
        norm(&mut layer.norm1, &format!("{pre}.norm1"))?;
        norm(&mut layer.norm2, &format!("{pre}.norm2"))?;
    }
    if let Some(a) = m.affinity.as_mut() {
        l!(a.u, "affinity.u.weight".to_string());
        dense(&mut a.v, "affinity.v")?;
        l!(a.alpha, "affinity.alpha".to_string());
        l!(a.c, "affinity.c".to_string());
        conv(&mut a.embed, "affinity.embed")?;
    }
    conv(&mut m.decoder.conv, "decoder.conv")?;
    convt(&mut m.decoder.up1, "decoder.up1")?;
    convt(&mut m.decoder.up2, "decoder.up2")?;
    if let Some(r) = m.decoder.rooms.as_mut() {
        conv(r, "decoder.rooms")?;
    }
    Ok(m)
}
