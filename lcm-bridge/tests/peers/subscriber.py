"""Python subscriber (PyPI lcm + lcm-gen's Python output): records every
state estimate, same interface and output format as subscriber.cpp.
usage: subscriber.py URL CHANNEL OUTFILE EXPECTED IDLE_MS"""
import sys
import time

import lcm
from impactobs import state_estimate_t


def main():
    url, channel, outfile, expected, idle_ms = sys.argv[1:6]
    expected, idle = int(expected), int(idle_ms) / 1000.0
    lc = lcm.LCM(url)
    raw = []
    sub = lc.subscribe(channel, lambda ch, data: raw.append(data))
    sub.set_queue_capacity(1000000)
    print("ready", flush=True)
    last = time.monotonic()
    while len(raw) < expected:
        if lc.handle_timeout(50) > 0:
            last = time.monotonic()
        elif time.monotonic() - last > idle:
            break
    with open(outfile, "w") as f:
        for data in raw:
            m = state_estimate_t.decode(data)
            head = [m.utime, m.seq, m.observer, m.estimate_offset, m.missed, m.dropped]
            f.write(" ".join(str(x) for x in head))
            f.write("".join(" " + repr(float(x)) for x in list(m.q) + list(m.u)))
            f.write("\n")
    print("received %d" % len(raw), flush=True)


if __name__ == "__main__":
    main()
