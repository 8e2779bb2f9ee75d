/* A caller built against an older header: .ci/run compiles this with a copy of attt2m.h whose
 * structs lack their last field (what the previous minor version declared), and runs it against
 * the current library. Its smaller struct_size must be accepted and the missing fields defaulted.
 */
#include <attt2m.h>
#include <stdio.h>

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s BUNDLE\n", argv[0]);
        return 2;
    }
    attt2m_open_options open;
    attt2m_open_options_default(&open);
    attt2m_engine *engine = NULL;
    if (attt2m_engine_open(argv[1], &open, &engine) != ATTT2M_OK) {
        fprintf(stderr, "open (struct_size %u): %s\n", open.struct_size, attt2m_last_error());
        return 1;
    }
    attt2m_generate_options opts;
    attt2m_generate_options_default(&opts); /* fills only the fields this header knows */
    opts.seed = 3;
    opts.max_codes = 6;
    attt2m_motion *motion = NULL;
    if (attt2m_generate(engine, "a person walks forward", &opts, &motion) != ATTT2M_OK) {
        fprintf(stderr, "generate (struct_size %u): %s\n", opts.struct_size, attt2m_last_error());
        return 1;
    }
    attt2m_compose_options compose;
    attt2m_compose_options_default(&compose);
    attt2m_segment seg = ATTT2M_SEGMENT_INIT("a person waves", 1.0f);
    attt2m_motion *composed = NULL;
    if (attt2m_compose(engine, &seg, 1, &opts, &compose, &composed) != ATTT2M_OK) {
        fprintf(stderr, "compose (struct_size %u): %s\n", compose.struct_size, attt2m_last_error());
        return 1;
    }
    printf("older header (open %u, generate %u, compose %u bytes): %u codes, %u composed frames\n", open.struct_size,
           opts.struct_size, compose.struct_size, attt2m_motion_code_count(motion), attt2m_motion_frames(composed));
    attt2m_motion_free(motion);
    attt2m_motion_free(composed);
    attt2m_engine_free(engine);
    return 0;
}
