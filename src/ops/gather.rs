//! Index gather from up to three sources (`shaders/gather.wgsl`); maps are built on the host
//! with [`crate::reference::gather::gather_index`].

use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};

/// `out[i] = sources[map[i] >> 30][map[i] & 0x3fffffff]`, shaped `shape`.
pub fn gather(g: &mut Graph, sources: &[&GTensor], map: &GTensor, shape: &[usize]) -> GTensor {
    let n: usize = shape.iter().product();
    let out = g.temp("gather", shape);
    if sources.is_empty() || sources.len() > 3 || map.numel() != n {
        g.refuse("gather", format!("{} sources (1 to 3) and a map of {} for {n} elements", sources.len(), map.numel()));
        return out;
    }
    let s = |i: usize| &sources[i.min(sources.len() - 1)].buf;
    let k = Kernel { shader: "gather", entry: "main", defines: &[] };
    // The sources are read where the map says, which only the device knows: this kernel keeps
    // wgpu's bounds checks (ops::UNCHECKED_SHADERS).
    let binds = [
        Bind::read_unknown("a", s(0)),
        Bind::read_unknown("b", s(1)),
        Bind::read_unknown("c", s(2)),
        Bind::read("map", &map.buf, n as u64),
        Bind::write("out", &out.buf, n as u64),
    ];
    g.dispatch("gather", format!("gather {n}"), k, &[n as u32], &binds, groups_for(n));
    out
}
