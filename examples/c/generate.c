/* Generates a motion through the C ABI and prints it; checks cancellation and error codes.
 *
 *   cargo build --release && capi/install.sh /tmp/attt2m
 *   cc -std=c11 -Wall -Wextra -Werror examples/c/generate.c $(PKG_CONFIG_PATH=/tmp/attt2m/lib/pkgconfig pkg-config --cflags --libs attt2m) -lm -o generate
 *   LD_LIBRARY_PATH=/tmp/attt2m/lib ./generate BUNDLE.safetensors "a person walks forward"
 */
#include <attt2m.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

static int print_progress(uint32_t step, uint32_t total, void *user_data) {
    (void)user_data;
    fprintf(stderr, "\rstep %u/%u", step + 1, total);
    return 0; /* go on */
}

static int cancel_at_step_2(uint32_t step, uint32_t total, void *user_data) {
    (void)total;
    *(uint32_t *)user_data = step;
    return step >= 2; /* non-zero cancels */
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s BUNDLE [TEXT]\n", argv[0]);
        return 2;
    }
    const char *text = argc > 2 ? argv[2] : "a person walks forward";

    /* A missing file is ATTT2M_ERR_NOT_FOUND, and the message names it. */
    attt2m_engine *engine = NULL;
    int rc = attt2m_engine_open("no/such/bundle.safetensors", NULL, &engine);
    if (rc != ATTT2M_ERR_NOT_FOUND || engine != NULL || !strstr(attt2m_last_error(), "no/such/bundle")) {
        fprintf(stderr, "missing bundle: rc %d, message \"%s\"\n", rc, attt2m_last_error());
        return 1;
    }

    attt2m_open_options open;
    attt2m_open_options_default(&open);
    rc = attt2m_engine_open(argv[1], &open, &engine);
    if (rc != ATTT2M_OK) {
        fprintf(stderr, "open %s: %d: %s\n", argv[1], rc, attt2m_last_error());
        return 1;
    }
    if (attt2m_abi_version() != ATTT2M_ABI_VERSION) {
        fprintf(stderr, "built for ABI %d, running on %u\n", ATTT2M_ABI_VERSION, attt2m_abi_version());
        return 1;
    }
    attt2m_engine_warm_up(engine);

    /* A progress callback returning non-zero cancels; the engine stays usable. */
    attt2m_generate_options opts;
    attt2m_generate_options_default(&opts);
    opts.seed = 7;
    opts.min_codes = 10;
    uint32_t last_step = 0;
    opts.progress = cancel_at_step_2;
    opts.user_data = &last_step;
    attt2m_motion *motion = NULL;
    rc = attt2m_generate(engine, text, &opts, &motion);
    if (rc != ATTT2M_ERR_CANCELLED || motion != NULL || last_step != 2) {
        fprintf(stderr, "cancel: rc %d (step %u): %s\n", rc, last_step, attt2m_last_error());
        return 1;
    }

    /* An option out of range is ATTT2M_ERR_BAD_OPTION, naming it. */
    opts.progress = NULL;
    opts.max_codes = 1000;
    rc = attt2m_generate(engine, text, &opts, &motion);
    if (rc != ATTT2M_ERR_BAD_OPTION || !strstr(attt2m_last_error(), "max")) {
        fprintf(stderr, "bad option: rc %d: %s\n", rc, attt2m_last_error());
        return 1;
    }

    opts.max_codes = 0;
    opts.progress = print_progress;
    rc = attt2m_generate(engine, text, &opts, &motion);
    fprintf(stderr, "\n");
    if (rc != ATTT2M_OK) {
        fprintf(stderr, "generate: %d: %s\n", rc, attt2m_last_error());
        return 1;
    }
    uint32_t frames = attt2m_motion_frames(motion), joints = attt2m_motion_joints(motion);
    const float *pos = attt2m_motion_positions(motion);
    const float *rot = attt2m_motion_rotations(motion);
    const float *rest = attt2m_motion_rest_offsets(motion);
    const int32_t *parents = attt2m_motion_parents(motion);
    printf("attt2m %s: \"%s\": %u codes, %u frames at %.1f fps, %u joints\n", attt2m_version(), text,
           attt2m_motion_code_count(motion), frames, attt2m_motion_fps(motion), joints);
    for (uint32_t j = 0; j < joints; j++) {
        const float *q = rot + (size_t)j * 4; /* frame 0 */
        float norm = sqrtf(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
        if (parents[j] >= (int32_t)j || fabsf(norm - 1.0f) > 1e-4f) {
            fprintf(stderr, "joint %u: parent %d, |q| = %f\n", j, parents[j], norm);
            return 1;
        }
        printf("  %-16s parent %3d  rest (%6.3f %6.3f %6.3f)  frame 0 at (%6.3f %6.3f %6.3f)\n",
               attt2m_motion_joint_name(motion, j), parents[j], rest[j * 3], rest[j * 3 + 1], rest[j * 3 + 2],
               pos[j * 3], pos[j * 3 + 1], pos[j * 3 + 2]);
    }
    attt2m_motion_free(motion);

    /* A long motion: two prompts with durations, then one END decides, as one clip. */
    attt2m_segment script[3] = {ATTT2M_SEGMENT_INIT("a person walks forward", 6.0f), ATTT2M_SEGMENT_INIT("a person jumps twice", 5.0f),
                                ATTT2M_SEGMENT_INIT("a person sits down", 0.0f)};
    opts.progress = NULL;
    rc = attt2m_compose(engine, script, 3, &opts, NULL, &motion);
    if (rc != ATTT2M_OK) {
        fprintf(stderr, "compose: %d: %s\n", rc, attt2m_last_error());
        return 1;
    }
    const uint32_t *starts = attt2m_motion_segment_frames(motion);
    printf("composed: %u frames (%.1f s) in %u segments\n", attt2m_motion_frames(motion),
           attt2m_motion_frames(motion) / attt2m_motion_fps(motion), attt2m_motion_segment_count(motion));
    for (uint32_t k = 0; k < attt2m_motion_segment_count(motion); k++) {
        printf("  \"%s\": frames %u..%u\n", script[k].text, starts[k], starts[k + 1]);
    }
    if (starts[1] != 120 || starts[2] != 220) {
        fprintf(stderr, "segments start at %u, %u; expected 120, 220\n", starts[1], starts[2]);
        return 1;
    }
    attt2m_motion_free(motion);
    attt2m_engine_free(engine);
    return 0;
}
