/* The C API's goals at full size, measured (not run in CI: minutes on lavapipe):
 *   - resident memory of one model with one context, then with a second context (both warmed up);
 *   - a batch of 6 prompts in one call against six single calls;
 *   - how long a cancel takes to return when asked during CLIP, sampling or the decoder;
 *   - peak against steady resident memory of the open.
 *
 *   cargo build --release && capi/install.sh /tmp/attt2m
 *   target/release/attt2m synth --dtype f16 --out full.safetensors
 *   cc -std=c11 -O2 -pthread examples/c/measure.c $(PKG_CONFIG_PATH=/tmp/attt2m/lib/pkgconfig pkg-config --cflags --libs attt2m) -o measure
 *   LD_LIBRARY_PATH=/tmp/attt2m/lib ./measure full.safetensors
 */
#define _POSIX_C_SOURCE 200809L
#include <attt2m.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

/* VmRSS or VmHWM of this process, in MB. */
static double status_mb(const char *key) {
    FILE *f = fopen("/proc/self/status", "r");
    char line[256];
    double kb = -1;
    while (f && fgets(line, sizeof line, f)) {
        if (strncmp(line, key, strlen(key)) == 0) {
            kb = atof(line + strlen(key) + 1);
        }
    }
    if (f) {
        fclose(f);
    }
    return kb / 1024.0;
}

/* The reports of one generation: when each came, and in which phase. */
struct reports {
    int n;
    int phase[4096];
    double at[4096];
    double start;
};

static int record(const attt2m_progress *p, void *user_data) {
    struct reports *r = user_data;
    if (r->n < 4096) {
        r->phase[r->n] = p->phase;
        r->at[r->n++] = now();
    }
    return 0;
}

/* A cancel asked from another thread at a time: the callback passes it on at its next report. */
struct cancel_at {
    double when;    /* seconds after the call began */
    double start;
    double asked;   /* when the callback first saw it */
};

static int cancel_when_due(const attt2m_progress *p, void *user_data) {
    (void)p;
    struct cancel_at *c = user_data;
    double t = now();
    if (t - c->start >= c->when) {
        if (c->asked == 0) {
            c->asked = c->start + c->when;
        }
        return 1;
    }
    return 0;
}

static void check(int rc, const char *what) {
    if (rc != ATTT2M_OK) {
        fprintf(stderr, "%s: %d: %s\n", what, rc, attt2m_last_error());
        exit(1);
    }
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s BUNDLE\n", argv[0]);
        return 2;
    }
    double t = now();
    attt2m_model *model;
    check(attt2m_model_open(argv[1], NULL, &model), "open");
    double open_s = now() - t, open_peak = status_mb("VmHWM:"), open_rss = status_mb("VmRSS:");
    printf("open: %.2f s, resident %.0f MB after, peak %.0f MB (%.2fx)\n", open_s, open_rss, open_peak, open_peak / open_rss);

    const char *texts[6] = {"a person walks forward", "a person waves", "a person jumps", "a person sits down", "a person kicks", "a person turns left"};
    attt2m_generate_options o[6];
    for (int k = 0; k < 6; k++) {
        attt2m_generate_options_default(&o[k]);
        o[k].seed = (uint64_t)k + 1;
        o[k].min_codes = o[k].max_codes = 20;
    }
    attt2m_context *a, *b;
    check(attt2m_context_new(model, &a), "context");
    uint32_t sizes[2] = {1, 6};
    check(attt2m_context_warm_up(a, sizes, 2), "warm up");
    attt2m_motion *m[6];
    check(attt2m_context_generate(a, texts[0], &o[0], &m[0]), "generate");
    attt2m_motion_free(m[0]);
    double one = status_mb("VmRSS:");
    check(attt2m_context_new(model, &b), "second context");
    check(attt2m_context_warm_up(b, sizes, 2), "warm up");
    check(attt2m_context_generate(b, texts[0], &o[0], &m[0]), "generate");
    attt2m_motion_free(m[0]);
    double two = status_mb("VmRSS:");
    printf("resident: one context %.0f MB, two contexts %.0f MB (%.3fx)\n", one, two, two / one);

    for (int rep = 0; rep < 2; rep++) {
        t = now();
        for (int k = 0; k < 6; k++) {
            check(attt2m_context_generate(a, texts[k], &o[k], &m[k]), "single");
            attt2m_motion_free(m[k]);
        }
        double singles = now() - t;
        t = now();
        check(attt2m_context_generate_batch(a, texts, o, 6, m), "batch");
        double batch = now() - t;
        for (int k = 0; k < 6; k++) {
            attt2m_motion_free(m[k]);
        }
        printf("20 codes each: six single calls %.2f s, one batch of 6 %.2f s (%.2fx)\n", singles, batch, batch / singles);
    }

    /* How often each phase reports (a cancel waits at most one gap), then cancels asked at
     * times that fall in CLIP, sampling and the decoder. */
    const char *names[4] = {"tokenize", "text (CLIP)", "sampling", "decode"};
    static struct reports r;
    r.n = 0;
    attt2m_generate_options wo = o[0];
    wo.on_progress = record;
    wo.user_data = &r;
    r.start = now();
    check(attt2m_context_generate(a, texts[0], &wo, &m[0]), "watched");
    double end = now();
    attt2m_motion_free(m[0]);
    double first[4] = {0}, last[4] = {0}, gap[4] = {0};
    for (int i = 0; i < r.n; i++) {
        int ph = r.phase[i];
        double prev = i ? r.at[i - 1] : r.start;
        if (!first[ph]) {
            first[ph] = r.at[i];
        }
        last[ph] = r.at[i];
        if (r.at[i] - prev > gap[ph]) {
            gap[ph] = r.at[i] - prev;
        }
    }
    printf("watched generation %.2f s; the longest wait between reports: text %.1f ms, sampling %.1f ms, decode %.1f ms (then %.1f ms to the end)\n",
           end - r.start, gap[1] * 1e3, gap[2] * 1e3, gap[3] * 1e3, (end - last[3]) * 1e3);
    /* Mid-CLIP, mid-sampling, and just after the last code (the decoder starts then). */
    double mids[3] = {(first[1] + last[1]) / 2 - r.start, (first[2] + last[2]) / 2 - r.start, last[2] - r.start + 0.002};
    for (int k = 0; k < 3; k++) {
        struct cancel_at c = {mids[k], 0, 0};
        attt2m_generate_options co = o[0];
        co.on_progress = cancel_when_due;
        co.user_data = &c;
        c.start = now();
        int rc = attt2m_context_generate(a, texts[0], &co, &m[0]);
        double back = now() - (c.start + c.when);
        if (rc == ATTT2M_OK) {
            printf("cancel asked at %.0f ms (in %s): the generation had finished\n", c.when * 1e3, names[k + 1]);
            attt2m_motion_free(m[0]);
            continue;
        }
        if (rc != ATTT2M_ERR_CANCELLED) {
            fprintf(stderr, "cancel at %.3f s: %d: %s\n", c.when, rc, attt2m_last_error());
            return 1;
        }
        printf("cancel asked at %.0f ms (in %s): returned %.1f ms later\n", c.when * 1e3, names[k + 1], back * 1e3);
    }
    attt2m_context_free(a);
    attt2m_context_free(b);
    attt2m_model_free(model);
    return 0;
}
