//! Index gather from up to three sources (`shaders/gather.wgsl`); maps are built on the host
//! with [`crate::reference::gather::gather_index`].

use crate::gpu::graph::Access;
use crate::gpu::{groups_for, GTensor, Graph, Kernel};

/// `out[i] = sources[map[i] >> 30][map[i] & 0x3fffffff]`, shaped `shape`.
pub fn gather(g: &mut Graph, sources: &[&GTensor], map: &GTensor, shape: &[usize]) -> GTensor {
    assert!(!sources.is_empty() && sources.len() <= 3);
    let n: usize = shape.iter().product();
    assert_eq!(map.numel(), n, "gather: map length");
    let out = g.temp("gather", shape);
    let s = |i: usize| &sources[i.min(sources.len() - 1)].buf;
    let k = Kernel { shader: "gather", entry: "main", defines: &[] };
    g.dispatch(
        format!("gather {n}"),
        k,
        &[n as u32],
        &[(s(0), Access::Read), (s(1), Access::Read), (s(2), Access::Read), (&map.buf, Access::Read), (&out.buf, Access::Write)],
        groups_for(n),
    );
    out
}
