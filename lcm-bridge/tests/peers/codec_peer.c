/* Encodes and decodes messages with lcm-gen's C code, for comparison with
 * the Rust codec.
 *   codec_peer encode TYPE IN.txt OUT.bin   text fields -> length-prefixed encodings
 *   codec_peer decode TYPE IN.bin OUT.txt   length-prefixed encodings -> text fields
 * TYPE is measurement or estimate. Text: one message per line, integers in
 * decimal, doubles as the 16 hex digits of their bits, booleans 0/1, in
 * field order with each array preceded by its length field. A message the
 * C decoder rejects is written as the line "ERROR". */
#include <inttypes.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "impactobs_measurement_t.h"
#include "impactobs_state_estimate_t.h"

static double rd_double(FILE *f)
{
    unsigned long long bits;
    if (fscanf(f, "%llx", &bits) != 1) { fprintf(stderr, "bad double\n"); exit(1); }
    double d;
    memcpy(&d, &bits, 8);
    return d;
}

static long long rd_int(FILE *f)
{
    long long v;
    if (fscanf(f, "%lld", &v) != 1) { fprintf(stderr, "bad integer\n"); exit(1); }
    return v;
}

static void wr_double(FILE *f, double d)
{
    unsigned long long bits;
    memcpy(&bits, &d, 8);
    fprintf(f, " %016llx", bits);
}

static double *rd_doubles(FILE *f, int n)
{
    double *v = calloc(n + 1, sizeof(double));
    for (int i = 0; i < n; i++) v[i] = rd_double(f);
    return v;
}

static void write_blob(FILE *out, const void *buf, int len)
{
    uint32_t l = (uint32_t) len;
    fwrite(&l, 4, 1, out);
    fwrite(buf, 1, len, out);
}

static int encode(const char *type, FILE *in, FILE *out)
{
    int c;
    while ((c = fgetc(in)) != EOF) {
        if (c == '\n' || c == ' ') continue;
        ungetc(c, in);
        if (!strcmp(type, "measurement")) {
            impactobs_measurement_t m;
            m.utime = rd_int(in);
            m.num_outputs = (int32_t) rd_int(in);
            m.y = rd_doubles(in, m.num_outputs);
            m.num_inputs = (int32_t) rd_int(in);
            m.f = rd_doubles(in, m.num_inputs);
            m.num_contacts = (int32_t) rd_int(in);
            m.contact = calloc(m.num_contacts + 1, 1);
            for (int i = 0; i < m.num_contacts; i++) m.contact[i] = (int8_t) rd_int(in);
            int len = impactobs_measurement_t_encoded_size(&m);
            void *buf = malloc(len);
            if (impactobs_measurement_t_encode(buf, 0, len, &m) != len) return 1;
            write_blob(out, buf, len);
            free(buf); free(m.y); free(m.f); free(m.contact);
        } else {
            impactobs_state_estimate_t e;
            e.utime = rd_int(in);
            e.num_dof = (int32_t) rd_int(in);
            e.q = rd_doubles(in, e.num_dof);
            e.u = rd_doubles(in, e.num_dof);
            e.observer = (int8_t) rd_int(in);
            e.estimate_offset = (int8_t) rd_int(in);
            e.seq = rd_int(in);
            e.missed = (int32_t) rd_int(in);
            e.dropped = rd_int(in);
            e.step_time_ns = rd_int(in);
            e.resets = (int32_t) rd_int(in);
            int len = impactobs_state_estimate_t_encoded_size(&e);
            void *buf = malloc(len);
            if (impactobs_state_estimate_t_encode(buf, 0, len, &e) != len) return 1;
            write_blob(out, buf, len);
            free(buf); free(e.q); free(e.u);
        }
    }
    return 0;
}

static int decode(const char *type, FILE *in, FILE *out)
{
    uint32_t len;
    while (fread(&len, 4, 1, in) == 1) {
        void *buf = malloc(len + 1);
        if (fread(buf, 1, len, in) != len) return 1;
        if (!strcmp(type, "measurement")) {
            impactobs_measurement_t m;
            if (impactobs_measurement_t_decode(buf, 0, len, &m) != (int) len) {
                fprintf(out, "ERROR\n");
            } else {
                fprintf(out, "%" PRId64 " %d", m.utime, m.num_outputs);
                for (int i = 0; i < m.num_outputs; i++) wr_double(out, m.y[i]);
                fprintf(out, " %d", m.num_inputs);
                for (int i = 0; i < m.num_inputs; i++) wr_double(out, m.f[i]);
                fprintf(out, " %d", m.num_contacts);
                for (int i = 0; i < m.num_contacts; i++) fprintf(out, " %d", m.contact[i] ? 1 : 0);
                fprintf(out, "\n");
                impactobs_measurement_t_decode_cleanup(&m);
            }
        } else {
            impactobs_state_estimate_t e;
            if (impactobs_state_estimate_t_decode(buf, 0, len, &e) != (int) len) {
                fprintf(out, "ERROR\n");
            } else {
                fprintf(out, "%" PRId64 " %d", e.utime, e.num_dof);
                for (int i = 0; i < e.num_dof; i++) wr_double(out, e.q[i]);
                for (int i = 0; i < e.num_dof; i++) wr_double(out, e.u[i]);
                fprintf(out, " %d %d %" PRId64 " %d %" PRId64 " %" PRId64 " %d\n", e.observer, e.estimate_offset,
                        e.seq, e.missed, e.dropped, e.step_time_ns, e.resets);
                impactobs_state_estimate_t_decode_cleanup(&e);
            }
        }
        free(buf);
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 5 || (strcmp(argv[2], "measurement") && strcmp(argv[2], "estimate"))) {
        fprintf(stderr, "usage: %s encode|decode measurement|estimate IN OUT\n", argv[0]);
        return 2;
    }
    FILE *in = fopen(argv[3], "rb"), *out = fopen(argv[4], "wb");
    if (!in || !out) { perror("codec_peer"); return 1; }
    int rc = !strcmp(argv[1], "encode") ? encode(argv[2], in, out) : decode(argv[2], in, out);
    fclose(out);
    return rc;
}
