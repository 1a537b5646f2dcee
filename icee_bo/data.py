"""Training data: the one module that turns tasks or logged trajectories into batches.

A *task sampler* (a prior) is a callable ``(batch_size, n, gen) -> TaskBatch``:
:class:`~icee_bo.priors.GPPrior` and :class:`~icee_bo.priors.TablePrior` are two. A *batch
source* is a callable ``step -> Batch``, deterministic in ``(seed, step)`` so that a resumed
run sees exactly the same data: :func:`prior_batches` wraps a task sampler,
:func:`logged_batches` wraps logged trajectories. :func:`icee_bo.training.train` takes one
batch source, which is its only way to swap data.

Dense targets, per query candidate ``a`` of a history ``H`` with incumbent ``y*``:

* ``target``: the counterfactual return-to-go ``1[y(a) < y*]`` (``targets="sampled"``),
  or its exact posterior expectation ``PI(a | H, θ)`` under the task's true
  hyperparameters θ (``targets="exact"``, GP tasks, also under an output warp, which keeps the
  values' order: the PI of the unwarped values; the others keep the sampled label). Both have
  the same expectation given ``H``; the exact one has far less variance (Rao-Blackwellisation).
  ``targets="exact-latent"`` labels noisy GP tasks by the latent function instead: ``P(f(a) < min_j
  E[f(x_j) | H])``, the plug-in incumbent of noisy BO, where ``"exact"`` asks whether the next *observed*
  value beats the lowest observed one, a lucky draw under noise, which rewards staying near it.
* ``improvement``: the graded return-to-go ``max(0, y* - y(a))`` (or its exact expectation,
  ``EI(a | H, θ)``) in units of the history's standard deviation
  (:func:`icee_bo.model.value_scale`), the EI head's target; ``imp_weight`` per sequence
  ``s^2 / (s^2 + var_pool)`` keeps short histories (tiny ``s``) from dominating the loss.
* ``pred_mean``, ``pred_std``: the predictive head's target (:mod:`icee_bo.bar_distribution`), the
  distribution of the observed ``u(a) = (y(a) - y*) / s``: the exact posterior predictive's mean and
  standard deviation in those units where the labels are exact, else the sampled ``u(a)`` and 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import torch

from icee_bo.labels import importance_weights, improvement_targets, return_to_go
from icee_bo.model import value_scale
from icee_bo.policies import rollout
from icee_bo.priors import GPPrior, TaskBatch, exact_expected_improvement, posterior_predictive

__all__ = ["Batch", "TaskSampler", "BatchSource", "data_generator", "make_batch", "prior_batches",
           "logged_batch", "logged_batches"]

TaskSampler = Callable[[int, int, torch.Generator], TaskBatch]  # (batch_size, n, gen) -> tasks


@dataclass
class Batch:
    """S training sequences (histories), each with query candidates and their labels.

    Attributes:
        xh: ``(S, T, D)`` history points; yh: ``(S, T)`` values; valid: ``(S, T)`` mask;
        d: ``(S,)``; xq: ``(S, Q, D)`` query candidates; q_valid: ``(S, Q)``;
        target: ``(S, Q)`` dense PI labels; improvement: ``(S, Q)`` dense EI labels and
        imp_weight: ``(S,)`` their per-sequence weight; exact: ``(S,)`` bool, True where the
        labels are exact posterior expectations (dense objective); pred_mean, pred_std: ``(S, Q)``
        the predictive head's normal target (std 0: a sampled value); action: ``(S,)``
        position in the queries of the action taken (sparse; queries are then all
        candidates); c: ``(S,)`` its return-to-go; weight: ``(S,)`` its importance weight;
        cat: ``(S, D)`` bool categorical dimensions, or None when there are none.
    """

    xh: torch.Tensor
    yh: torch.Tensor
    valid: torch.Tensor
    d: torch.Tensor
    xq: torch.Tensor
    q_valid: torch.Tensor
    target: torch.Tensor | None = None
    improvement: torch.Tensor | None = None
    imp_weight: torch.Tensor | None = None
    exact: torch.Tensor | None = None
    pred_mean: torch.Tensor | None = None
    pred_std: torch.Tensor | None = None
    action: torch.Tensor | None = None
    c: torch.Tensor | None = None
    weight: torch.Tensor | None = None
    cat: torch.Tensor | None = None

    def to(self, device) -> "Batch":
        return Batch(**{k: (v.to(device) if isinstance(v, torch.Tensor) else v) for k, v in self.__dict__.items()})

    def rows(self, sl: slice) -> "Batch":
        return Batch(**{k: (v[sl] if isinstance(v, torch.Tensor) else v) for k, v in self.__dict__.items()})


BatchSource = Callable[[int], Batch]  # step -> Batch


def data_generator(seed: int, step: int) -> torch.Generator:
    """The random stream of training step ``step``: a function of (seed, step) only."""
    return torch.Generator().manual_seed((seed * 1_000_003 + step) % (2**63 - 1))


def _latent_plug_in(xh, yh, valid, var, inc, m_h, gp) -> tuple[torch.Tensor, torch.Tensor]:
    """For ``targets="exact-latent"``: on noisy tasks, the variance of the latent ``f(a)`` (the noise variance
    taken out of the observed value's ``var`` ``(S, Q)``) and the plug-in incumbent ``min_j E[f(x_j) | H]``
    ``(S,)`` (the posterior mean at the evaluated points, ``m_h`` their prior mean) instead of ``inc``, the
    lowest observed value; noise-free tasks keep both. ``gp``: the kernel arguments of ``posterior_predictive``."""
    nv = gp[3].to(torch.float64).square()
    noisy = nv > 0
    mean_h, _ = posterior_predictive(xh, yh, valid, xh, *gp)
    plug_in = torch.where(valid, mean_h + m_h, math.inf).min(-1).values
    latent_var = (var - nv.unsqueeze(1)).clamp_min(1e-12 * gp[1].to(torch.float64).unsqueeze(1))
    return torch.where(noisy.unsqueeze(1), latent_var, var), torch.where(noisy, plug_in, inc)


def _dense_labels(tasks: TaskBatch, qi: torch.Tensor, hist_idx: torch.Tensor, xq: torch.Tensor, xh: torch.Tensor,
                  yh: torch.Tensor, valid: torch.Tensor, incumbent: torch.Tensor, exact: bool,
                  latent: bool = False) -> tuple[torch.Tensor, ...]:
    """PI, EI and predictive labels of the queries ``qi`` ``(B, P, Q)`` (histories ``hist_idx``
    ``(B, P, T)``); see the module docstring."""
    B, P, Q = qi.shape
    S = B * P
    y_q = tasks.y.unsqueeze(1).expand(B, P, -1).gather(-1, qi).reshape(S, Q).double()
    inc = incumbent.reshape(S).double()
    target = improvement_targets(y_q, inc)
    gain = (inc.unsqueeze(1) - y_q).clamp_min(0.0)
    pi_exact = tasks.exact if tasks.pi_exact is None else tasks.pi_exact
    if exact and bool(pi_exact.any()):
        rep = lambda v: v.unsqueeze(1).expand(B, P, *v.shape[1:]).reshape(S, *v.shape[1:])
        yh_gp, inc_gp = yh, inc
        if tasks.y_unwarped is not None:  # the GP's own values: the warp kept their order, so PI is theirs
            yh_gp = tasks.y_unwarped.unsqueeze(1).expand(B, P, -1).gather(-1, hist_idx).reshape(S, -1)
            inc_gp = torch.where(valid, yh_gp.double(), math.inf).min(-1).values
        if tasks.latent is not None:  # the kernel's own coordinates (after the input warp)
            D = tasks.latent.shape[-1]
            lat = tasks.latent.unsqueeze(1).expand(B, P, -1, D)
            xh = lat.gather(2, hist_idx.unsqueeze(-1).expand(-1, -1, -1, D)).reshape(S, -1, D)
            xq = lat.gather(2, qi.unsqueeze(-1).expand(-1, -1, -1, D)).reshape(S, Q, D)
        m_h = m_q = 0.0
        if tasks.mean is not None:  # the task's known prior mean: the posterior is that of y - mean
            m = tasks.mean.unsqueeze(1).expand(B, P, -1)
            m_h = m.gather(-1, hist_idx).reshape(S, -1)
            m_q = m.gather(-1, qi).reshape(S, Q)
        gp = (rep(tasks.lengthscale), rep(tasks.outputscale), rep(tasks.kernel), rep(tasks.noise_std),
              None if tasks.cat is None else rep(tasks.cat))
        mean, var = posterior_predictive(xh, yh_gp - m_h, valid, xq, *gp)
        mean = mean + m_q
        var_pi, inc_pi = _latent_plug_in(xh, yh_gp - m_h, valid, var, inc_gp, m_h, gp) if latent else (var, inc_gp)
        pi, ei = exact_expected_improvement(mean, var_pi, inc_pi)  # the predictive head keeps the observed var
        use = rep(tasks.exact).unsqueeze(1)
        target, gain = torch.where(rep(pi_exact).unsqueeze(1), pi, target), torch.where(use, ei, gain)
        centre, spread = torch.where(use, mean, y_q), torch.where(use, var.sqrt(), 0.0)
        exact_rows = use.squeeze(1)
    else:
        centre, spread = y_q, torch.zeros_like(y_q)
        exact_rows = torch.zeros(S, dtype=torch.bool)
    scale = value_scale(yh, valid)  # (S, 1) float64
    pred_mean, pred_std = (centre - inc.unsqueeze(1)) / scale, spread / scale
    pool_var = tasks.y.double().var(1).clamp_min(1e-12)  # (B,)
    pool_var = pool_var.unsqueeze(1).expand(B, P).reshape(S, 1)
    imp_weight = (scale.square() / (scale.square() + pool_var)).squeeze(1)
    return target.float(), (gain / scale).float(), imp_weight.float(), exact_rows, pred_mean.float(), pred_std.float()


def make_batch(cfg, step: int, sampler: TaskSampler | None = None) -> Batch:
    """Build step ``step``'s batch from a task sampler (deterministic in (cfg.seed, step)).

    Args:
        cfg: a :class:`~icee_bo.config.TrainConfig`.
        step: the step; seeds the data.
        sampler: draws the tasks; default ``GPPrior(cfg.prior)``.
    """
    gen = data_generator(cfg.seed, step)
    n = int(torch.randint(cfg.n_range[0], cfg.n_range[1] + 1, (1,), generator=gen))
    tasks = (sampler or GPPrior(cfg.prior))(cfg.batch_size, n, gen)
    B, N, D = tasks.x.shape
    P = cfg.prefixes
    # this step's longest history: t_max, t_max/2 or t_max/4 (short steps are cheap)
    frac = (1.0, 0.5, 0.25)[int(torch.multinomial(torch.tensor([0.3, 0.4, 0.3]), 1, generator=gen))]
    t_cap = max(1, min(round(cfg.t_max * frac), N - 1))
    # history lengths in [1, t_cap], skewed towards short histories
    t = 1 + torch.floor((t_cap - 1) * torch.rand(B, P, generator=gen) ** 1.2).long()  # (B, P)
    T = int(t.max())
    traj = rollout(tasks, cfg.policy, T + 1, gen)  # one more step: the sparse objective's action
    hist = traj.index[:, :T]  # (B, T)
    xh = tasks.x.gather(1, hist.unsqueeze(-1).expand(-1, -1, D))  # (B, T, D)
    valid = torch.arange(T).view(1, 1, T) < t.unsqueeze(-1)  # (B, P, T)
    S = B * P
    rep = lambda v: v.unsqueeze(1).expand(B, P, *v.shape[1:]).reshape(S, *v.shape[1:])  # (B, ...) -> (S, ...)
    yh = traj.y[:, :T]
    incumbent = torch.where(valid, yh.unsqueeze(1), math.inf).min(-1).values  # (B, P)
    evaluated = torch.zeros(B, P, N, dtype=torch.bool)
    evaluated.scatter_(2, hist.unsqueeze(1).expand(B, P, T), valid)
    batch = Batch(xh=rep(xh), yh=rep(yh), valid=valid.reshape(S, T), d=rep(tasks.d), xq=None, q_valid=None,
                  cat=None if tasks.cat is None else rep(tasks.cat))
    if cfg.objective == "dense":
        Q = min(cfg.queries, N)
        keys = torch.rand(B, P, N, generator=gen).masked_fill(evaluated, 2.0)
        qi = keys.topk(Q, dim=-1, largest=False).indices  # (B, P, Q) uniform among unevaluated
        batch.q_valid = (keys.gather(-1, qi) < 2.0).reshape(S, Q)
        # (B, N, D) -> (B, P, N, D) -> the queries' rows (B, P, Q, D) -> (S, Q, D)
        batch.xq = tasks.x.unsqueeze(1).expand(B, P, N, D).gather(2, qi.unsqueeze(-1).expand(-1, -1, -1, D)).reshape(S, Q, D)
        batch.target, batch.improvement, batch.imp_weight, batch.exact, batch.pred_mean, batch.pred_std = _dense_labels(
            tasks, qi, hist.unsqueeze(1).expand(B, P, T), batch.xq, batch.xh, batch.yh, batch.valid, incumbent,
            cfg.targets.startswith("exact"), cfg.targets == "exact-latent")
    else:
        batch.xq = rep(tasks.x)
        batch.q_valid = ~evaluated.reshape(S, N)
        batch.action = traj.index.gather(1, t).reshape(S)  # the (t+1)-th action
        batch.c = return_to_go(traj.y).gather(1, t).reshape(S)
        prob = traj.prob.gather(1, t)
        if cfg.weighting == "importance":
            batch.weight = importance_weights(prob, traj.n_remaining.gather(1, t)).reshape(S)
        else:
            batch.weight = torch.ones(S)
    return batch


def prior_batches(cfg, sampler: TaskSampler | None = None) -> BatchSource:
    """``step -> make_batch(cfg, step, sampler)``: the batch source of a prior."""
    return lambda step: make_batch(cfg, step, sampler)


def logged_batch(logs: list, cfg, step: int) -> Batch:
    """A sparse-objective batch from validated logs (deterministic in (cfg.seed, step)).

    Each of ``cfg.batch_size`` drawn trajectories gives ``cfg.prefixes`` steps t: the
    history is its first t evaluations, the action the (t+1)-th, with its return-to-go
    and weight ``U(a)/π(a)`` (``cfg.weighting="importance"``) or 1 (``"none"``).

    Args:
        logs: :class:`~icee_bo.logged_trajectories.LoggedTrajectory` list, validated.
        cfg: a :class:`~icee_bo.config.TrainConfig`; step: the step.
    """
    gen = data_generator(cfg.seed, step)
    B, P, D = cfg.batch_size, cfg.prefixes, cfg.model.d_max
    which = torch.randint(0, len(logs), (B,), generator=gen).tolist()
    rows = [(logs[w], int(torch.randint(1, min(len(logs[w].index), cfg.t_max + 1), (1,), generator=gen)))
            for w in which for _ in range(P)]
    S = len(rows)
    T = max(t for _, t in rows)
    N = max(len(tr.candidates) for tr, _ in rows)
    xh, yh = torch.zeros(S, T, D), torch.zeros(S, T)
    valid = torch.zeros(S, T, dtype=torch.bool)
    xq, q_valid = torch.zeros(S, N, D), torch.zeros(S, N, dtype=torch.bool)
    d, action, c = (torch.zeros(S, dtype=torch.long) for _ in range(3))
    weight = torch.ones(S)
    for s, (tr, t) in enumerate(rows):
        n, dim = tr.candidates.shape
        X = torch.as_tensor(tr.candidates, dtype=torch.float32)
        xh[s, :t, :dim] = X[tr.index[:t]]
        yh[s, :t] = torch.as_tensor(tr.y[:t], dtype=torch.float32)
        valid[s, :t] = True
        xq[s, :n, :dim] = X
        q_valid[s, :n] = True
        q_valid[s, tr.index[:t]] = False
        d[s], action[s] = dim, int(tr.index[t])
        c[s] = return_to_go(torch.as_tensor(tr.y[: t + 1]))[-1]
        if cfg.weighting == "importance" and tr.prob is not None:
            weight[s] = importance_weights(torch.tensor(tr.prob[t]), torch.tensor(n - t))
    return Batch(xh=xh, yh=yh, valid=valid, d=d, xq=xq, q_valid=q_valid, action=action, c=c, weight=weight)


def logged_batches(logs: list, cfg) -> BatchSource:
    """``step -> logged_batch(logs, cfg, step)``: the batch source of logged trajectories."""
    return lambda step: logged_batch(logs, cfg, step)
