/* C-only LCM echo, the latency baseline: answers every measurement_t with a
 * state_estimate_t of the same utime (q = first outputs, u = 0), using
 * lcm-gen's C code only. usage: echo URL IN OUT NUM_DOF; stops on SIGTERM/SIGINT. */
#include <lcm/lcm.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include "impactobs_measurement_t.h"
#include "impactobs_state_estimate_t.h"

static volatile sig_atomic_t stop = 0;
static void on_signal(int s) { (void) s; stop = 1; }

typedef struct {
    const char *out;
    impactobs_state_estimate_t est;
    long long n;
} echo_t;

static void on_meas(const lcm_recv_buf_t *rbuf, const char *ch, const impactobs_measurement_t *m, void *user)
{
    (void) ch;
    echo_t *e = user;
    e->est.utime = m->utime;
    for (int i = 0; i < e->est.num_dof; i++) {
        e->est.q[i] = i < m->num_outputs ? m->y[i] : 0.0;
        e->est.u[i] = 0.0;
    }
    e->est.seq = e->n++;
    impactobs_state_estimate_t_publish(rbuf->lcm, e->out, &e->est);
}

int main(int argc, char **argv)
{
    if (argc != 5) {
        fprintf(stderr, "usage: %s URL IN OUT NUM_DOF\n", argv[0]);
        return 2;
    }
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    echo_t e = { 0 };
    e.out = argv[3];
    e.est.num_dof = atoi(argv[4]);
    e.est.q = calloc(e.est.num_dof + 1, sizeof(double));
    e.est.u = calloc(e.est.num_dof + 1, sizeof(double));
    lcm_t *lcm = lcm_create(argv[1]);
    if (!lcm) { fprintf(stderr, "echo: lcm_create failed\n"); return 1; }
    impactobs_measurement_t_subscription_t *s = impactobs_measurement_t_subscribe(lcm, argv[2], on_meas, &e);
    impactobs_measurement_t_subscription_set_queue_capacity(s, 20000);
    fprintf(stderr, "echo: listening on %s -> %s\n", argv[2], argv[3]);
    while (!stop) lcm_handle_timeout(lcm, 100);
    fprintf(stderr, "echo: answered %lld\n", e.n);
    lcm_destroy(lcm);
    return 0;
}
