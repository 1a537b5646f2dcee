"""The architecture settings of :class:`icee_bo.model.ICEEModel`, and the names of what it can rank by."""

from __future__ import annotations

from dataclasses import dataclass

from icee_bo.errors import ConfigError
from icee_bo.value_features import VALUE_FEATURES

__all__ = ["ModelConfig", "SCORE_RULES", "ACQUISITIONS", "PREDICTIVE_ACQUISITIONS", "RANK_ONLY", "EI_OUTPUTS",
           "RELEVANCE_INPUTS"]

SCORE_RULES = ("logsigmoid", "logit")
ACQUISITIONS = ("pi", "ei")
PREDICTIVE_ACQUISITIONS = ("pred-pi", "pred-ei", "pred-ucb")  # read from the bar distribution
RANK_ONLY = ("pred-ucb",)  # scores that are not log-probabilities: greedy decisions only
EI_OUTPUTS = ("softplus", "log")
RELEVANCE_INPUTS = ("null", "statistics")  # what a model's relevance scales read (icee_bo.relevance)  # what the model's scores rank by: probability or expected improvement


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of :class:`icee_bo.model.ICEEModel`.

    Attributes:
        d_max: largest input dimension; inputs are zero-padded to it.
        width: model width (the history encoder's, and the candidate path's unless ``candidate_width`` is set).
        candidate_width: the candidate path's width (0: ``width``); its keys and values are projected from the
            encoder's width. The candidate path's cost grows with N and the encoder's does not (issue 20); at
            N = 1,024 its block count mattered more than its width (``benchmarks/results/speed/lite-2d.md``).
        heads: attention heads.
        history_layers: self-attention layers over the history.
        candidate_layers: cross-attention layers of the candidate path.
        mlp_ratio: hidden width of each MLP, in multiples of ``width``.
        score_rule: how the ``c=1`` logit maps to ``log p(a | c=1, H)``: ``"logsigmoid"``
            for the dense objective (the logit estimates PI), ``"logit"`` for the
            paper's softmax objective.
        value_features: ``"z"`` (standardised values, gap to the incumbent, incumbent flag,
            history size) or ``"z+rank"`` (also the normal score of each value's rank,
            which a monotone transform of ``y`` leaves unchanged) or ``"rank"`` (the four
            features computed from the normal scores of the ranks instead of ``z``: a function of
            the ranks only, so decisions are invariant to every increasing transform of ``y``,
            as in Gaussian-copula BO) or ``"robust+rank"`` (``"z+rank"`` with the z-score replaced by
            a clipped asinh of the median/MAD z-score, which one outlier cannot collapse;
            :func:`icee_bo.value_features.robust_z`).
        categorical: the model reads a per-dimension categorical flag; along a flagged
            dimension the distance bias counts a mismatch of levels (0 or 1, as a continuous
            dimension's largest squared distance) instead of the squared coordinate difference,
            and the coordinate itself (an arbitrary code) is not an input, so decisions do not
            depend on how the levels are numbered.
        screen: the model has a first stage (:class:`icee_bo.first_stage.Screen`): a narrow
            distance-attention reader of the encoded history that scores a candidate in a few
            thousand multiply-adds, trained on the same targets, for cascades over large sets.
        screen_heads: attention heads of the first stage.
        screen_keys: the first stage reads the null token and the ``screen_keys`` best-valued
            history points only (0: every point), which bounds its cost for long histories.
        ei_head: the second output estimates expected improvement (dense objective only).
        ei_output: how that output maps to EI: ``"softplus"`` (``EI = softplus(o)``, trained by
            squared error on the improvement) or ``"log"`` (``EI = exp(o)``: ``o`` is log EI,
            trained by squared log error on exact-posterior EI where known, which keeps the
            ranking of the small EIs of late histories accurate).
        predictive_bars: ``K > 0``: the model also outputs a predictive distribution of each
            candidate's observed value, ``K`` logits of a bar distribution
            (:mod:`icee_bo.bar_distribution`), trained by its log-likelihood, and can rank by the
            PI, EI or lower quantile read from it (:data:`PREDICTIVE_ACQUISITIONS`); 0: none.
        relevance: the candidate path's distance bias weighs each input dimension by a factor that the model
            reads from the history (:mod:`icee_bo.relevance`), as a GP fits a lengthscale per dimension; the
            history encoder's own bias stays isotropic, and a categorical column's mismatch keeps its weight.
            Its queries then depend on the history, so a campaign cannot cache them
            (:class:`icee_bo.decision.CandidateScorer`).
        relevance_input: what the relevance scales read (:data:`RELEVANCE_INPUTS`): ``"null"``, the null
            token's encoding of the history; ``"statistics"``, per-dimension rank correlations of the history
            (:func:`icee_bo.relevance.dimension_statistics`) through a small MLP shared by the dimensions.
        acquisition: the rule the optimiser uses by default, one of :attr:`acquisitions`
            (``"ei"`` needs ``ei_head``, the ``"pred-*"`` rules ``predictive_bars``).
    """

    d_max: int = 8
    width: int = 64
    candidate_width: int = 0
    heads: int = 4
    history_layers: int = 3
    candidate_layers: int = 2
    mlp_ratio: int = 2
    score_rule: str = "logsigmoid"
    value_features: str = "z"
    ei_head: bool = False
    ei_output: str = "softplus"
    acquisition: str = "pi"
    predictive_bars: int = 0
    categorical: bool = False
    screen: bool = False
    screen_heads: int = 4
    screen_keys: int = 0
    relevance: bool = False
    relevance_input: str = "null"

    def __post_init__(self) -> None:
        if self.width % self.heads or self.cand_width % self.heads:
            raise ConfigError(f"width and candidate_width must be divisible by heads, got {self.width=}, "
                              f"{self.candidate_width=}, {self.heads=}")
        if self.candidate_width < 0:
            raise ConfigError(f"candidate_width must be >= 0 (0: width), got {self.candidate_width}")
        if self.screen and self.cand_width != self.width:
            raise ConfigError("a first stage (screen = true) reads candidate states of the model's width: "
                              f"candidate_width must be 0 or {self.width}, got {self.candidate_width}")
        if self.screen and self.relevance:
            raise ConfigError("a first stage (screen = true) reads isotropic positions: it cannot serve a model with "
                              "relevance scales (relevance = true)")
        if self.relevance_input not in RELEVANCE_INPUTS:
            raise ConfigError(f"relevance_input must be one of {RELEVANCE_INPUTS}, got {self.relevance_input!r}")
        if self.score_rule not in SCORE_RULES:
            raise ConfigError(f"score_rule must be one of {SCORE_RULES}, got {self.score_rule!r}")
        if self.predictive_bars < 0 or self.predictive_bars == 1:
            raise ConfigError(f"predictive_bars must be 0 (none) or at least 2, got {self.predictive_bars}")
        if self.screen_keys < 0:
            raise ConfigError(f"screen_keys must be >= 0, got {self.screen_keys}")
        for name in ("d_max", "width", "heads", "history_layers", "candidate_layers", "mlp_ratio", "screen_heads"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.value_features not in VALUE_FEATURES:
            raise ConfigError(f"value_features must be one of {VALUE_FEATURES}, got {self.value_features!r}")
        if self.ei_output not in EI_OUTPUTS:
            raise ConfigError(f"ei_output must be one of {EI_OUTPUTS}, got {self.ei_output!r}")
        if self.ei_head and self.score_rule != "logsigmoid":
            raise ConfigError("ei_head needs the dense objective's score_rule='logsigmoid'")
        if self.acquisition not in self.acquisitions:
            raise ConfigError(f"acquisition must be one of {self.acquisitions} for this model, got {self.acquisition!r}")

    @property
    def cand_width(self) -> int:
        """The candidate path's width."""
        return self.candidate_width or self.width

    @property
    def acquisitions(self) -> tuple[str, ...]:
        """The rules this model can rank candidates by."""
        own = ACQUISITIONS if self.ei_head else ("pi",)
        return own + (PREDICTIVE_ACQUISITIONS if self.predictive_bars else ())
