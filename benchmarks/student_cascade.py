"""Experiment (issue 20): a distilled one-block candidate path as the first stage of the 2-D route's own model.

The students of v10-s27067 (``configs/long/v22*-2d.toml``) were trained on its history encoder, frozen, so
their encoders are bitwise its own (checked here). A decision can then encode the history once, score every
candidate with the student's one candidate block, and let v10-s27067's two blocks score only the student's
``K`` best unevaluated candidates. Where the teacher's own choice is among those ``K``, the decision is the
teacher's. ``run`` plays the cascade on a 2-D suite's committed tasks, seeds and first points (as the other
decision-rule experiments, ``experiment_runs.py``) and records in every decision whether its choice is the
teacher's full-pool argmax; ``table`` sets the runs against the committed default run by run; ``time`` is an
interleaved A/B of one decision (d = 2, N = 1,024, t = 50) against the shipped exact path.

    python benchmarks/student_cascade.py run --student models/v22d-one-block-longer-2d --k 32 --suite gp-d2 --budget 50
    python benchmarks/student_cascade.py table --student models/v22d-one-block-longer-2d --k 32
    python benchmarks/student_cascade.py time --student models/v22d-one-block-longer-2d --k 32
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from experiment_runs import ROOT, paired_table, run_suite
from icee_bo import Optimizer
from icee_bo.checkpoints import load_model
from icee_bo.decision import CandidateScorer, scoring_context

ENCODER = ("hist_embed.", "null", "hist_blocks.", "ln_mem.")


class StudentCascade(Optimizer):
    """The shipped default whose 2-D route model (the teacher) scores only the student's ``k`` best
    unevaluated candidates; every other route and batch decision is the default's own."""

    def __init__(self, student: str, k: int):
        super().__init__()
        self.student, self.k = load_model(student).eval(), k
        self.agree = self.decisions = 0
        self._students: dict[int, CandidateScorer] = {}

    def prepare(self, X, cat=None):
        state = super().prepare(X, cat)
        teacher, student = state.model.state_dict(), self.student.state_dict()
        if int(state.d.max()) == 2 and state.cat is None:  # the 2-D route (candidates are padded to d_max)
            same = [torch.equal(teacher[n], student[n]) for n in teacher if n.startswith(ENCODER)]
            if not (same and all(same)):
                raise ValueError("the student's history encoder is not the 2-D route model's")
            self._students[id(state)] = CandidateScorer(self.student, state.x[:, :, :2], acquisition="ei", threads=state.threads)
        return state

    def cascade_scores(self, state, index, y):
        """``(N,)`` scores whose argmax over the free candidates is the cascade's choice: the teacher's on the
        student's ``k`` best free ones (``index``: evaluated), the student's (30 nats lower) elsewhere."""
        st = self._students[id(state)]
        m, s = state.model, st.model
        idx = torch.as_tensor(np.asarray(index), dtype=torch.long).view(1, -1)
        yh = torch.as_tensor(np.asarray(y, dtype=np.float64)).view(1, -1)
        xh = state.x[:, idx[0]]
        with scoring_context(state.threads):
            memory, key_mask = m.encode_history(xh, yh, torch.ones(yh.shape, dtype=torch.bool), state.d)
            first = s.log_policy(s.score(st.q, st.x, memory, key_mask, xh, st.d, None, st.queries[0]), "ei")
            first = first.scatter(1, idx, -torch.inf)
            top = torch.topk(first, min(self.k, first.shape[1] - idx.shape[1]), dim=1).indices  # (1, k)
            full = m.log_policy(m.score(state.q[:, top[0]], state.x[:, top[0]], memory, key_mask, xh, state.d),
                                state.acquisition)
            out = first - (first.amax() - full.amin() + 30.0)
            return out.scatter(1, top, full)[0]

    def propose(self, state, history, q, rng):
        if id(state) not in self._students or q != 1 or len(history.pending):
            return super().propose(state, history, q, rng)
        excl = torch.as_tensor(history.excluded)
        mine = self.cascade_scores(state, history.index, history.y).masked_fill(excl, -torch.inf)
        exact = self.log_scores(state, history.index, history.y).masked_fill(excl, -torch.inf)
        choice = int(torch.argmax(mine))
        self.decisions += 1
        self.agree += int(choice == int(torch.argmax(exact)))
        return np.array([choice])


def _folder(student: str, k: int) -> Path:
    return ROOT / "experiments" / f"student-{Path(student).name}-k{k}"


def _time(student: str, k: int, repeats: int = 300) -> str:
    rng = np.random.default_rng(0)
    X = rng.random((1024, 2))
    y = np.sin(6 * X).sum(1)
    opt = StudentCascade(student, k)
    state = opt.prepare(X)
    index = rng.choice(1024, size=50, replace=False)
    ts: dict[bool, list[float]] = {True: [], False: []}
    last: dict[bool, torch.Tensor] = {}
    for i in range(repeats):
        for cascade in ((True, False) if i % 2 else (False, True)):
            t0 = time.perf_counter()
            s = opt.cascade_scores(state, index, y[index]) if cascade else opt.log_scores(state, index, y[index])
            ts[cascade].append(time.perf_counter() - t0)
            last[cascade] = s
    free = torch.ones(1024, dtype=torch.bool)
    free[torch.as_tensor(index)] = False
    same = len({int(torch.argmax(last[c].masked_fill(~free, -torch.inf))) for c in (True, False)}) == 1
    a, b = (1e3 * float(np.median(ts[c])) for c in (False, True))
    return (f"| d = 2, N = 1,024, t = 50, {state.threads} thread(s): exact {a:.2f} ms, cascade (k = {k}) {b:.2f} ms, "
            f"{a / b:.2f}x; same choice: {'yes' if same else 'no'} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("cmd", choices=["run", "table", "time"])
    p.add_argument("--student", required=True)
    p.add_argument("--k", type=int, default=32)
    p.add_argument("--suite")
    p.add_argument("--budget", type=int, default=50)
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    a = p.parse_args()
    torch.set_num_threads(1)
    folder = _folder(a.student, a.k)
    if a.cmd == "run":
        opt = StudentCascade(a.student, a.k)
        run_suite(opt, a.suite, a.budget, a.seeds, folder / f"{a.suite}.json")
        (folder / "agreement").mkdir(exist_ok=True)  # beside the runs, out of paired_table's <suite>.json
        (folder / "agreement" / f"{a.suite}.json").write_text(json.dumps({"decisions": opt.decisions, "teachers_choice": opt.agree}))
        print(f"{a.suite}: the cascade chose the teacher's own choice in {opt.agree} of {opt.decisions} decisions")
    elif a.cmd == "table":
        print(paired_table(folder, f"cascade k={a.k}"))
        for f in sorted((folder / "agreement").glob("*.json")):
            r = json.loads(f.read_text())
            print(f"- {f.stem}: the teacher's own choice in {r['teachers_choice']} of {r['decisions']} decisions")
    else:
        print(_time(a.student, a.k))


if __name__ == "__main__":
    main()
