"""Shared test settings: keep one thread per process, so timings and results do not depend
on the machine's core count."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
