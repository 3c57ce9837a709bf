#!/usr/bin/env python3
"""Runs a command and writes what it cost to a JSON file: wall seconds, user and system CPU seconds of it and every
process it waited for, and the peak resident set size of the largest of them (getrusage RUSAGE_CHILDREN). Exits
with the command's exit code; SIGTERM and SIGINT are passed on to it.

  rusage.py OUT.json CMD [ARGS...]
"""
import json
import resource
import signal
import subprocess
import sys
import time


def main():
    if len(sys.argv) < 3:
        sys.stderr.write(__doc__)
        return 2
    start = time.monotonic()
    child = subprocess.Popen(sys.argv[2:])
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda s, _f: child.send_signal(s))
    rc = child.wait()
    wall = time.monotonic() - start
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    with open(sys.argv[1], "w") as f:
        json.dump({"exit": rc, "wall_s": round(wall, 3), "user_s": round(ru.ru_utime, 3),
                   "sys_s": round(ru.ru_stime, 3), "max_rss_kb": ru.ru_maxrss,
                   "voluntary_ctxt_switches": ru.ru_nvcsw, "nonvoluntary_ctxt_switches": ru.ru_nivcsw}, f)
    return rc if rc >= 0 else 128 - rc


if __name__ == "__main__":
    sys.exit(main())
