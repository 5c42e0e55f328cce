/* Reader of the measurement stream file the Rust tests write (native
 * endianness): "IOBSMEAS", int32 p, s, m, pad, int64 count, then per
 * sample int64 utime, double y[p], double f[s], uint8 contact[m]. */
#ifndef IMPACTOBS_MEAS_FILE_H
#define IMPACTOBS_MEAS_FILE_H
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "impactobs_measurement_t.h"

typedef struct {
    int32_t p, s, m;
    int64_t count;
    impactobs_measurement_t *msgs;
} meas_file_t;

static int meas_file_load(const char *path, meas_file_t *mf)
{
    FILE *f = fopen(path, "rb");
    if (!f) { perror(path); return -1; }
    char magic[8];
    int32_t hdr[4];
    if (fread(magic, 1, 8, f) != 8 || memcmp(magic, "IOBSMEAS", 8) != 0 ||
        fread(hdr, 4, 4, f) != 4 || fread(&mf->count, 8, 1, f) != 1) {
        fprintf(stderr, "%s: bad header\n", path);
        fclose(f);
        return -1;
    }
    mf->p = hdr[0]; mf->s = hdr[1]; mf->m = hdr[2];
    mf->msgs = calloc((size_t) mf->count, sizeof(impactobs_measurement_t));
    for (int64_t k = 0; k < mf->count; k++) {
        impactobs_measurement_t *x = &mf->msgs[k];
        x->num_outputs = mf->p; x->num_inputs = mf->s; x->num_contacts = mf->m;
        x->y = calloc(mf->p + 1, sizeof(double));
        x->f = calloc(mf->s + 1, sizeof(double));
        x->contact = calloc(mf->m + 1, sizeof(int8_t));
        int ok = fread(&x->utime, 8, 1, f) == 1 &&
                 fread(x->y, 8, mf->p, f) == (size_t) mf->p &&
                 fread(x->f, 8, mf->s, f) == (size_t) mf->s;
        for (int j = 0; ok && j < mf->m; j++) {
            uint8_t b;
            ok = fread(&b, 1, 1, f) == 1;
            x->contact[j] = b;
        }
        if (!ok) {
            fprintf(stderr, "%s: truncated at sample %lld\n", path, (long long) k);
            fclose(f);
            return -1;
        }
    }
    fclose(f);
    return 0;
}
#endif
