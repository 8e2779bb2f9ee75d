/* attt2m: AttT2M text-to-motion on the GPU (WGSL kernels through wgpu), as a C library.
 *
 * Build: `cargo build --release` gives target/release/libattt2m.so (.dylib, .dll).
 * Link:  cc -std=c11 app.c -Iinclude -Ltarget/release -lattt2m
 *
 * Threads: an engine may be used from any thread; calls on one engine are serialized (one
 * generation at a time per engine; open one engine per thread to generate concurrently). Motions
 * are plain data, readable from any thread until freed. attt2m_last_error() is per thread.
 * No call lets a panic cross this boundary: an internal failure is ATTT2M_ERR_INTERNAL.
 *
 * Conventions of the motion data (docs/formats.md, "Rig and rotations"): the dataset's unit
 * (HumanML3D metres, KIT millimetres); Y up; the body faces +Z at frame 0 and +X is its left:
 * (X, Y, Z) = (left, up, forward), a right-handed frame. Quaternions are x y z w, unit length,
 * rotating column vectors, each joint's rotation relative to its parent (the root's to the
 * world): world[root] = q[root], world[j] = world[parent] * q[j]; position[root] = root
 * position, position[j] = position[parent] + world[parent] * rest_offset[j]. The rig (rest
 * offsets, parents, names) is fixed per dataset: the same for every motion.
 */
#ifndef ATTT2M_H
#define ATTT2M_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Status codes: ATTT2M_OK, or one of the negative codes (attt2m_last_error() says more). */
#define ATTT2M_OK 0
#define ATTT2M_ERR_INVALID_ARGUMENT (-1) /* a NULL pointer, bad UTF-8, a struct_size too small */
#define ATTT2M_ERR_NOT_FOUND (-2)        /* a file that does not exist */
#define ATTT2M_ERR_NOT_A_BUNDLE (-3)     /* a file that is not an attt2m bundle (e.g. a .pth) */
#define ATTT2M_ERR_CORRUPT_FILE (-4)     /* a damaged or mis-shaped weights or data file */
#define ATTT2M_ERR_BAD_TOKENIZER (-5)    /* a tokenizer file that cannot be used */
#define ATTT2M_ERR_BAD_OPTION (-6)       /* an option out of range or contradicting another */
#define ATTT2M_ERR_INVALID_INPUT (-7)    /* input the model cannot take (e.g. an empty text) */
#define ATTT2M_ERR_OUT_OF_MEMORY (-8)    /* the device could not allocate */
#define ATTT2M_ERR_DEVICE_LOST (-9)      /* the device was lost: open a new engine */
#define ATTT2M_ERR_NO_ADAPTER (-10)      /* no GPU adapter (install a driver, or Mesa lavapipe) */
#define ATTT2M_ERR_GPU (-11)             /* another device failure */
#define ATTT2M_ERR_IO (-12)              /* reading or writing a file failed */
#define ATTT2M_ERR_CANCELLED (-13)       /* the progress callback returned non-zero */
#define ATTT2M_ERR_INTERNAL (-14)        /* a bug in attt2m (please report it) */

typedef struct attt2m_engine attt2m_engine;
typedef struct attt2m_motion attt2m_motion;

/* The message of this thread's last failed call (names the file or option at fault); "" if
 * none. Valid until this thread's next call into attt2m. */
const char *attt2m_last_error(void);

/* The library version, e.g. "0.1.0". */
const char *attt2m_version(void);

typedef struct attt2m_open_options {
    uint32_t struct_size;      /* sizeof(attt2m_open_options), set by the _default function */
    const char *adapter;       /* adapter name substring, or NULL for the best adapter */
    int f16;                   /* non-zero: store weights as f16 on the device */
    const char *tokenizer;     /* a HuggingFace tokenizer.json, or NULL for the embedded one */
} attt2m_open_options;

void attt2m_open_options_default(attt2m_open_options *opts);

/* Opens a bundle (`attt2m convert ... --out BUNDLE`, or `attt2m synth`). opts may be NULL. */
int attt2m_engine_open(const char *bundle_path, const attt2m_open_options *opts, attt2m_engine **out);
void attt2m_engine_free(attt2m_engine *engine);

/* Compiles every kernel a generation uses, so the first attt2m_generate is not slower. */
int attt2m_engine_warm_up(attt2m_engine *engine);

typedef struct attt2m_generate_options {
    uint32_t struct_size;      /* sizeof(attt2m_generate_options), set by the _default function */
    uint64_t seed;             /* seed of the draws (the same seed gives the same motion) */
    uint32_t min_codes;        /* END is masked until this many codes (1) */
    uint32_t max_codes;        /* at most this many codes; 0 = the model's cap (50: 10 s) */
    float temperature;         /* softmax temperature (1) */
    uint32_t top_k;            /* keep the k most likely codes; 0 = all */
    int greedy;                /* non-zero: argmax instead of drawing */
    /* Called after every step (step from 0; total = the most steps); non-zero cancels. */
    int (*progress)(uint32_t step, uint32_t total, void *user_data);
    void *user_data;
} attt2m_generate_options;

void attt2m_generate_options_default(attt2m_generate_options *opts);

/* Generates one motion for `text` (UTF-8). opts may be NULL. On cancel ATTT2M_ERR_CANCELLED
 * with *out NULL, and the engine stays usable. */
int attt2m_generate(attt2m_engine *engine, const char *text, const attt2m_generate_options *opts, attt2m_motion **out);

/* One segment of a long motion: a prompt (UTF-8) and its duration in seconds (rounded to whole
 * codes; 0 or less: END decides, within the generate options' min_codes/max_codes). */
typedef struct attt2m_segment {
    const char *text;
    float seconds;
} attt2m_segment;

typedef struct attt2m_compose_options {
    uint32_t struct_size;          /* sizeof(attt2m_compose_options), set by the _default function */
    uint32_t keep;                 /* codes kept as context when the window slides or the text changes (24) */
    const uint32_t *prefix_codes;  /* optional: the motion starts with these codes ... */
    uint32_t prefix_code_count;
    const float *clip_features;    /* ... or with the codes of this clip: frames x channels dataset */
    uint32_t clip_frames;          /* features (263 HumanML3D, 251 KIT), de-normalised */
    uint32_t clip_channels;
} attt2m_compose_options;

void attt2m_compose_options_default(attt2m_compose_options *opts);

/* One continuous motion from `segment_count` segments, each sampled under its own prompt after
 * the codes before it, of any length (the model's 50-code window slides). opts and compose may
 * be NULL. The motion's segments: attt2m_motion_segment_count / _segment_frames. */
int attt2m_compose(attt2m_engine *engine, const attt2m_segment *segments, uint32_t segment_count,
                   const attt2m_generate_options *opts, const attt2m_compose_options *compose, attt2m_motion **out);

uint32_t attt2m_motion_frames(const attt2m_motion *motion);
uint32_t attt2m_motion_joints(const attt2m_motion *motion);
float attt2m_motion_fps(const attt2m_motion *motion);
/* frames x joints x 3 joint positions. */
const float *attt2m_motion_positions(const attt2m_motion *motion);
/* frames x joints x 4 local rotations (x y z w) on the fixed rig of the dataset. */
const float *attt2m_motion_rotations(const attt2m_motion *motion);
/* frames x 3 root positions. */
const float *attt2m_motion_root_positions(const attt2m_motion *motion);
/* frames root headings about +Y (radians; positive turns +Z toward +X; unwrapped over frames). */
const float *attt2m_motion_root_yaws(const attt2m_motion *motion);
/* joints x 3 rest offsets of the fixed rig (in the parent's frame; the root's is 0). */
const float *attt2m_motion_rest_offsets(const attt2m_motion *motion);
/* joints parent indices in topological order (the root's is -1). */
const int32_t *attt2m_motion_parents(const attt2m_motion *motion);
/* The name of joint j (e.g. "pelvis"), or NULL past the last joint. */
const char *attt2m_motion_joint_name(const attt2m_motion *motion, uint32_t j);
/* The motion codes (the VQ-VAE ids the motion was decoded from) and their count. */
uint32_t attt2m_motion_code_count(const attt2m_motion *motion);
const uint32_t *attt2m_motion_codes(const attt2m_motion *motion);
/* The motion's segments (1 for attt2m_generate) and their first frames, then its frame count:
 * segment k is frames [f[k], f[k + 1]); frames before f[0] are the prefix. */
uint32_t attt2m_motion_segment_count(const attt2m_motion *motion);
const uint32_t *attt2m_motion_segment_frames(const attt2m_motion *motion);
void attt2m_motion_free(attt2m_motion *motion);

#ifdef __cplusplus
}
#endif

#endif /* ATTT2M_H */
