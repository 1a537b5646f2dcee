"""Checkpoints: safetensors weights plus a JSON config with a format version.

Loading reads only tensors (safetensors) and JSON, never pickled code. The optional
trainer state (optimizer moments) is written by this package and read back with
``torch.load(weights_only=True)``.

``config.json`` carries the SHA-256 of the weights (``weights_sha256``) and of itself
(``config_sha256``, over every other entry), so an edited config is refused like edited
weights. Checkpoints written before ``config_sha256`` existed load without that check.

A save is one commit: every file is written into ``<folder>/.staged.tmp``, which is renamed
to ``<folder>/.staged`` once complete, and the files are then moved into place one by one.
A process killed at any point leaves either the old checkpoint or the new one: a reader
takes each file from ``.staged`` while it is there (:func:`checkpoint_file`), and the next
save finishes the move first.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any, Callable

import torch
from safetensors.torch import load_file, save_file

from icee_bo.errors import CheckpointError
from icee_bo.model import ICEEModel, ModelConfig

__all__ = ["FORMAT_VERSION", "CheckpointError", "save_model", "load_model", "read_config", "default_model_path",
           "shipped_models", "shipped_model_path", "model_folder",
           "model_digest", "config_digest", "checkpoint_file", "seal_config"]

FORMAT_VERSION = 2  # 2: config.json carries the weights' SHA-256 (and, since later, its own as config_sha256)
# sizes a config may ask for before anything is allocated (the shipped model is far below them)
LIMITS = {"d_max": 64, "width": 4096, "heads": 64, "history_layers": 64, "candidate_layers": 64, "mlp_ratio": 16}
MAX_PARAMETERS = 200_000_000
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
STAGED = ".staged"  # a complete new checkpoint whose files are being moved into place


SHIPPED = Path(__file__).parent / "shipped"  # the pretrained models installed with the package, by name
GENERAL_MODEL = "v3"  # the shipped model that covers every input (d <= 16, categorical columns)


def shipped_models() -> list[str]:
    """Names of the models installed with the package (``icee_bo/shipped/<name>``)."""
    return sorted(p.name for p in SHIPPED.iterdir() if (p / CONFIG).is_file())


def shipped_model_path(name: str = GENERAL_MODEL) -> Path:
    """Folder of the shipped model ``name``.

    Raises:
        CheckpointError: no shipped model has that name (the message lists them).
    """
    if name not in shipped_models():
        raise CheckpointError(f"no shipped model named {name!r}; shipped models are {shipped_models()}")
    return SHIPPED / name


def default_model_path() -> Path:
    """Folder of the general shipped model (``load_model()`` with no folder); ``Optimizer()`` routes
    between the shipped models by problem (:mod:`icee_bo.routing`)."""
    return shipped_model_path()


def model_folder(spec: str | os.PathLike | None) -> Path:
    """The checkpoint folder of ``spec``: an existing folder, else a shipped model's name (so
    ``"v2"`` works from any working directory), None for the general shipped model."""
    if spec is None:
        return default_model_path()
    path = Path(spec)
    if not path.is_dir() and str(spec) in shipped_models():
        return SHIPPED / str(spec)
    return path


def checkpoint_file(folder: str | os.PathLike, name: str) -> Path:
    """Path of checkpoint file ``name`` in ``folder``: the staged copy while a save is being moved
    into place (so a reader never mixes two saves), else the file itself."""
    staged = Path(folder) / STAGED / name
    return staged if staged.is_file() else Path(folder) / name


def _finish_commit(folder: Path) -> None:
    """Move a complete staged save's remaining files into place (idempotent: safe to redo after a kill)."""
    staged = folder / STAGED
    if not staged.is_dir():
        return
    for f in sorted(staged.iterdir()):
        os.replace(f, folder / f.name)
    staged.rmdir()


def _fsynced(path: Path) -> None:
    with open(path, "rb") as fh:
        os.fsync(fh.fileno())


def save_model(folder: str | os.PathLike, model: ICEEModel, extra: dict[str, Any] | None = None,
               files: dict[str, Callable[[Path], None]] | None = None) -> Path:
    """Write ``model.safetensors`` and ``config.json`` (and ``files``) into ``folder`` as one commit.

    Args:
        folder: destination folder (created).
        model: the model.
        extra: JSON-serialisable metadata stored under ``"extra"`` (e.g. training config).
        files: more files of the same commit, ``name -> write(path)`` (e.g. the trainer state).

    Returns:
        The folder.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    _finish_commit(folder)  # an earlier save killed half-way: complete it before starting anew
    tmp = folder / (STAGED + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)  # a save killed before it was complete: never used
    tmp.mkdir()
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_file(tensors, str(tmp / WEIGHTS))
    cfg = {"format_version": FORMAT_VERSION, "model": dataclasses.asdict(model.cfg),
           "weights_sha256": _sha256(tmp / WEIGHTS), "extra": extra or {}}
    cfg["config_sha256"] = config_digest(cfg)
    (tmp / CONFIG).write_text(json.dumps(cfg, indent=2))
    for name, write in (files or {}).items():
        write(tmp / name)
    for f in tmp.iterdir():
        _fsynced(f)
    os.replace(tmp, folder / STAGED)  # the commit point
    _finish_commit(folder)
    return folder


def config_digest(cfg: dict[str, Any]) -> str:
    """SHA-256 of a ``config.json`` object without its ``config_sha256`` entry (canonical JSON)."""
    body = {k: v for k, v in cfg.items() if k != "config_sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def seal_config(folder: str | os.PathLike) -> bool:
    """Add ``config_sha256`` to a checkpoint saved without one, after checking that it loads.

    Returns True when the file was changed (False: it already had one). The weights are not touched.
    """
    load_model(folder)
    path = Path(folder) / CONFIG
    cfg = json.loads(path.read_text())
    if "config_sha256" in cfg:
        return False
    cfg["config_sha256"] = config_digest(cfg)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(cfg, indent=2))
    os.replace(tmp, path)
    return True


def model_digest(model: ICEEModel) -> str:
    """SHA-256 of a model's weights as safetensors bytes: its identity in campaign files and benchmark keys.

    For the default model and any checkpoint saved by :func:`save_model` this equals the
    ``weights_sha256`` of its ``config.json``.
    """
    from safetensors.torch import save

    return hashlib.sha256(save({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()})).hexdigest()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _model_config(data: Any, where: Path) -> ModelConfig:
    """A :class:`ModelConfig` from JSON, refusing unknown keys, wrong types and absurd sizes
    before anything is allocated."""
    if not isinstance(data, dict):
        raise CheckpointError(f"{where}: 'model' must be an object, got {type(data).__name__}")
    names = {f.name: f for f in dataclasses.fields(ModelConfig)}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise CheckpointError(f"{where}: unknown model config key(s) {unknown}")
    for k, v in data.items():
        want = type(getattr(ModelConfig(), k))
        if want is int and (isinstance(v, bool) or not isinstance(v, int)):
            raise CheckpointError(f"{where}: model.{k} must be an integer, got {v!r}")
        if want is not int and not isinstance(v, want):
            raise CheckpointError(f"{where}: model.{k} must be a {want.__name__}, got {v!r}")
        if k in LIMITS and not 1 <= v <= LIMITS[k]:
            raise CheckpointError(f"{where}: model.{k}={v} is outside [1, {LIMITS[k]}]")
    try:
        cfg = ModelConfig(**data)
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"Bad model config in {where}: {e}") from None
    w, layers = cfg.width, cfg.history_layers + cfg.candidate_layers
    approx = layers * (4 + 2 * cfg.mlp_ratio) * w * w + 4 * cfg.d_max * w
    if approx > MAX_PARAMETERS:
        raise CheckpointError(f"{where}: a model of width {w} with {layers} layers has ~{approx:.2g} parameters, "
                              f"more than the {MAX_PARAMETERS:.0e} this loader accepts")
    return cfg


def read_config(folder: str | os.PathLike) -> dict[str, Any]:
    """Read and validate a checkpoint's ``config.json`` (``folder`` as in :func:`model_folder`)."""
    folder = model_folder(folder)
    path = checkpoint_file(folder, CONFIG)
    if not path.is_file():
        raise CheckpointError(f"No {CONFIG} in {str(folder)!r}: not an icee-bo checkpoint folder, nor the name "
                              f"of a shipped model ({shipped_models()})")
    try:
        cfg = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        raise CheckpointError(f"{path} is not valid JSON: {e}") from None
    version = cfg.get("format_version") if isinstance(cfg, dict) else None
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has format_version={version!r}, but this icee-bo reads format_version={FORMAT_VERSION}"
        )
    if not isinstance(cfg.get("weights_sha256"), str):
        raise CheckpointError(f"{path} has no 'weights_sha256' string: the weights cannot be verified")
    if "config_sha256" in cfg and not isinstance(cfg["config_sha256"], str):
        raise CheckpointError(f"{path}: 'config_sha256' must be a string, got {cfg['config_sha256']!r}")
    return cfg


def load_model(folder: str | os.PathLike | None = None, device: str | torch.device = "cpu") -> ICEEModel:
    """Load a model saved by :func:`save_model` (default: the shipped model).

    The config is validated (types, sizes) before the model is built, it must match its own
    ``config_sha256`` (when it has one), the weights file must match the SHA-256 recorded in
    ``config.json``, and every weight must be finite.

    Raises:
        CheckpointError: missing files, wrong format version, a malformed or absurdly sized
            config, a config or weights whose checksum does not match, non-finite weights, or
            weights that do not match the config.

    Example:
        >>> from icee_bo import load_model
        >>> load_model().cfg.d_max
        16
    """
    folder = model_folder(folder)
    cfg = read_config(folder)
    if "model" not in cfg:
        raise CheckpointError(f"{folder / CONFIG} has no 'model' entry")
    mcfg = _model_config(cfg["model"], folder / CONFIG)
    if "config_sha256" in cfg and config_digest(cfg) != cfg["config_sha256"]:
        raise CheckpointError(f"{folder / CONFIG} does not match its own config_sha256: edited after saving "
                              "(the model settings may not be the ones its weights were trained with)")
    weights = checkpoint_file(folder, WEIGHTS)
    if not weights.is_file():
        raise CheckpointError(f"No {WEIGHTS} in {str(folder)!r}")
    digest = _sha256(weights)
    if digest != cfg["weights_sha256"]:
        raise CheckpointError(f"{weights} does not match the checksum in {folder / CONFIG} "
                              f"(sha256 {digest[:12]}… vs {str(cfg['weights_sha256'])[:12]}…): corrupted or modified")
    model = ICEEModel(mcfg)
    try:
        state = load_file(str(weights))
        model.load_state_dict(state)
    except Exception as e:  # safetensors header errors, shape mismatches
        raise CheckpointError(f"Could not load weights from {weights}: {e}") from None
    bad = [k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise CheckpointError(f"{weights} has non-finite values in {bad[:5]}")
    return model.to(device).eval()
