//! The subgroup width a device executes (`shaders/subgroup_probe.wgsl`), measured when it opens:
//! the subgroup kernels are built for one width, and a driver's reported fixed size is not proof
//! of it (lavapipe at `LP_NATIVE_VECTOR_WIDTH=1024`/`2048` reports 32/64 lanes and executes 16,
//! so kernels built for 32 or 64 lanes read lanes that do not exist).

use super::shaders::{expand, Kernel};
use super::WG;
use crate::error::{Error, Result};

/// What one workgroup of the probe saw: the width every subgroup ran at, if they agree and each
/// lane sits where its width says (local index = first + lane); else None.
pub(super) fn executed_width(device: &wgpu::Device, queue: &wgpu::Queue) -> Result<Option<u32>> {
    let kernel = Kernel { shader: "subgroup_probe", entry: "main", defines: &[] };
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor { label: Some("subgroup_probe"), source: wgpu::ShaderSource::Wgsl(expand(&kernel).into()) });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("subgroup_probe"),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let bytes = (WG as u64) * 16;
    let out = device.create_buffer(&wgpu::BufferDescriptor { label: Some("subgroup_probe"), size: bytes, usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC, mapped_at_creation: false });
    let staging = device.create_buffer(&wgpu::BufferDescriptor { label: Some("subgroup_probe readback"), size: bytes, usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST, mapped_at_creation: false });
    let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: None,
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[wgpu::BindGroupEntry { binding: 0, resource: out.as_entire_binding() }],
    });
    let mut enc = device.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind, &[]);
        pass.dispatch_workgroups(1, 1, 1);
    }
    enc.copy_buffer_to_buffer(&out, 0, &staging, 0, bytes);
    queue.submit([enc.finish()]);
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(Error::Gpu(format!("the subgroup probe failed: {e}")));
    }
    let (tx, rx) = std::sync::mpsc::channel();
    staging.slice(..).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    device.poll(wgpu::PollType::wait_indefinitely()).map_err(|e| Error::Gpu(format!("the subgroup probe: {e}")))?;
    rx.recv().map_err(|_| Error::Gpu("the subgroup probe was not read back".into()))?.map_err(|e| Error::Gpu(format!("the subgroup probe: {e}")))?;
    let words: Vec<u32> = bytemuck::cast_slice(&staging.slice(..).get_mapped_range().unwrap()).to_vec();
    Ok(width_of(&words))
}

/// The width the probe's words show (members, lane, size builtin, first local index per
/// invocation), or None where subgroups differ in width or lanes are not numbered from their
/// subgroup's first invocation.
fn width_of(words: &[u32]) -> Option<u32> {
    let n = *words.first()?;
    let ok = words.chunks_exact(4).enumerate().all(|(li, w)| {
        let (members, lane, first) = (w[0], w[1], w[3] as usize);
        members == n && lane < n && first + lane as usize == li && first % n as usize == 0
    });
    ok.then_some(n)
}

#[cfg(test)]
mod tests {
    use super::width_of;

    fn words(width: u32, size_builtin: u32) -> Vec<u32> {
        (0..64u32).flat_map(|li| [width, li % width, size_builtin, li - li % width]).collect()
    }

    #[test]
    fn the_executed_width_is_what_the_lanes_show() {
        assert_eq!(width_of(&words(8, 8)), Some(8));
        // What lavapipe at 1024 bits shows: subgroup_size 32, 16 lanes summed.
        assert_eq!(width_of(&words(16, 32)), Some(16));
        let mut mixed = words(16, 16);
        mixed[4 * 40] = 8;
        assert_eq!(width_of(&mixed), None, "subgroups of different widths");
        let mut shifted = words(16, 16);
        shifted[4 * 17 + 1] = 0;
        assert_eq!(width_of(&shifted), None, "a lane not at first + lane");
    }
}
