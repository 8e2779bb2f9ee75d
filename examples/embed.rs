//! The README's "Embedding" example: one shared model, a context with progress, cancellation,
//! per-prompt options, and rotations on the fixed rig.
//!
//! cargo run --release --example embed -- BUNDLE.safetensors "a person jumps"

use attt2m::engine::{CancelToken, EngineOptions, GenerateOptions, Hooks, Length, Model, PromptOptions};

fn main() -> Result<(), attt2m::Error> {
    let mut args = std::env::args().skip(1);
    let bundle = args.next().unwrap_or_else(|| "attt2m-humanml3d.safetensors".into());
    let text = args.next().unwrap_or_else(|| "a person jumps".into());
    let model = Model::open(bundle.as_ref(), &EngineOptions::default())?;
    let mut ctx = model.context();
    ctx.warm_up(1)?;
    let cancel = CancelToken::new();
    let mut hooks = Hooks { cancel: Some(cancel.clone()), ..Hooks::progress(|p| {
        if p.phase != attt2m::engine::Phase::Sampling {
            return true;
        }
        eprint!("\rstep {}/{}", p.step + 1, p.max_steps);
        true
    }) };
    let opts = GenerateOptions { per_prompt: vec![PromptOptions { seed: Some(7), length: Some(Length::Seconds(4.0)), ..Default::default() }], ..Default::default() };
    let out = ctx.generate_with(&[text.as_str()], &opts, &mut hooks)?;
    eprintln!();
    let motion = &out.motions[0].motion;
    let pose = motion.rig_motion()?;
    println!("{} codes, {} frames; frame 0 root yaw {:.3} rad, pelvis rotation {:?}", out.motions[0].codes.len(), pose.num_frames(), pose.frames[0].root_yaw, pose.frames[0].rotations[0]);
    Ok(())
}
