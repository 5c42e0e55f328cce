/* End-to-end latency probe: publishes measurement_t at RATE_HZ for
 * DURATION_S (samples of FILE in a loop, utime = k * period in µs) and
 * timestamps each state_estimate_t that comes back with the same utime.
 * Send and receive use separate LCM instances; both times are
 * CLOCK_MONOTONIC in this process.
 * usage: latency URL MEAS_CH EST_CH FILE RATE_HZ DURATION_S [RAW_OUT]
 * RAW_OUT gets one native int64 per sample: latency in ns, -1 if lost.
 * prints: sent N received R lost L duplicates D p50_us .. p90_us .. p99_us ..
 *         p999_us .. max_us .. mean_us .. max_late_us .. slips .. */
#include <lcm/lcm.h>
#include <pthread.h>
#include <time.h>
#include "meas_file.h"
#include "impactobs_state_estimate_t.h"

static int64_t now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t) t.tv_sec * 1000000000 + t.tv_nsec;
}

typedef struct {
    lcm_t *lcm;
    int64_t *recv_ns;
    int64_t n, period_us, duplicates, foreign;
    volatile int stop;
} rx_t;

static void on_est(const lcm_recv_buf_t *rbuf, const char *ch, const impactobs_state_estimate_t *m, void *user)
{
    (void) rbuf; (void) ch;
    rx_t *rx = user;
    int64_t t = now_ns();
    int64_t k = m->utime / rx->period_us;
    if (m->utime % rx->period_us != 0 || k < 0 || k >= rx->n) { rx->foreign++; return; }
    if (rx->recv_ns[k]) rx->duplicates++;
    else rx->recv_ns[k] = t;
}

static void *rx_thread(void *user)
{
    rx_t *rx = user;
    while (!rx->stop) lcm_handle_timeout(rx->lcm, 20);
    return NULL;
}

static int cmp64(const void *a, const void *b)
{
    int64_t x = *(const int64_t *) a, y = *(const int64_t *) b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    if (argc != 7 && argc != 8) {
        fprintf(stderr, "usage: %s URL MEAS_CH EST_CH FILE RATE_HZ DURATION_S [RAW_OUT]\n", argv[0]);
        return 2;
    }
    meas_file_t mf;
    if (meas_file_load(argv[4], &mf) != 0) return 1;
    double rate = atof(argv[5]), duration = atof(argv[6]);
    int64_t n = (int64_t) (rate * duration + 0.5);
    int64_t period_ns = (int64_t) (1e9 / rate + 0.5);
    rx_t rx = { 0 };
    rx.n = n;
    rx.period_us = period_ns / 1000;
    rx.recv_ns = calloc(n, sizeof(int64_t));
    int64_t *send_ns = calloc(n, sizeof(int64_t));
    rx.lcm = lcm_create(argv[1]);
    lcm_t *tx = lcm_create(argv[1]);
    if (!rx.lcm || !tx) { fprintf(stderr, "latency: lcm_create failed\n"); return 1; }
    impactobs_state_estimate_t_subscription_t *s =
        impactobs_state_estimate_t_subscribe(rx.lcm, argv[3], on_est, &rx);
    impactobs_state_estimate_t_subscription_set_queue_capacity(s, 1000000);
    pthread_t th;
    pthread_create(&th, NULL, rx_thread, &rx);
    /* As in publisher.c, a stall over 2 ms moves the schedule (counted as a
     * slip) rather than being caught up in a burst. */
    int64_t start = now_ns() + 20000000, max_late = 0, slips = 0;
    for (int64_t k = 0; k < n; k++) {
        int64_t due = start + k * period_ns;
        struct timespec d = { due / 1000000000, due % 1000000000 };
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &d, NULL) != 0) {}
        impactobs_measurement_t *m = &mf.msgs[k % mf.count];
        m->utime = k * rx.period_us;
        send_ns[k] = now_ns();
        int64_t late = send_ns[k] - due;
        if (late > max_late) max_late = late;
        if (late > 2000000) { start += late; slips++; }
        impactobs_measurement_t_publish(tx, argv[2], m);
    }
    struct timespec pause = { 1, 0 };
    nanosleep(&pause, NULL);
    rx.stop = 1;
    pthread_join(th, NULL);
    if (argc == 8) {
        FILE *raw = fopen(argv[7], "wb");
        if (!raw) { perror(argv[7]); return 1; }
        for (int64_t k = 0; k < n; k++) {
            int64_t v = rx.recv_ns[k] ? rx.recv_ns[k] - send_ns[k] : -1;
            fwrite(&v, 8, 1, raw);
        }
        fclose(raw);
    }
    int64_t *lat = calloc(n, sizeof(int64_t)), r = 0;
    double sum = 0;
    for (int64_t k = 0; k < n; k++)
        if (rx.recv_ns[k]) { lat[r] = rx.recv_ns[k] - send_ns[k]; sum += lat[r]; r++; }
    qsort(lat, r, sizeof(int64_t), cmp64);
#define PCT(q) (r ? lat[(int64_t) ((q) * (r - 1) + 0.5)] / 1e3 : 0.0)
    printf("sent %lld received %lld lost %lld duplicates %lld p50_us %.2f p90_us %.2f p99_us %.2f "
           "p999_us %.2f max_us %.2f mean_us %.2f max_late_us %.2f slips %lld\n",
           (long long) n, (long long) r, (long long) (n - r), (long long) rx.duplicates, PCT(0.5), PCT(0.9),
           PCT(0.99), PCT(0.999), r ? lat[r - 1] / 1e3 : 0.0, r ? sum / r / 1e3 : 0.0, max_late / 1e3, (long long) slips);
    lcm_destroy(tx);
    lcm_destroy(rx.lcm);
    return 0;
}
