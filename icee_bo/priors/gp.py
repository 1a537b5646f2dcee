"""GP prior over functions on a discrete candidate set.

A prior is one function, :func:`sample_gp_tasks`, that returns a :class:`TaskBatch`. The
kernels are in :mod:`icee_bo.priors.kernels`; the exact posterior of a task, with its PI and EI,
in :mod:`icee_bo.priors.posterior`.
Tasks are seeded from a ``torch.Generator`` so that a training run can derive its data
stream from ``(seed, step)`` and a resumed run sees exactly the same data.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch

from icee_bo.errors import ConfigError
from icee_bo.priors.designs import DEFAULT_DESIGNS, DESIGNS, candidates
from icee_bo.priors.kernels import KERNELS, kernel_matrix, robust_cholesky
from icee_bo.priors.transforms import bowl_mean, input_warp, log_uniform, output_warp, quantize

__all__ = ["GPPriorConfig", "GPPrior", "TaskBatch", "sample_gp_tasks", "robust_cholesky", "kernel_matrix", "KERNELS"]



@dataclass(frozen=True)
class GPPriorConfig:
    """Distribution of GP tasks.

    Attributes:
        d_min, d_max: range of input dimensions (inclusive); inputs are zero-padded to
            ``pad_to`` dimensions.
        pad_to: padded input width (the model's ``d_max``).
        kernels: kernel families drawn uniformly per task (:data:`KERNELS`; an ``"-additive"``
            one makes ``f`` a sum of one-dimensional functions, each coordinate's own GP).
        lengthscale_range: per-task base lengthscale, log-uniform in this range and
            multiplied by ``sqrt(d)`` (inputs live in the unit cube).
        lengthscale_spread: each dimension's lengthscale is the base times a log-uniform
            factor in ``[1/spread, spread]``.
        outputscale_range: kernel variance, log-uniform.
        noise_prob: probability that a task has observation noise.
        noise_range: noise standard deviation relative to ``sqrt(outputscale)``, log-uniform.
        designs: candidate designs drawn uniformly per task.
        warp_prob: probability that a task's values pass through a random monotone warp
            (skewed objectives such as HPO losses). The warp maps the task's values to
            [0, 1] by their range and applies a Kumaraswamy CDF ``1 - (1 - u^a)^b`` with
            ``a, b`` log-uniform in ``[1/warp_strength, warp_strength]``; with ``a = b = 1``
            it is the identity. Observed values are warped the same way as ``f``.
        warp_strength: see ``warp_prob`` (>= 1).
        tail_warp_prob: probability that a task's values pass through ``expm1(lam z) / lam`` of their
            z-scores (after any ``warp_prob`` warp), ``|lam|`` log-uniform in ``tail_warp_range`` and its
            sign fair: values spanning decades (``lam > 0``, as Rosenbrock's) or a few narrow, deep wells
            far below the rest (``lam < 0``, as Ackley's), which a GP's Gaussian values never show.
        tail_warp_range: see ``tail_warp_prob``.
        irrelevant_prob: per task, each active dimension is irrelevant with this probability
            (its lengthscale is multiplied by 1000, so ``f`` hardly varies along it), as in
            real search spaces where a few hyperparameters matter; at least one stays relevant.
        input_warp_prob: per task, each dimension's coordinates pass through a Kumaraswamy
            CDF ``1 - (1 - u^a)^b`` (``a, b`` log-uniform in ``[1/input_warp_strength,
            input_warp_strength]``) before the kernel: a log-scaled or saturating parameter.
            The task keeps the kernel's coordinates (``TaskBatch.latent``), so its exact
            posterior stays known.
        input_warp_strength: see ``input_warp_prob`` (>= 1).
        heavy_noise_prob: probability that a noisy task's noise is Student-t with 3 degrees
            of freedom (outliers) instead of Gaussian; its posterior is then not Gaussian,
            so ``exact`` is False for it.
        sum_kernel_prob: probability that ``f`` is a sum of two independent draws, the
            second with a 4x shorter lengthscale and a 0.1-0.5x output scale (structure at
            two scales); ``exact`` is False for it.

        bowl_prob: probability that ``f`` has a known, non-zero prior mean: a quadratic bowl
            ``m(z) = A * sum_i w_i (z_i - c_i)^2`` on the kernel's coordinates, with the centre
            ``c`` uniform in ``bowl_centre_range^d`` (outside the cube it is a global trend towards a
            face or corner), weights ``w_i`` log-uniform in ``[0.1, 1]`` (0 on irrelevant and
            categorical dimensions) normalised to sum 1, and amplitude ``A`` log-uniform in
            ``bowl_amplitude`` times ``sqrt(outputscale)``. Test functions such as Rosenbrock, Griewank or Ackley
            are a bowl plus ripples, which a zero-mean GP draw rarely is. The mean is part of
            the task's stated prior (``TaskBatch.mean``), so its posterior stays exact.
        bowl_amplitude: see ``bowl_prob``.
        bowl_basins: the number of basins of a task's bowl, uniform in this range (inclusive): the mean is
            ``A * min_k sum_i w_i (z_i - c_ki)^2``, the lowest of ``k`` quadratics of the same weights with
            centres drawn as the single bowl's. Every basin bottoms out at 0, so which one holds the optimum is
            the GP draw's to decide, as in Shekel's or Styblinski-Tang's functions, and a first incumbent in
            one basin says little about the others. The mean is still known, so the posterior stays exact.
        quantize_prob: probability that a task's values (noise-free and observed) are rounded down to ``K``
            equal steps of its observed range, ``K`` log-uniform in ``quantize_levels`` (inclusive): plateaus of
            tied values, as a cross-validated score makes (:func:`icee_bo.priors.transforms.quantize`); these
            tasks' labels are sampled, with ties not counted as improvements.
        quantize_levels: see ``quantize_prob``.
        bowl_centre_range: see ``bowl_prob``. The default ``(-0.5, 1.5)`` puts the centre outside the cube
            along some coordinate in all but ``0.5^d`` of the bowls, so their minimum lies on a face; ``(0, 1)``
            keeps it inside, as where a search space's bounds were set around the optimum.
        categorical_prob: in the ``"table"`` and ``"levels"`` designs, each grid dimension is categorical with
            this probability: its levels (codes ``k / (L - 1)``) have no order, and the kernel
            sees only whether two levels match (a mismatch adds ``1 / lengthscale^2`` to the
            squared distance: the overlap kernel inside the RBF/Matérn form). ``TaskBatch.cat``
            flags these dimensions; their posterior stays exact.
        d_skew: dimensions are drawn with probability proportional to ``d^-d_skew`` over
            ``d_min..d_max`` (0: uniform), so a wide range keeps enough low-dimensional tasks.

    The ``"table"`` design looks like an HPO table: each dimension is, with probability
    0.6, a grid of 2-8 evenly spaced levels (ordinal, or categorical, see above), else
    continuous; rows repeat coordinates along every grid dimension. The ``"levels"`` design is a table
    whose every dimension is such a grid, as in an architecture search space of operation choices
    (NAS-Bench-201: six columns of five unordered levels); with ``categorical_prob`` near 1 most of its
    tasks are wholly categorical.
    """

    d_min: int = 1
    d_max: int = 8
    pad_to: int = 8
    kernels: tuple[str, ...] = ("rbf", "matern52")
    lengthscale_range: tuple[float, float] = (0.07, 0.5)
    lengthscale_spread: float = 1.5
    outputscale_range: tuple[float, float] = (0.5, 2.0)
    noise_prob: float = 0.0
    noise_range: tuple[float, float] = (1e-3, 0.1)
    designs: tuple[str, ...] = DEFAULT_DESIGNS
    warp_prob: float = 0.0
    warp_strength: float = 3.0
    tail_warp_prob: float = 0.0
    tail_warp_range: tuple[float, float] = (0.3, 1.2)
    irrelevant_prob: float = 0.0
    input_warp_prob: float = 0.0
    input_warp_strength: float = 3.0
    heavy_noise_prob: float = 0.0
    sum_kernel_prob: float = 0.0
    categorical_prob: float = 0.0
    d_skew: float = 0.0
    bowl_prob: float = 0.0
    bowl_amplitude: tuple[float, float] = (0.5, 8.0)
    bowl_basins: tuple[int, int] = (1, 1)
    bowl_centre_range: tuple[float, float] = (-0.5, 1.5)
    quantize_prob: float = 0.0
    quantize_levels: tuple[int, int] = (8, 64)

    def __post_init__(self) -> None:
        if not 1 <= self.d_min <= self.d_max <= self.pad_to:
            raise ConfigError(
                f"Need 1 <= d_min <= d_max <= pad_to, got {self.d_min=}, {self.d_max=}, {self.pad_to=}"
            )
        for k in self.kernels:
            if k not in KERNELS:
                raise ConfigError(f"Unknown kernel {k!r}; valid kernels are {KERNELS}")
        for k in self.designs:
            if k not in DESIGNS:
                raise ConfigError(f"Unknown design {k!r}; valid designs are {DESIGNS}")
        for name in ("lengthscale_range", "outputscale_range", "noise_range", "bowl_amplitude", "tail_warp_range"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ConfigError(f"{name} must satisfy 0 < low <= high, got {(lo, hi)}")
        if not 0.0 <= self.noise_prob <= 1.0:
            raise ConfigError(f"noise_prob must be in [0, 1], got {self.noise_prob}")
        for name in ("warp_prob", "tail_warp_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("warp_strength", "input_warp_strength"):
            if not getattr(self, name) >= 1.0:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not (math.isfinite(self.d_skew) and self.d_skew >= 0):
            raise ConfigError(f"d_skew must be a finite number >= 0, got {self.d_skew}")
        for name in ("irrelevant_prob", "input_warp_prob", "heavy_noise_prob", "sum_kernel_prob", "categorical_prob",
                     "bowl_prob", "quantize_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.lengthscale_spread < 1.0:
            raise ConfigError(f"lengthscale_spread must be >= 1, got {self.lengthscale_spread}")
        if not 2 <= self.quantize_levels[0] <= self.quantize_levels[1]:
            raise ConfigError(f"quantize_levels must satisfy 2 <= low <= high, got {self.quantize_levels}")
        if not 1 <= self.bowl_basins[0] <= self.bowl_basins[1]:
            raise ConfigError(f"bowl_basins must satisfy 1 <= low <= high, got {self.bowl_basins}")
        if not self.bowl_centre_range[0] <= self.bowl_centre_range[1]:
            raise ConfigError(f"bowl_centre_range must satisfy low <= high, got {self.bowl_centre_range}")


@dataclass
class TaskBatch:
    """A batch of B tasks over N candidates each.

    Attributes:
        x: ``(B, N, pad_to)`` float32 candidates in the unit cube, zero beyond ``d``.
        f: ``(B, N)`` float32 noise-free function values.
        y: ``(B, N)`` float32 observed values (``f`` plus the task's noise, one draw per
            candidate; equal to ``f`` for noise-free tasks).
        d: ``(B,)`` int64 active input dimensions.
        lengthscale: ``(B, pad_to)`` float64 lengthscales (inactive dims: inf).
        outputscale: ``(B,)`` float64.
        noise_std: ``(B,)`` float64.
        kernel: ``(B,)`` int64 index into :data:`KERNELS`.
        exact: ``(B,)`` bool, True where the task is a draw from a GP with exactly these
            hyperparameters (no output warp, Gaussian noise, one kernel), so its posterior
            is known in closed form.
        y_unwarped: ``(B, N)`` float32 observed values before the output warp, or None when no
            task is warped (then they are ``y``).
        pi_exact: ``(B,)`` bool, True where ``y_unwarped`` is a draw from the stated GP: an output
            warp is strictly increasing and keeps which values improve, so the PI label stays
            exact (from the posterior of ``y_unwarped``) where the EI and predictive ones do not;
            None means ``exact``.
        latent: ``(B, N, pad_to)`` float32 coordinates the kernel was evaluated on (``x``
            after the input warp), or None when they equal ``x``.
        cat: ``(B, pad_to)`` bool flags of categorical dimensions (compared by match/mismatch),
            or None when no dimension is.
        mean: ``(B, N)`` float64 prior mean of ``f`` at each candidate (before any output
            warp), or None when it is zero for every task; the exact posterior is that of
            ``f - mean``.
    """

    x: torch.Tensor
    f: torch.Tensor
    y: torch.Tensor
    d: torch.Tensor
    lengthscale: torch.Tensor
    outputscale: torch.Tensor
    noise_std: torch.Tensor
    kernel: torch.Tensor
    exact: torch.Tensor
    latent: torch.Tensor | None = None
    cat: torch.Tensor | None = None
    mean: torch.Tensor | None = None
    y_unwarped: torch.Tensor | None = None
    pi_exact: torch.Tensor | None = None

    @staticmethod
    def concat(parts: list["TaskBatch"]) -> "TaskBatch":
        """One batch of the tasks of ``parts`` (same N and ``pad_to``), in order."""
        def cat(name):
            vals = [getattr(p, name) for p in parts]
            if all(v is None for v in vals):
                return None
            if name == "latent":  # a part without an input warp: its latent coordinates are x
                vals = [p.x if v is None else v for p, v in zip(parts, vals)]
            if name == "cat":  # a part without categorical dimensions: all False
                vals = [torch.zeros(p.x.shape[0], p.x.shape[2], dtype=torch.bool) if v is None else v
                        for p, v in zip(parts, vals)]
            if name in ("y_unwarped", "pi_exact"):  # a part without an output warp: y, exact
                vals = [(p.y if name == "y_unwarped" else p.exact) if v is None else v for p, v in zip(parts, vals)]
            if name == "mean":  # a part without a prior mean: zero
                vals = [torch.zeros(p.f.shape, dtype=torch.float64) if v is None else v for p, v in zip(parts, vals)]
            return torch.cat(vals)
        return TaskBatch(**{f.name: cat(f.name) for f in dataclasses.fields(TaskBatch)})


def sample_gp_tasks(cfg: GPPriorConfig, batch_size: int, n: int, gen: torch.Generator) -> TaskBatch:
    """Draw ``batch_size`` functions from the GP prior, each on its own ``n`` candidates.

    Args:
        cfg: the prior.
        batch_size: B.
        n: candidates per task, N.
        gen: the random stream (seed it from ``(seed, step)``).

    Returns:
        A :class:`TaskBatch` with tensors of leading shape ``(B, N)``.

    Example:
        >>> import torch
        >>> tb = sample_gp_tasks(GPPriorConfig(), 4, 64, torch.Generator().manual_seed(0))
        >>> tb.x.shape, tb.f.shape
        (torch.Size([4, 64, 8]), torch.Size([4, 64]))
    """
    if batch_size < 1 or n < 1:
        raise ConfigError(f"Need batch_size >= 1 and n >= 1, got {batch_size=}, {n=}")
    # the draws come in a fixed order from ``gen``: each helper below takes its share in turn
    d, kernel, x, cat = _draw_designs(cfg, batch_size, n, gen)
    active = torch.arange(cfg.pad_to).unsqueeze(0) < d.unsqueeze(1)
    lengthscale, outputscale, relevant = _draw_scales(cfg, d, active, gen)
    latent = input_warp(cfg, x, active, cat, gen)
    cat_or_none = cat if bool(cat.any()) else None
    f, exact = _draw_functions(cfg, x if latent is None else latent, active, lengthscale, outputscale, kernel,
                               cat_or_none, gen)
    mean = bowl_mean(cfg, x if latent is None else latent, relevant & ~cat, outputscale, gen)
    if mean is not None:
        f = f + mean
    y, noise_std = _observe(cfg, f, outputscale, exact, gen)
    y_gp = y
    f, y, warped = output_warp(cfg, f, y, gen)
    f, y, quantized = quantize(cfg, f, y, gen)
    any_warp = bool(warped.any())
    exact = exact & ~quantized  # tied values: no closed-form posterior, so sampled labels for these tasks
    pi_exact = exact.clone() if any_warp or bool(quantized.any()) else None
    return TaskBatch(
        x=x.float(), f=f.float(), y=y.float(), d=d, lengthscale=lengthscale,
        outputscale=outputscale, noise_std=noise_std, kernel=kernel, exact=exact & ~warped,
        latent=None if latent is None else latent.float(), cat=cat_or_none, mean=mean,
        y_unwarped=y_gp.float() if any_warp else None, pi_exact=pi_exact,
    )


def _draw_designs(cfg: GPPriorConfig, B: int, n: int, gen: torch.Generator):
    """Each task's dimension, kernel and candidates (zero-padded to ``cfg.pad_to``, with categorical flags)."""
    D = cfg.pad_to
    if cfg.d_skew > 0:
        dims = torch.arange(cfg.d_min, cfg.d_max + 1, dtype=torch.float64)
        d = cfg.d_min + torch.multinomial(dims ** -cfg.d_skew, B, replacement=True, generator=gen)
    else:
        d = torch.randint(cfg.d_min, cfg.d_max + 1, (B,), generator=gen)
    kernel_names = torch.randint(0, len(cfg.kernels), (B,), generator=gen)
    kernel = torch.tensor([KERNELS.index(cfg.kernels[int(k)]) for k in kernel_names])
    design = torch.randint(0, len(cfg.designs), (B,), generator=gen)
    x = torch.zeros(B, n, D, dtype=torch.float64)
    cat = torch.zeros(B, D, dtype=torch.bool)
    for b in range(B):
        xb, cb = candidates(cfg.designs[int(design[b])], n, int(d[b]), gen, cfg.categorical_prob)
        x[b, :, : int(d[b])] = xb
        if cb is not None:
            cat[b, : int(d[b])] = cb
    return d, kernel, x, cat


def _draw_scales(cfg: GPPriorConfig, d: torch.Tensor, active: torch.Tensor, gen: torch.Generator):
    """Lengthscales ``(B, D)`` (inf on inactive dimensions, x1000 on irrelevant ones), output scales ``(B,)`` and
    the ``(B, D)`` relevant dimensions (active and not made irrelevant)."""
    B, D = active.shape
    irrelevant = torch.zeros(B, D, dtype=torch.bool)
    base = log_uniform(*cfg.lengthscale_range, (B, 1), gen) * d.to(torch.float64).sqrt().unsqueeze(1)
    spread = log_uniform(1.0 / cfg.lengthscale_spread, cfg.lengthscale_spread, (B, D), gen)
    if cfg.irrelevant_prob > 0:  # each extra option draws nothing when off: old data streams are unchanged
        irrelevant = (torch.rand(B, D, generator=gen) < cfg.irrelevant_prob) & active
        keep = torch.randint(0, D, (B,), generator=gen) % d  # one relevant dimension per task at least
        irrelevant[torch.arange(B), keep] = False
        spread = torch.where(irrelevant, spread * 1000.0, spread)
    lengthscale = torch.where(active, base * spread, torch.full_like(spread, math.inf))
    return lengthscale, log_uniform(*cfg.outputscale_range, (B,), gen), active & ~irrelevant


def _draw_functions(cfg: GPPriorConfig, xk, active, lengthscale, outputscale, kernel, cat, gen: torch.Generator):
    """``f`` ``(B, N)`` drawn from the GP at ``xk`` (plus a second, shorter kernel's draw on some
    tasks), and ``exact`` ``(B,)``: the task is a draw from its own stated GP."""
    B, n, _ = xk.shape
    K = kernel_matrix(xk, xk, torch.where(active, lengthscale, 1.0), outputscale, kernel, cat, active)
    L = robust_cholesky(K)
    z = torch.randn(B, n, 1, generator=gen, dtype=torch.float64)
    f = (L @ z).squeeze(-1)
    exact = torch.ones(B, dtype=torch.bool)
    if cfg.sum_kernel_prob > 0:
        two = torch.rand(B, generator=gen) < cfg.sum_kernel_prob
        scale2 = outputscale * (0.1 + 0.4 * torch.rand(B, generator=gen, dtype=torch.float64))
        z2 = torch.randn(B, n, 1, generator=gen, dtype=torch.float64)
        rows = two.nonzero().squeeze(1)  # the second draw is computed only where it is used
        if len(rows):
            K2 = kernel_matrix(xk[rows], xk[rows], torch.where(active, lengthscale / 4, 1.0)[rows], scale2[rows],
                               kernel[rows], None if cat is None else cat[rows], active[rows])
            f = f.index_add(0, rows, (robust_cholesky(K2) @ z2[rows]).squeeze(-1))
        exact &= ~two
    return f, exact


def _observe(cfg: GPPriorConfig, f: torch.Tensor, outputscale: torch.Tensor, exact: torch.Tensor,
             gen: torch.Generator):
    """Observed values ``y = f + noise`` (Gaussian, or Student-t on some tasks, which clears their
    ``exact`` flag in place) and the noise standard deviations ``(B,)``."""
    B, n = f.shape
    noisy = torch.rand(B, generator=gen) < cfg.noise_prob
    noise_std = torch.where(noisy, log_uniform(*cfg.noise_range, (B,), gen) * outputscale.sqrt(), 0.0)
    eps = torch.randn(B, n, generator=gen, dtype=torch.float64)
    if cfg.heavy_noise_prob > 0:
        heavy = noisy & (torch.rand(B, generator=gen) < cfg.heavy_noise_prob)
        # Student-t(3) scaled to unit variance: normal / sqrt(chi2_3 / 3) / sqrt(3)
        chi2 = torch.randn(B, n, 3, generator=gen, dtype=torch.float64).square().sum(-1)
        t3 = eps / (chi2 / 3).sqrt() / math.sqrt(3.0)
        eps = torch.where(heavy.unsqueeze(1), t3, eps)
        exact &= ~heavy
    return f + noise_std.unsqueeze(1) * eps, noise_std


class GPPrior:
    """The GP prior as a task sampler ``(batch_size, n, gen) -> TaskBatch``, like :class:`~icee_bo.priors.TablePrior`.

    Args:
        cfg: the prior's distribution.
    """

    def __init__(self, cfg: GPPriorConfig | None = None):
        self.cfg = cfg if cfg is not None else GPPriorConfig()

    def __call__(self, batch_size: int, n: int, gen: torch.Generator) -> TaskBatch:
        return sample_gp_tasks(self.cfg, batch_size, n, gen)
