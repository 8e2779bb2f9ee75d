//! The whole flow in a few lines: load a bundle once, generate from text, export.
//!
//! ```sh
//! cargo run --release --example text_to_motion -- BUNDLE.safetensors "a person walks in a circle" walk.bvh
//! ```

use attt2m::engine::{Engine, EngineOptions, GenerateOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(bundle), Some(text), Some(out)) = (args.next(), args.next(), args.next()) else {
        return Err("usage: text_to_motion BUNDLE TEXT OUT.{bvh,npy,json,gif}".into());
    };
    let mut engine = Engine::open(bundle.as_ref(), &EngineOptions::default())?;
    let result = engine.generate(&[text.as_str()], &GenerateOptions::default())?;
    let m = &result.motions[0];
    attt2m::io::motion::export(&m.motion, out.as_ref(), &m.text)?;
    println!("{} codes -> {} frames at {} fps -> {out}", m.codes.len(), m.motion.num_frames(), m.motion.fps);
    Ok(())
}
