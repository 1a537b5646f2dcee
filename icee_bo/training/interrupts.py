"""Signals during training: SIGTERM ends the run like Ctrl-C, a checkpoint being written holds
Ctrl-C back, and the final validation gives way to a second Ctrl-C."""

from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager
from typing import Callable

__all__ = ["sigint_deferred", "sigterm_flag", "final_validation", "CHECKPOINT_NEARLY_DONE"]

CHECKPOINT_NEARLY_DONE = "icee-bo: writing the checkpoint; it is nearly done"


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def sigterm_flag(enabled: bool = True):
    """Yield a list that a SIGTERM appends ``"SIGTERM"`` to (the loop stops at the end of its
    step), restoring the previous handler after. Outside the main thread, or not ``enabled``
    (ranks other than 0), no handler is installed and the list stays empty."""
    flag: list[str] = []
    previous = None
    if enabled and _main_thread():
        previous = signal.signal(signal.SIGTERM, lambda *_: flag.append("SIGTERM"))
    try:
        yield flag
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


@contextmanager
def sigint_deferred(message: str, give_way_after: int | None = None):
    """Hold Ctrl-C (SIGINT) back while the block runs: each one prints ``message``; the
    ``give_way_after``-th raises ``KeyboardInterrupt`` as usual (None: never). Outside the main
    thread signals cannot be handled, so the block just runs."""
    if not _main_thread():
        yield
        return
    count = 0

    def handler(*_):
        nonlocal count
        count += 1
        if give_way_after is not None and count >= give_way_after:
            raise KeyboardInterrupt
        print(message, file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def final_validation(validate: Callable[[dict], dict], record: dict, announcement: str,
                     announce: Callable[[str], None]) -> dict:
    """The announced last validation (so that ``best/`` exists): ``validate(record)``, or
    ``record`` itself when a second Ctrl-C skips it."""
    announce(announcement)
    try:
        with sigint_deferred("icee-bo: the final validation goes on (the checkpoint is saved); "
                             "press Ctrl-C again to skip it", give_way_after=2):
            return validate(record)
    except KeyboardInterrupt:
        print("icee-bo: final validation skipped; the checkpoint is saved", file=sys.stderr, flush=True)
        return record
