"""What a training run reports: the progress bar, ``metrics.jsonl`` (rank 0) and its throughput."""

from __future__ import annotations

import json
import math
import sys
import time

from icee_bo.training.run import METRICS, Run

__all__ = ["Progress", "RECORD_EVERY"]

RECORD_EVERY = 25  # steps between metric records (and the last step)


class Progress:
    """The progress bar (``show``, rank 0), the metrics file (rank 0) and the throughput counters."""

    def __init__(self, run: Run, show: bool):
        self.bar = None
        if show and run.rank == 0:
            from tqdm import tqdm

            self.bar = tqdm(total=run.cfg.steps, initial=run.start, dynamic_ncols=True)
        self.metrics = open(run.out / METRICS, "a") if run.rank == 0 else None
        self.t0 = time.time()
        self.data_time = self.model_time = 0.0
        self.seqs = 0

    def count(self, data_s: float, model_s: float, seqs: int) -> None:
        """Add one step's seconds (fetching data, on the model) and sequences."""
        self.data_time += data_s
        self.model_time += model_s
        self.seqs += seqs

    def throughput(self) -> dict:
        """Sequences per second and the share of the time spent fetching data."""
        el = max(1e-9, self.data_time + self.model_time)
        return {"seq_per_s": self.seqs / el, "data_share": self.data_time / el}

    def elapsed(self) -> float:
        return time.time() - self.t0

    def step_record(self, run: Run) -> dict | None:
        """The metric record of the step just done, every :data:`RECORD_EVERY` steps and at the last."""
        if run.step % RECORD_EVERY and run.step != run.cfg.steps:
            return None
        return {"step": run.step, "loss": run.loss, "lr": run.sched.get_last_lr()[0], **self.throughput(),
                "elapsed_s": self.elapsed()}

    def write(self, record: dict | None) -> None:
        """One line of ``metrics.jsonl`` (rank 0; nothing for None)."""
        if self.metrics is not None and record is not None:
            self.metrics.write(json.dumps(record) + "\n")
            self.metrics.flush()

    def advance(self, record: dict | None, loss: float) -> None:
        """One step on the bar, showing ``record``'s numbers when there is one."""
        if self.bar is None:
            return
        self.bar.update(1)
        if record is not None:
            self.bar.set_postfix(loss=f"{loss:.4f}", seq_s=f"{record.get('seq_per_s', 0):.0f}",
                                 val=f"{record.get('val_auc', math.nan):.4f}")

    def announce(self, message: str) -> None:
        """A line on stderr that does not break the bar."""
        if self.bar is not None:
            self.bar.write(message, file=sys.stderr)
        else:
            print(message, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        if self.metrics is not None:
            self.metrics.close()
