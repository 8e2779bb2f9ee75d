/* attt2m: AttT2M text-to-motion on the GPU (WGSL kernels through wgpu), as a C library.
 *
 * Build: `cargo build --release` gives target/release/libattt2m.so (SONAME libattt2m.so.0) and
 *        target/release/libattt2m.a; `capi/install.sh PREFIX` installs them with this header,
 *        attt2m.pc (pkg-config) and attt2mConfig.cmake (CMake's find_package(attt2m)).
 * Link:  cc -std=c11 app.c $(pkg-config --cflags --libs attt2m)
 *        (static: $(pkg-config --static --cflags --libs attt2m), or the .a with -lm -ldl -lpthread)
 *
 * Objects: a model (attt2m_model: the weights on one device, immutable, shared) and contexts
 * (attt2m_context: one generation at a time each, with its own scratch and caches). Contexts of
 * one model generate concurrently from different threads, the weights uploaded once. A call on
 * a context already in a call (re-entered from its own progress callback, or from a second
 * thread) returns ATTT2M_ERR_BUSY at once: give each thread its own context. attt2m_engine is the
 * one-model-one-context shorthand. Motions are plain data, readable from any thread until freed.
 * No call lets a panic cross this boundary: an internal failure is ATTT2M_ERR_INTERNAL. The
 * library prints nothing and reads no environment variable unless asked
 * (attt2m_open_options.use_environment); its messages go to attt2m_set_log_callback's callback.
 *
 * Versions: the ABI (ATTT2M_ABI_VERSION, the SONAME's number) changes only incompatibly; within
 * it, structs grow by fields appended at their end. Every struct the caller fills starts with
 * struct_size = sizeof as the caller's header declares it (the _default macros set it, passing
 * sizeof to the _init functions): the library reads that many bytes and gives the fields past
 * them their defaults, so a program built against an older header keeps working, and it never
 * writes past a caller's struct_size. A struct_size below the first version's is
 * ATTT2M_ERR_INVALID_ARGUMENT.
 *
 * Errors: every call returning int returns ATTT2M_OK or a negative status. attt2m_last_error()
 * holds this thread's message of the last failed call: every call into attt2m clears it on entry
 * except attt2m_last_error, attt2m_version, attt2m_abi_version and the attt2m_motion_* getters, so
 * read it right after the failing call; it stays valid until this thread's next clearing call.
 *
 * Conventions of the motion data (docs/formats.md, "Rig and rotations"): the dataset's unit
 * (HumanML3D metres, KIT millimetres: attt2m_model_info.units_per_meter); Y up; the body faces +Z
 * at frame 0 and +X is its left: (X, Y, Z) = (left, up, forward), a right-handed frame.
 * Quaternions are x y z w, unit length, rotating column vectors, each joint's rotation relative
 * to its parent (the root's to the world): world[root] = q[root], world[j] = world[parent] *
 * q[j]; position[root] = root position, position[j] = position[parent] + world[parent] *
 * rest_offset[j]. The rig (rest offsets, parents, names) is fixed per dataset: the same for
 * every motion.
 */
#ifndef ATTT2M_H
#define ATTT2M_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ATTT2M_VERSION_MAJOR 0
#define ATTT2M_VERSION_MINOR 2
#define ATTT2M_VERSION_PATCH 0
/* The ABI this header declares: libattt2m.so.<ATTT2M_ABI_VERSION>. */
#define ATTT2M_ABI_VERSION 0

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
#define ATTT2M_ERR_DEVICE_LOST (-9)      /* the device was lost: open a new model */
#define ATTT2M_ERR_NO_ADAPTER (-10)      /* no GPU adapter (install a driver, or Mesa lavapipe) */
#define ATTT2M_ERR_GPU (-11)             /* another device failure */
#define ATTT2M_ERR_IO (-12)              /* reading or writing a file failed */
#define ATTT2M_ERR_CANCELLED (-13)       /* a progress callback returned non-zero */
#define ATTT2M_ERR_INTERNAL (-14)        /* a bug in attt2m (please report it) */
#define ATTT2M_ERR_BUSY (-15)            /* the context (or engine) is in a call already */

typedef struct attt2m_model attt2m_model;
typedef struct attt2m_context attt2m_context;
typedef struct attt2m_engine attt2m_engine;
typedef struct attt2m_motion attt2m_motion;

/* This thread's message of the last failed call (names the file or option at fault); "" if
 * the last clearing call succeeded. See "Errors" above. */
const char *attt2m_last_error(void);

/* The library version, e.g. "0.2.0", and the ABI it implements (compare with
 * ATTT2M_ABI_VERSION). */
const char *attt2m_version(void);
uint32_t attt2m_abi_version(void);

/* Log levels of attt2m_set_log_callback. */
#define ATTT2M_LOG_ERROR 1
#define ATTT2M_LOG_WARN 2
#define ATTT2M_LOG_INFO 3
#define ATTT2M_LOG_DEBUG 4

/* Where the library's messages go (warnings such as a device without the fast kernels'
 * features, timings asked for): callback(level, message, user_data), from any thread; NULL
 * silences them (the default). Process-wide. */
void attt2m_set_log_callback(void (*callback)(int level, const char *message, void *user_data), void *user_data);

/* The phases a call reports (attt2m_progress.phase): a generation's in order, and the load. */
#define ATTT2M_PHASE_TOKENIZE 0
#define ATTT2M_PHASE_TEXT 1     /* the CLIP text tower: step counts its blocks */
#define ATTT2M_PHASE_SAMPLING 2 /* drawing codes: step counts codes */
#define ATTT2M_PHASE_DECODE 3   /* the VQ-VAE decoder: step counts its stages (or windows) */
#define ATTT2M_PHASE_LOAD 4     /* attt2m_model_open: step counts MB of weights read */

typedef struct attt2m_progress {
    uint32_t struct_size;      /* sizeof(attt2m_progress) of the library */
    int phase;                 /* ATTT2M_PHASE_* */
    uint32_t step;             /* the step of the phase just done, from 0 */
    uint32_t steps;            /* steps of the phase (sampling: the most a batch may take) */
    uint32_t segment;          /* compose, while sampling: the segment being sampled ... */
    uint32_t segment_count;    /* ... of this many (0 outside a composition) */
    uint32_t first_row;        /* the batch rows running: first_row .. first_row + rows - 1 */
    uint32_t rows;
} attt2m_progress;

typedef struct attt2m_open_options {
    uint32_t struct_size;      /* sizeof(attt2m_open_options), set by the _default macro */
    const char *adapter;       /* adapter name substring, or NULL for the best adapter */
    int f16;                   /* non-zero: store weights as f16 (as dtype = "f16") */
    const char *tokenizer;     /* a HuggingFace tokenizer.json, or NULL for the embedded one */
    /* since 0.2 */
    const char *dtype;         /* "f16", "f32", or NULL: as the bundle stores them */
    int use_environment;       /* non-zero: apply the ATTT2M_* variables as the command line does */
    /* Called as the weights load (phase ATTT2M_PHASE_LOAD, step = MB read of steps); non-zero
     * cancels the open (ATTT2M_ERR_CANCELLED, nothing kept). */
    int (*on_progress)(const attt2m_progress *progress, void *user_data);
    void *user_data;
} attt2m_open_options;

/* Fills *opts with the defaults: attt2m_open_options_default(&opts). */
void attt2m_open_options_init(attt2m_open_options *opts, size_t size);
void attt2m_open_options_default(attt2m_open_options *opts); /* 0.1's: the first version's fields only */
#define attt2m_open_options_default(opts) attt2m_open_options_init((opts), sizeof *(opts))

/* Opens a bundle (`attt2m convert ... --out BUNDLE`, or `attt2m synth`). opts may be NULL. */
int attt2m_model_open(const char *bundle_path, const attt2m_open_options *opts, attt2m_model **out);
/* Frees the caller's reference; the weights go when the model's last context is freed too. */
void attt2m_model_free(attt2m_model *model);

/* What a model makes. The strings are owned by the model. */
typedef struct attt2m_model_info {
    uint32_t struct_size;      /* set by the caller: sizeof(attt2m_model_info) */
    const char *dataset;       /* "t2m" (HumanML3D) or "kit" (KIT-ML) */
    float fps;                 /* frames per second of its motions (20, 12.5) */
    uint32_t joints;           /* joints of its skeleton (22, 21) */
    uint32_t frames_per_code;  /* motion frames per code (4) */
    uint32_t max_codes;        /* most codes of one generated motion (50) */
    float units_per_meter;     /* position units per metre: 1 (metres) or 1000 (millimetres) */
    const char *dtype;         /* how the weights are stored on the device: "f16" or "f32" */
} attt2m_model_info;

int attt2m_model_get_info(const attt2m_model *model, attt2m_model_info *info);

/* A new context on `model` (cheap: the weights are shared). */
int attt2m_context_new(attt2m_model *model, attt2m_context **out);
void attt2m_context_free(attt2m_context *ctx);


typedef struct attt2m_generate_options {
    uint32_t struct_size;      /* sizeof(attt2m_generate_options), set by the _default macro */
    uint64_t seed;             /* seed of the draws (the same seed gives the same motion) */
    uint32_t min_codes;        /* END is masked until this many codes (1) */
    uint32_t max_codes;        /* at most this many codes; 0 = the model's cap (50: 10 s) */
    float temperature;         /* softmax temperature (1) */
    uint32_t top_k;            /* keep the k most likely codes; 0 = all */
    int greedy;                /* non-zero: argmax instead of drawing */
    /* Called after every sampling step (step from 0; total = the most steps); non-zero cancels. */
    int (*progress)(uint32_t step, uint32_t total, void *user_data);
    void *user_data;           /* passed to both callbacks */
    /* since 0.2: called after every step of every phase; non-zero cancels (within a CLIP block
     * or a decoder stage). */
    int (*on_progress)(const attt2m_progress *progress, void *user_data);
} attt2m_generate_options;

/* Fills *opts with the defaults: attt2m_generate_options_default(&opts). */
void attt2m_generate_options_init(attt2m_generate_options *opts, size_t size);
void attt2m_generate_options_default(attt2m_generate_options *opts); /* 0.1's: the first version's fields only */
#define attt2m_generate_options_default(opts) attt2m_generate_options_init((opts), sizeof *(opts))

/* Generates one motion for `text` (UTF-8, not empty or only whitespace). opts may be NULL. On
 * cancel ATTT2M_ERR_CANCELLED with *out NULL, and the context stays usable. */
int attt2m_context_generate(attt2m_context *ctx, const char *text, const attt2m_generate_options *opts, attt2m_motion **out);

/* Generates one motion for each of `n` texts in one device batch (as fast as a few single
 * calls, not n of them). opts: NULL, or n options, one per text (each row draws as it would
 * alone: the same motion as attt2m_context_generate with that text and options). Every row's
 * callbacks are called; any returning non-zero cancels the batch. On success out[0..n) hold the
 * motions; on failure they are all NULL. */
int attt2m_context_generate_batch(attt2m_context *ctx, const char *const *texts, const attt2m_generate_options *opts, size_t n, attt2m_motion **out);

/* Compiles every kernel generations of these batch sizes use, so the first real call is not
 * slower. rows may be NULL with n = 0 (one row). */
int attt2m_context_warm_up(attt2m_context *ctx, const uint32_t *rows, size_t n);

/* One segment of a long motion: a prompt (UTF-8) and its duration in seconds (rounded to whole
 * codes; 0 or less: END decides, within the generate options' min_codes/max_codes). In an
 * array, every element's struct_size is the same. */
typedef struct attt2m_segment {
    uint32_t struct_size;      /* sizeof(attt2m_segment) */
    const char *text;
    float seconds;
} attt2m_segment;

#define ATTT2M_SEGMENT_INIT(text, seconds) { (uint32_t)sizeof(attt2m_segment), (text), (seconds) }

typedef struct attt2m_compose_options {
    uint32_t struct_size;          /* sizeof(attt2m_compose_options), set by the _default macro */
    uint32_t keep;                 /* codes kept as context when the window slides or the text changes (24) */
    const uint32_t *prefix_codes;  /* optional: the motion starts with these codes ... */
    uint32_t prefix_code_count;
    const float *clip_features;    /* ... or with the codes of this clip: frames x channels dataset */
    uint32_t clip_frames;          /* features (263 HumanML3D, 251 KIT), de-normalised */
    uint32_t clip_channels;
    /* since 0.2 */
    int new_frames_only;           /* non-zero: the motion holds only the frames after the prefix
                                    * (equal to the tail of the whole motion; its codes likewise) */
} attt2m_compose_options;

/* Fills *opts with the defaults: attt2m_compose_options_default(&opts). */
void attt2m_compose_options_init(attt2m_compose_options *opts, size_t size);
void attt2m_compose_options_default(attt2m_compose_options *opts); /* 0.1's: the first version's fields only */
#define attt2m_compose_options_default(opts) attt2m_compose_options_init((opts), sizeof *(opts))

/* One continuous motion from `segment_count` segments, each sampled under its own prompt after
 * the codes before it, of any length (the model's 50-code window slides). opts and compose may
 * be NULL. The motion's segments: attt2m_motion_segment_count / _segment_frames. */
int attt2m_context_compose(attt2m_context *ctx, const attt2m_segment *segments, uint32_t segment_count,
                           const attt2m_generate_options *opts, const attt2m_compose_options *compose, attt2m_motion **out);

/* The shorthand: a model and one context on it. */
int attt2m_engine_open(const char *bundle_path, const attt2m_open_options *opts, attt2m_engine **out);
void attt2m_engine_free(attt2m_engine *engine);
/* The engine's model (owned by the engine: do not free it), for info or more contexts. */
attt2m_model *attt2m_engine_model(attt2m_engine *engine);
/* attt2m_context_warm_up for one row. */
int attt2m_engine_warm_up(attt2m_engine *engine);
int attt2m_generate(attt2m_engine *engine, const char *text, const attt2m_generate_options *opts, attt2m_motion **out);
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
/* The motion's segments (1 for a generation) and their first frames, then its frame count:
 * segment k is frames [f[k], f[k + 1]); frames before f[0] are the prefix. */
uint32_t attt2m_motion_segment_count(const attt2m_motion *motion);
const uint32_t *attt2m_motion_segment_frames(const attt2m_motion *motion);
void attt2m_motion_free(attt2m_motion *motion);

#ifdef __cplusplus
}
#endif

#endif /* ATTT2M_H */
