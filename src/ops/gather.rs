//! Index gather from up to three sources (`shaders/gather.wgsl`); maps are built on the host
//! with [`crate::reference::gather::gather_index`], checked there against the sources' sizes
//! (an entry past its source is refused, as on the CPU backend), and bound at the ranges they
//! name.

use super::uniforms::{GatherParams, Uniform};
use crate::gpu::{groups_for, Bind, GTensor, Graph, Kernel};
use crate::reference::gather::{check_map, map_reach};

/// `out[i] = sources[map[i] >> 30][map[i] & 0x3fffffff]`, shaped `shape`.
pub fn gather(g: &mut Graph, sources: &[&GTensor], map: &[u32], shape: &[usize]) -> GTensor {
    let n: usize = shape.iter().product();
    let out = g.temp("gather", shape);
    let lens: Vec<usize> = sources.iter().map(|s| s.numel()).collect();
    if let Err(why) = check_map(map, &lens, n) {
        g.refuse("gather", why);
        return out;
    }
    let m = g.input_u32("gather map", &[map.len()], map);
    let reach = map_reach(map, sources.len());
    let s = |i: usize| &sources[i.min(sources.len() - 1)].buf;
    // A binding the map never names (fewer than three sources) repeats the last source: only
    // what the map names of each is touched.
    let r = |i: usize| if i < sources.len() { reach[i] } else { 0 };
    let k = Kernel { shader: "gather", entry: "main", defines: &[] };
    let binds = [
        Bind::read("a", s(0), r(0)),
        Bind::read("b", s(1), r(1)),
        Bind::read("c", s(2), r(2)),
        Bind::read("map", &m.buf, n as u64),
        Bind::write("out", &out.buf, n as u64),
    ];
    g.dispatch("gather", format!("gather {n}"), k, GatherParams { n: n as u32 }.words(), &binds, groups_for(n));
    out
}
