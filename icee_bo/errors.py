"""The package's exceptions: one root class, :class:`IceeBoError`.

Each also derives from the built-in class users already catch (``ValueError`` for bad
input, ``RuntimeError`` for failures while running), so ``except ValueError`` keeps working.
"""

from __future__ import annotations

__all__ = ["IceeBoError", "InputError", "ConfigError", "CheckpointError", "CampaignFileError", "LoopError", "DecisionError",
           "TrainingError"]


class IceeBoError(Exception):
    """Root of every exception icee-bo raises on purpose."""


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


class TrainingError(IceeBoError, RuntimeError):
    """Training cannot go on (e.g. a non-finite loss, or a folder that cannot be resumed)."""
