//! The scalar reference backend: every op is the plain loop in [`crate::reference`].

use super::{Backend, View};
use crate::ops::{Act, AttnSpec, ConvOpts, ConvSpec, LinearOpts, MaskKind, SampleSpec, Strides};
use crate::reference as r;
use crate::{Result, Tensor};
use std::cell::RefCell;
use std::rc::Rc;

/// Eager CPU execution of the reference operators.
#[derive(Default)]
pub struct CpuBackend {
    /// Why an op could not run as asked (the first refusal, as a GPU pass's `Graph::refuse`):
    /// the next read fails with it.
    refused: Option<String>,
}

/// A CPU tensor; shared and mutable so states can be updated in place.
pub type CpuTensor = Rc<RefCell<Tensor>>;

fn wrap(shape: Vec<usize>, data: Vec<f32>) -> CpuTensor {
    Rc::new(RefCell::new(Tensor { shape, data }))
}

fn with_last(shape: &[usize], last: usize) -> Vec<usize> {
    let mut s = shape.to_vec();
    *s.last_mut().unwrap() = last;
    s
}

impl CpuBackend {
    /// A new reference backend.
    pub fn new() -> Self {
        CpuBackend::default()
    }
}

impl Backend for CpuBackend {
    fn fork(&self) -> Self {
        CpuBackend::default()
    }

    type T = CpuTensor;
    type W = Tensor;

    fn describe(&self) -> String {
        "scalar CPU reference".into()
    }
    fn matrix(&mut self, _: &str, t: &Tensor) -> Result<Tensor> {
        Ok(t.clone())
    }
    fn conv_weight(&mut self, _: &str, t: &Tensor) -> Result<Tensor> {
        Ok(t.clone())
    }
    fn codebook(&mut self, _: &str, t: &Tensor) -> Result<Tensor> {
        Ok(t.clone())
    }
    fn constant(&mut self, _: &str, t: &Tensor) -> Result<CpuTensor> {
        Ok(wrap(t.shape.clone(), t.data.clone()))
    }
    fn state(&mut self, _: &str, shape: &[usize]) -> Result<CpuTensor> {
        Ok(wrap(shape.to_vec(), vec![0.0; shape.iter().product()]))
    }
    fn input(&mut self, t: &Tensor) -> CpuTensor {
        wrap(t.shape.clone(), t.data.clone())
    }
    fn input_ids(&mut self, ids: &[u32]) -> CpuTensor {
        wrap(vec![ids.len()], ids.iter().map(|&i| i as f32).collect())
    }
    fn shape(&self, t: &CpuTensor) -> Vec<usize> {
        t.borrow().shape.clone()
    }
    fn reshape(&mut self, t: &CpuTensor, shape: &[usize]) -> CpuTensor {
        let t = t.borrow();
        assert_eq!(t.numel(), shape.iter().product::<usize>(), "reshape {:?} -> {shape:?}", t.shape);
        wrap(shape.to_vec(), t.data.clone())
    }

    fn linear(&mut self, x: &CpuTensor, w: &Tensor, b: Option<&CpuTensor>, opts: LinearOpts, residual: Option<&CpuTensor>) -> CpuTensor {
        let x = x.borrow();
        let (n, k) = (w.shape[0], w.shape[1]);
        assert_eq!(*x.shape.last().unwrap(), k, "linear: input features");
        let m = x.numel() / k;
        let bias = b.map(|b| b.borrow().data.clone());
        let res = residual.map(|r| r.borrow().data.clone());
        let out = r::linear::linear(&x.data, m, k, &w.data, n, bias.as_deref(), opts, res.as_deref());
        wrap(with_last(&x.shape, n), out)
    }
    fn conv1d(&mut self, x: &CpuTensor, w: &Tensor, b: &CpuTensor, spec: ConvSpec, opts: ConvOpts, residual: Option<&CpuTensor>) -> CpuTensor {
        let x = x.borrow();
        let (batch, t_in, cin) = (x.shape[0], x.shape[1], x.shape[2]);
        let cout = w.shape[0];
        let res = residual.map(|r| r.borrow().data.clone());
        let out = r::conv1d::conv1d(&x.data, batch, t_in, cin, &w.data, cout, &b.borrow().data, spec, opts, res.as_deref());
        wrap(vec![batch, spec.t_out(t_in), cout], out)
    }
    fn layernorm(&mut self, x: &CpuTensor, gamma: &CpuTensor, beta: &CpuTensor, eps: f32) -> CpuTensor {
        let x = x.borrow();
        let c = *x.shape.last().unwrap();
        wrap(x.shape.clone(), r::layernorm::layernorm(&x.data, x.numel() / c, c, &gamma.borrow().data, &beta.borrow().data, eps))
    }
    fn activation(&mut self, x: &CpuTensor, act: Act) -> CpuTensor {
        let x = x.borrow();
        wrap(x.shape.clone(), r::activation::activation(&x.data, act))
    }
    fn softmax(&mut self, x: &CpuTensor) -> CpuTensor {
        let x = x.borrow();
        let c = *x.shape.last().unwrap();
        wrap(x.shape.clone(), r::softmax::softmax(&x.data, x.numel() / c, c))
    }
    fn gru_cell(&mut self, gi: &CpuTensor, gh: &CpuTensor, h: &CpuTensor, lens: &CpuTensor, step: usize, reverse: bool) -> CpuTensor {
        let (gi, gh, h) = (gi.borrow(), gh.borrow(), h.borrow());
        let (batch, t_len, hidden) = (gi.shape[0], gi.shape[1], gi.shape[2] / 3);
        let lens: Vec<u32> = lens.borrow().data.iter().map(|&v| v as u32).collect();
        wrap(vec![batch, hidden], r::gru::gru_cell(&gi.data, &gh.data, &h.data, &lens, batch, t_len, hidden, step, reverse))
    }
    fn attention(&mut self, q: View<CpuTensor>, k: View<CpuTensor>, v: View<CpuTensor>, spec: &AttnSpec, mask: Option<&CpuTensor>) -> CpuTensor {
        let m = mask.filter(|_| spec.mask == MaskKind::Additive).map(|m| m.borrow().data.clone());
        let out = r::attention::attention(&q.0.borrow().data, q.1, &k.0.borrow().data, k.1, &v.0.borrow().data, v.1, spec, m.as_deref());
        wrap(vec![spec.batch, spec.q_len, spec.heads * spec.head_dim], out)
    }
    fn attention_weights(&mut self, q: View<CpuTensor>, k: View<CpuTensor>, spec: &AttnSpec, mask: Option<&CpuTensor>) -> CpuTensor {
        let m = mask.filter(|_| spec.mask == MaskKind::Additive).map(|m| m.borrow().data.clone());
        let out = r::attention::attention_weights(&q.0.borrow().data, q.1, &k.0.borrow().data, k.1, spec, m.as_deref());
        wrap(vec![spec.batch, spec.heads, spec.q_len, spec.kv_len], out)
    }
    fn axpby(&mut self, a: &CpuTensor, b: &CpuTensor, alpha: f32, beta: f32) -> CpuTensor {
        let a = a.borrow();
        wrap(a.shape.clone(), r::elementwise::axpby(&a.data, &b.borrow().data, alpha, beta))
    }
    fn gather(&mut self, sources: &[&CpuTensor], map: &[u32], shape: &[usize]) -> CpuTensor {
        let data: Vec<Vec<f32>> = sources.iter().map(|s| s.borrow().data.clone()).collect();
        let refs: Vec<&[f32]> = data.iter().map(|d| d.as_slice()).collect();
        let lens: Vec<usize> = refs.iter().map(|d| d.len()).collect();
        let n: usize = shape.iter().product();
        if let Err(why) = r::gather::check_map(map, &lens, n) {
            self.refused.get_or_insert(format!("gather: {why}"));
            return wrap(shape.to_vec(), vec![0.0; n]);
        }
        wrap(shape.to_vec(), r::gather::gather(&refs, map))
    }
    fn embedding(&mut self, table: &Tensor, ids: &CpuTensor, offset: usize, rows: usize) -> CpuTensor {
        let ids: Vec<u32> = ids.borrow().data[offset..offset + rows].iter().map(|&v| v as u32).collect();
        let (n, c) = (table.shape[0], table.shape[1]);
        wrap(vec![rows, c], r::embedding::embedding(&table.data, n, c, &ids))
    }
    fn upsample(&mut self, x: &CpuTensor, factor: usize) -> CpuTensor {
        let x = x.borrow();
        let (b, t, c) = (x.shape[0], x.shape[1], x.shape[2]);
        wrap(vec![b, t * factor, c], r::upsample::upsample_nearest(&x.data, b, t, c, factor))
    }
    fn nearest_code(&mut self, x: &CpuTensor, cb: &Tensor) -> CpuTensor {
        let x = x.borrow();
        let dim = *x.shape.last().unwrap();
        let ids = r::codebook::nearest_code(&x.data, x.numel() / dim, dim, &cb.data, cb.shape[0]);
        wrap(vec![ids.len()], ids.iter().map(|&i| i as f32).collect())
    }
    fn sample(&mut self, logits: &CpuTensor, rows: usize, vocab: usize, offset: usize, stride: usize, spec: &SampleSpec) -> CpuTensor {
        let l = logits.borrow();
        let mut dense = Vec::with_capacity(rows * vocab);
        for row in 0..rows {
            dense.extend_from_slice(&l.data[offset + row * stride..offset + row * stride + vocab]);
        }
        let ids = r::sample::sample(&dense, rows, vocab, spec);
        wrap(vec![rows], ids.iter().map(|&i| i as f32).collect())
    }
    fn copy_into(&mut self, src: &CpuTensor, ss: Strides, dst: &CpuTensor, ds: Strides, batch: usize, rows: usize, cols: usize) {
        let s = src.borrow().data.clone();
        r::copy::copy_strided(&s, ss, &mut dst.borrow_mut().data, ds, batch, rows, cols);
    }
    fn select(&mut self, src: &CpuTensor, ss: Strides, batch: usize, rows: usize, cols: usize) -> CpuTensor {
        let out = wrap(vec![batch, rows, cols], vec![0.0; batch * rows * cols]);
        self.copy_into(src, ss, &out, super::strides(0, cols, rows * cols), batch, rows, cols);
        out
    }
    fn fetch(&mut self, f32s: &[&CpuTensor], ids: &[&CpuTensor]) -> Result<(Vec<Tensor>, Vec<Vec<u32>>)> {
        if let Some(why) = self.refused.take() {
            return Err(crate::Error::Invalid(why));
        }
        Ok((
            f32s.iter().map(|t| t.borrow().clone()).collect(),
            ids.iter().map(|t| t.borrow().data.iter().map(|&v| v as u32).collect()).collect(),
        ))
    }
}
