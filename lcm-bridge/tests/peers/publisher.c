/* C publisher from lcm-gen's C output: streams a measurement file at a
 * fixed rate (absolute-deadline pacing on CLOCK_MONOTONIC).
 * usage: publisher URL CHANNEL FILE RATE_HZ */
#include <lcm/lcm.h>
#include <time.h>
#include "meas_file.h"

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: %s URL CHANNEL FILE RATE_HZ\n", argv[0]);
        return 2;
    }
    meas_file_t mf;
    if (meas_file_load(argv[3], &mf) != 0) return 1;
    double rate = atof(argv[4]);
    lcm_t *lcm = lcm_create(argv[1]);
    if (!lcm) { fprintf(stderr, "publisher: lcm_create failed\n"); return 1; }
    int64_t period_ns = (int64_t) (1e9 / rate + 0.5);
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    int64_t start = (int64_t) t.tv_sec * 1000000000 + t.tv_nsec + 1000000;
    /* A stall longer than SLIP_NS (a loaded machine) moves the schedule
     * instead of being caught up in a burst: the rate never exceeds RATE_HZ. */
    const int64_t SLIP_NS = 2000000;
    int64_t max_late = 0, failed = 0, slips = 0;
    for (int64_t k = 0; k < mf.count; k++) {
        int64_t due = start + k * period_ns;
        struct timespec d = { due / 1000000000, due % 1000000000 };
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &d, NULL) != 0) {}
        clock_gettime(CLOCK_MONOTONIC, &t);
        int64_t late = (int64_t) t.tv_sec * 1000000000 + t.tv_nsec - due;
        if (late > max_late) max_late = late;
        if (late > SLIP_NS) { start += late; slips++; }
        if (impactobs_measurement_t_publish(lcm, argv[2], &mf.msgs[k]) != 0) failed++;
    }
    printf("published %lld failed %lld max_late_us %.1f schedule_slips %lld\n", (long long) mf.count,
           (long long) failed, max_late / 1e3, (long long) slips);
    lcm_destroy(lcm);
    return failed ? 1 : 0;
}
