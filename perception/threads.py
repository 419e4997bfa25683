"""Thread pools of the numerical libraries.

Perception multiplies small matrices (a few candidate crops by a few hundred kernel
landmarks) once per robot and frame. A multithreaded BLAS only adds synchronisation to
products that small: measured on 2 cores with both busy, the HOG model's score of 5 crops
took 2.5 ms with the BLAS's default threads and 0.3 ms with one thread. The env and the
perception evaluator therefore set one BLAS thread per process (``EnvConfig.blas_threads``);
the setting is process-wide, like ``OMP_NUM_THREADS=1``, which the Makefile exports too.

OpenCV's own thread pool splits even a 128 x 96 image across the cores; the workers sleep
while PyBullet renders and must be woken for every call. One OpenCV thread per process
(``EnvConfig.opencv_threads``) is faster for the env step (see ``benchmarks/README.md``)
and leaves the other core to the second VecEnv worker.
"""

from __future__ import annotations

import cv2
from threadpoolctl import threadpool_limits


def _check_threads(threads: object) -> None:
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise ValueError(f"threads must be an integer >= 0, got {threads!r}")


def set_blas_threads(threads: int) -> None:
    """Use ``threads`` BLAS threads in this process from now on; 0 leaves them as they are.

    Raises:
        ValueError: ``threads`` is not an integer >= 0.
    """
    _check_threads(threads)
    if threads:
        threadpool_limits(limits=threads, user_api="blas")


def set_opencv_threads(threads: int) -> None:
    """Use ``threads`` OpenCV threads in this process from now on; 0 leaves them as they are.

    Raises:
        ValueError: ``threads`` is not an integer >= 0.
    """
    _check_threads(threads)
    if threads:
        cv2.setNumThreads(threads)
