"""The package's exceptions: one root class, :class:`IceeBoError`.

Each also derives from the built-in class users already catch (``ValueError`` for bad
input, ``RuntimeError`` for failures while running, ``KeyboardInterrupt`` for Ctrl-C), so
``except ValueError`` keeps working. :class:`IceeBoError` itself derives from
``BaseException``, not ``Exception``, so that :class:`OptimizationInterrupted` can be one
without ``except Exception`` swallowing a Ctrl-C; every other class here is an ``Exception``
through its built-in base.
"""

from __future__ import annotations

__all__ = ["IceeBoError", "InputError", "ConfigError", "CheckpointError", "CampaignFileError", "LoopError", "DecisionError",
           "EvaluationError", "CallbackError", "OptimizationInterrupted", "TrainingError"]


class IceeBoError(BaseException):
    """Root of every exception icee-bo raises on purpose (never raised itself).

    A ``BaseException``: each subclass also derives from ``ValueError``, ``RuntimeError`` or
    ``KeyboardInterrupt``, so ``except Exception`` catches all but :class:`OptimizationInterrupted`.
    """


class InputError(IceeBoError, ValueError):
    """An argument is invalid (candidates, budget, indices, values, options); the message names it."""


class ConfigError(InputError):
    """A training or model configuration value is unknown or out of range; the message names the key."""


class CheckpointError(IceeBoError, ValueError):
    """A checkpoint is missing, corrupted, tampered with, absurdly sized or of an incompatible format."""


class CampaignFileError(IceeBoError, ValueError):
    """A campaign file is unreadable, foreign, corrupted, tampered with or was updated by someone else."""


class LoopError(IceeBoError, RuntimeError):
    """An optimisation loop stopped on an error; ``.result`` holds every evaluation made (or None)."""

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


class DecisionError(LoopError):
    """A method could not make a sound decision (e.g. non-finite scores); nothing was chosen.

    Raised inside ``minimize``, its ``.result`` holds the evaluations made so far.
    """


class EvaluationError(LoopError):
    """``f`` raised or returned a non-finite value. ``.result`` holds every evaluation made before it."""


class CallbackError(LoopError):
    """The callback raised. ``.result`` holds every evaluation made, including the last one."""


class OptimizationInterrupted(IceeBoError, KeyboardInterrupt):
    """Ctrl-C (``KeyboardInterrupt``) during ``minimize``; ``.result`` holds every evaluation made.

    A subclass of ``KeyboardInterrupt``, so it still stops a program that does not catch it.
    """

    def __init__(self, message: str, result=None):
        super().__init__(message)
        self.result = result


class TrainingError(IceeBoError, RuntimeError):
    """Training cannot go on (e.g. a non-finite loss, or a folder that cannot be resumed)."""
