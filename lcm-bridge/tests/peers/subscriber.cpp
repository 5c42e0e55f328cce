// C++ subscriber from lcm-gen's C++ output: records every state estimate.
// usage: subscriber URL CHANNEL OUTFILE EXPECTED IDLE_MS
// Prints "ready" once subscribed; stops after EXPECTED messages or IDLE_MS
// without one; writes one line per estimate: utime seq observer offset
// missed dropped q.. u.. (%.17g round-trips doubles exactly).
#include <lcm/lcm-cpp.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>
#include "impactobs/state_estimate_t.hpp"

struct Recorder {
    std::vector<impactobs::state_estimate_t> got;
    void on(const lcm::ReceiveBuffer *, const std::string &, const impactobs::state_estimate_t *m)
    {
        got.push_back(*m);
    }
};

int main(int argc, char **argv)
{
    if (argc != 6) {
        std::fprintf(stderr, "usage: %s URL CHANNEL OUTFILE EXPECTED IDLE_MS\n", argv[0]);
        return 2;
    }
    lcm::LCM lc(argv[1]);
    if (!lc.good()) { std::fprintf(stderr, "subscriber: LCM init failed\n"); return 1; }
    long expected = std::atol(argv[4]);
    int idle_ms = std::atoi(argv[5]);
    Recorder rec;
    rec.got.reserve(expected);
    lcm::Subscription *s = lc.subscribe(argv[2], &Recorder::on, &rec);
    s->setQueueCapacity(1000000);
    std::printf("ready\n");
    std::fflush(stdout);
    auto last = std::chrono::steady_clock::now();
    while ((long) rec.got.size() < expected) {
        int r = lc.handleTimeout(50);
        auto now = std::chrono::steady_clock::now();
        if (r > 0) last = now;
        else if (std::chrono::duration_cast<std::chrono::milliseconds>(now - last).count() > idle_ms) break;
    }
    FILE *f = std::fopen(argv[3], "w");
    if (!f) { std::perror(argv[3]); return 1; }
    for (const auto &m : rec.got) {
        std::fprintf(f, "%lld %lld %d %d %d %lld", (long long) m.utime, (long long) m.seq, (int) m.observer,
                     (int) m.estimate_offset, (int) m.missed, (long long) m.dropped);
        for (double x : m.q) std::fprintf(f, " %.17g", x);
        for (double x : m.u) std::fprintf(f, " %.17g", x);
        std::fprintf(f, "\n");
    }
    std::fclose(f);
    std::printf("received %zu\n", rec.got.size());
    return 0;
}
