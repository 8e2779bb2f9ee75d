//! The command line: one small module per command; `main.rs` only parses and dispatches.

pub mod joints;
pub mod selftest;

use clap::{Parser, Subcommand};

/// attt2m: AttT2M text-to-motion on WGSL compute kernels.
#[derive(Parser, Debug)]
#[command(name = "attt2m", version, about, long_about = None)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// Every command.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run every operator on this adapter against the scalar reference at the model's sizes.
    Selftest(selftest::SelftestArgs),
    /// Kernel throughput (and, with weights, end-to-end phases) on this adapter.
    Bench(selftest::BenchArgs),
    /// Joint positions (and BVH / JSON / GIF / npy exports) from 263/251-d features.
    Joints(joints::JointsArgs),
    /// List the adapters wgpu can see.
    Adapters,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Selftest(a) => selftest::run_selftest(&a),
        Command::Bench(a) => selftest::run_bench(&a),
        Command::Joints(a) => joints::run(&a),
        Command::Adapters => {
            let list = crate::gpu::context::list_adapters();
            if list.is_empty() {
                anyhow::bail!(crate::Error::NoAdapter(String::new()));
            }
            for a in list {
                println!("{} ({:?}, {:?}, driver {} {})", a.name, a.backend, a.device_type, a.driver, a.driver_info);
            }
            Ok(())
        }
    }
}
