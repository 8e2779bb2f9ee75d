/* One model, two contexts on two threads, each generating a batch of three prompts in one call;
 * checks that a batch row equals the same prompt generated alone, that re-entering a context
 * from its own callback is ATTT2M_ERR_BUSY, and what the model says about itself.
 *
 *   cargo build --release && capi/install.sh /tmp/attt2m
 *   cc -std=c11 -Wall -Wextra -Werror -pthread examples/c/threads.c $(PKG_CONFIG_PATH=/tmp/attt2m/lib/pkgconfig pkg-config --cflags --libs attt2m) -o threads
 *   LD_LIBRARY_PATH=/tmp/attt2m/lib ./threads BUNDLE.safetensors
 */
#include <attt2m.h>
#include <pthread.h>
#include <stdio.h>
#include <string.h>

#define ROWS 3

static const char *const PROMPTS[2][ROWS] = {
    {"a person walks forward", "a person waves", "a person jumps"},
    {"a person sits down", "a person kicks", "a person turns left"},
};

struct job {
    attt2m_model *model;
    int index;
    int failed;
    uint32_t codes[ROWS];
};

static void generate_options(attt2m_generate_options *o, int row) {
    attt2m_generate_options_default(o);
    o->seed = (uint64_t)(row + 1);
    o->max_codes = 8;
}

static void *run(void *arg) {
    struct job *job = arg;
    attt2m_context *ctx = NULL;
    if (attt2m_context_new(job->model, &ctx) != ATTT2M_OK) {
        fprintf(stderr, "context %d: %s\n", job->index, attt2m_last_error());
        job->failed = 1;
        return NULL;
    }
    attt2m_generate_options opts[ROWS];
    for (int r = 0; r < ROWS; r++) {
        generate_options(&opts[r], r);
    }
    attt2m_motion *batch[ROWS];
    int rc = attt2m_context_generate_batch(ctx, PROMPTS[job->index], opts, ROWS, batch);
    if (rc != ATTT2M_OK) {
        fprintf(stderr, "batch %d: %d: %s\n", job->index, rc, attt2m_last_error());
        job->failed = 1;
        attt2m_context_free(ctx);
        return NULL;
    }
    for (int r = 0; r < ROWS; r++) {
        /* Each row is what its prompt and options give alone. */
        attt2m_motion *alone = NULL;
        rc = attt2m_context_generate(ctx, PROMPTS[job->index][r], &opts[r], &alone);
        uint32_t n = attt2m_motion_code_count(batch[r]);
        if (rc != ATTT2M_OK || n != attt2m_motion_code_count(alone) ||
            memcmp(attt2m_motion_codes(batch[r]), attt2m_motion_codes(alone), n * sizeof(uint32_t)) != 0) {
            fprintf(stderr, "thread %d row %d: the batch row differs from the prompt alone (rc %d)\n", job->index, r, rc);
            job->failed = 1;
        }
        job->codes[r] = n;
        attt2m_motion_free(alone);
        attt2m_motion_free(batch[r]);
    }
    attt2m_context_free(ctx);
    return NULL;
}

struct reentry {
    attt2m_context *ctx;
    int status;
};

static int call_back_in(uint32_t step, uint32_t total, void *user_data) {
    (void)step;
    (void)total;
    struct reentry *r = user_data;
    attt2m_motion *m = NULL;
    r->status = attt2m_context_generate(r->ctx, "a person waves", NULL, &m);
    attt2m_motion_free(m);
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s BUNDLE\n", argv[0]);
        return 2;
    }
    attt2m_model *model = NULL;
    if (attt2m_model_open(argv[1], NULL, &model) != ATTT2M_OK) {
        fprintf(stderr, "open %s: %s\n", argv[1], attt2m_last_error());
        return 1;
    }
    attt2m_model_info info;
    info.struct_size = sizeof info;
    if (attt2m_model_get_info(model, &info) != ATTT2M_OK) {
        fprintf(stderr, "info: %s\n", attt2m_last_error());
        return 1;
    }
    printf("model: %s, %.1f fps, %u joints, %u frames a code, at most %u codes, %g units a metre, %s\n", info.dataset,
           info.fps, info.joints, info.frames_per_code, info.max_codes, info.units_per_meter, info.dtype);

    pthread_t threads[2];
    struct job jobs[2] = {{model, 0, 0, {0}}, {model, 1, 0, {0}}};
    for (int t = 0; t < 2; t++) {
        pthread_create(&threads[t], NULL, run, &jobs[t]);
    }
    for (int t = 0; t < 2; t++) {
        pthread_join(threads[t], NULL);
    }
    for (int t = 0; t < 2; t++) {
        if (jobs[t].failed) {
            return 1;
        }
        printf("thread %d: batch of %d, codes %u %u %u\n", t, ROWS, jobs[t].codes[0], jobs[t].codes[1], jobs[t].codes[2]);
    }

    /* A context called again from its own callback answers ATTT2M_ERR_BUSY instead of hanging. */
    struct reentry r = {NULL, 1};
    attt2m_context_new(model, &r.ctx);
    attt2m_generate_options opts;
    generate_options(&opts, 0);
    opts.progress = call_back_in;
    opts.user_data = &r;
    attt2m_motion *m = NULL;
    int rc = attt2m_context_generate(r.ctx, "a person walks forward", &opts, &m);
    if (rc != ATTT2M_OK || r.status != ATTT2M_ERR_BUSY) {
        fprintf(stderr, "re-entry: rc %d, inner %d\n", rc, r.status);
        return 1;
    }
    printf("re-entered from a callback: ATTT2M_ERR_BUSY\n");
    attt2m_motion_free(m);
    attt2m_context_free(r.ctx);
    attt2m_model_free(model);
    return 0;
}
