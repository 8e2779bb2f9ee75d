//! `attt2m_motion`: a generated motion's arrays (positions, and the pose on the dataset's fixed
//! rig), owned by the handle, and their getters.

use crate::Failure;
use std::ffi::{c_char, CString};

pub struct attt2m_motion {
    pub(crate) frames: u32,
    joints: u32,
    fps: f32,
    positions: Vec<f32>,
    rotations: Vec<f32>,
    root_positions: Vec<f32>,
    root_yaws: Vec<f32>,
    rest_offsets: Vec<f32>,
    parents: Vec<i32>,
    names: Vec<CString>,
    codes: Vec<u32>,
    /// Each segment's first frame, then the last frame + 1.
    pub(crate) segment_frames: Vec<u32>,
}

/// The arrays of a motion handle: positions, and the pose on the dataset's fixed rig.
pub(crate) fn motion_handle(m: &attt2m_rs::io::motion::Motion, codes: Vec<u32>) -> Result<attt2m_motion, Failure> {
    let pose = m.rig_motion()?;
    let rig = attt2m_rs::io::motion::Rig::for_dataset(pose.dataset);
    Ok(attt2m_motion {
        frames: m.num_frames() as u32,
        joints: m.num_joints() as u32,
        fps: m.fps,
        positions: m.joints.data.clone(),
        rotations: pose.frames.iter().flat_map(|f| f.rotations.iter().flatten().copied()).collect(),
        root_positions: pose.frames.iter().flat_map(|f| f.root_position).collect(),
        root_yaws: pose.frames.iter().map(|f| f.root_yaw).collect(),
        rest_offsets: rig.offsets.iter().flatten().copied().collect(),
        parents: rig.parents.to_vec(),
        names: rig.joint_names.iter().map(|n| CString::new(*n).unwrap_or_default()).collect(),
        codes,
        segment_frames: Vec::new(),
    })
}

impl attt2m_motion {
    /// The frames after a prefix of `prefix_codes` codes (the tail of the whole motion, rig pose
    /// included: the same numbers), its codes and segment frames likewise.
    pub(crate) fn after_prefix(mut self, prefix_codes: usize) -> attt2m_motion {
        let from = self.segment_frames.first().copied().unwrap_or(self.frames).min(self.frames) as usize;
        let j = self.joints as usize;
        self.positions.drain(..from * j * 3);
        self.rotations.drain(..from * j * 4);
        self.root_positions.drain(..from * 3);
        self.root_yaws.drain(..from);
        self.codes.drain(..prefix_codes.min(self.codes.len()));
        self.segment_frames.iter_mut().for_each(|f| *f -= from as u32);
        self.frames -= from as u32;
        self
    }
}

macro_rules! getter {
    ($name:ident, $ty:ty, $default:expr, |$m:ident| $body:expr) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(motion: *const attt2m_motion) -> $ty {
            match motion.as_ref() {
                Some($m) => $body,
                None => $default,
            }
        }
    };
}

getter!(attt2m_motion_frames, u32, 0, |m| m.frames);
getter!(attt2m_motion_joints, u32, 0, |m| m.joints);
getter!(attt2m_motion_fps, f32, 0.0, |m| m.fps);
getter!(attt2m_motion_positions, *const f32, std::ptr::null(), |m| m.positions.as_ptr());
getter!(attt2m_motion_rotations, *const f32, std::ptr::null(), |m| m.rotations.as_ptr());
getter!(attt2m_motion_root_positions, *const f32, std::ptr::null(), |m| m.root_positions.as_ptr());
getter!(attt2m_motion_root_yaws, *const f32, std::ptr::null(), |m| m.root_yaws.as_ptr());
getter!(attt2m_motion_rest_offsets, *const f32, std::ptr::null(), |m| m.rest_offsets.as_ptr());
getter!(attt2m_motion_parents, *const i32, std::ptr::null(), |m| m.parents.as_ptr());
getter!(attt2m_motion_code_count, u32, 0, |m| m.codes.len() as u32);
getter!(attt2m_motion_codes, *const u32, std::ptr::null(), |m| m.codes.as_ptr());
getter!(attt2m_motion_segment_count, u32, 0, |m| m.segment_frames.len().saturating_sub(1) as u32);
getter!(attt2m_motion_segment_frames, *const u32, std::ptr::null(), |m| m.segment_frames.as_ptr());

#[no_mangle]
pub unsafe extern "C" fn attt2m_motion_joint_name(motion: *const attt2m_motion, j: u32) -> *const c_char {
    match motion.as_ref().and_then(|m| m.names.get(j as usize)) {
        Some(n) => n.as_ptr(),
        None => std::ptr::null(),
    }
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_motion_free(motion: *mut attt2m_motion) {
    if !motion.is_null() {
        drop(Box::from_raw(motion));
    }
}
