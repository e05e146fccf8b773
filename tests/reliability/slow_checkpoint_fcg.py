"""The real ``fcg`` CLI with a slow checkpoint write, so a test can SIGKILL inside that window.

A checkpoint of the toy net is written in about a millisecond; a random kill almost never lands
there. This wrapper writes the first half of every checkpoint, sleeps ``FCG_TEST_CHECKPOINT_DELAY_S``
(default 0.5 s) and then writes the rest, all through the unchanged ``atomic_open``; the test kills
while the temp file ``checkpoints/.ckpt-*.tmp`` exists. Usage: ``python slow_checkpoint_fcg.py train ...``.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time

import fcg.train.checkpoint as checkpoint
from fcg.cli import main

DELAY_S = float(os.environ.get("FCG_TEST_CHECKPOINT_DELAY_S", "0.5"))
_atomic_open = checkpoint.atomic_open


class _SlowHandle:
    def __init__(self, handle):
        self._handle = handle

    def write(self, data: bytes) -> int:
        half = len(data) // 2
        self._handle.write(data[:half])
        self._handle.flush()
        time.sleep(DELAY_S)
        self._handle.write(data[half:])
        return len(data)


@contextlib.contextmanager
def _slow_atomic_open(path, mode="w"):
    with _atomic_open(path, mode) as handle:
        yield _SlowHandle(handle)


checkpoint.atomic_open = _slow_atomic_open

if __name__ == "__main__":
    sys.argv[0] = "fcg"
    main(sys.argv[1:])
