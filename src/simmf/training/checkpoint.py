"""Checkpoints: written atomically (temp file + rename), carrying the train/model configs and the
versions of simmf and torch; loading checks the format and gives one clear error for a truncated file
or a checkpoint of another format version."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from lightning.fabric.plugins.io.torch_io import TorchCheckpointIO

if TYPE_CHECKING:
    from simmf.model.simmf import SIMMF
    from simmf.training.config import TrainConfig

CHECKPOINT_FORMAT = "simmf-checkpoint"
CHECKPOINT_VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint is missing, truncated, or from an incompatible format version."""


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoint IO that never leaves a half-written file under the final name."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: Any, storage_options: Any | None = None) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        torch.save(checkpoint, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)


def dataset_source(data_root: str | os.PathLike[str] | None) -> str | None:
    """The adapter name (``manifest["source"]``, e.g. ``"interaction"``) of the preprocessed dataset
    directory ``data_root``, or ``None`` when it has no readable manifest."""
    if not data_root:
        return None
    try:
        src = json.loads((Path(data_root) / "manifest.json").read_text()).get("source")
    except (OSError, ValueError, AttributeError):
        return None
    return str(src) if src else None


def checkpoint_metadata(train_config: dict[str, Any], model_config: dict[str, Any],
                        dataset: str | None = None) -> dict[str, Any]:
    """The ``"simmf"`` entry of a checkpoint. ``dataset``: the adapter name of the training data (kept so
    that a checkpoint moved away from its data still says what it was trained on)."""
    from simmf import __version__

    meta = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "simmf_version": __version__,
        "torch_version": str(torch.__version__),
        "train_config": train_config,
        "model_config": model_config,
    }
    if dataset is not None:
        meta["dataset"] = dataset
    return meta


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text[:300]}{'...' if len(text) > 300 else ''}"


def verify_archive(p: Path) -> None:
    """Check that ``p`` is a complete zip archive (torch's format) whose every member matches its CRC-32;
    torch itself reads a bit-flipped tensor without noticing."""
    import zipfile

    if not zipfile.is_zipfile(p):
        raise CheckpointError(f"{p}: not a checkpoint (not a torch zip archive; truncated or another file?)")
    try:
        with zipfile.ZipFile(p) as z:
            bad = z.testzip()
    except Exception as e:  # zlib / struct / OSError for a damaged archive
        raise CheckpointError(f"{p}: unreadable or truncated checkpoint ({_one_line(e)})") from None
    if bad is not None:
        raise CheckpointError(f"{p}: corrupted checkpoint: member {bad!r} fails its CRC-32 check")


def check_finite_weights(state_dict: Any, where: str) -> None:
    """Refuse a state dict holding NaN/inf weights (naming the first tensors), e.g. a diverged run."""
    if not isinstance(state_dict, dict):
        raise CheckpointError(f"{where}: no state_dict of weights")
    bad = [k for k, v in state_dict.items() if isinstance(v, torch.Tensor) and v.is_floating_point()
           and not bool(torch.isfinite(v).all())]
    if bad:
        more = f" and {len(bad) - 3} more" if len(bad) > 3 else ""
        raise CheckpointError(f"{where}: non-finite (NaN/inf) weights in {', '.join(bad[:3])}{more}; the run "
                              f"diverged or the file is damaged")


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load a checkpoint dict (on CPU) after checking that it is a complete simmf checkpoint: an intact
    archive (every CRC), the simmf metadata of this format version, and finite weights."""
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"{p}: checkpoint not found")
    verify_archive(p)
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=True)  # no arbitrary code from a checkpoint
    except Exception as e:  # torch raises several types for truncated zips / pickles
        raise CheckpointError(f"{p}: unreadable or truncated checkpoint ({_one_line(e)})") from None
    meta = ckpt.get("simmf") if isinstance(ckpt, dict) else None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{p}: not a simmf checkpoint (no 'simmf' metadata)")
    if meta.get("format_version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{p}: checkpoint format version {meta.get('format_version')!r} (simmf "
                              f"{meta.get('simmf_version')}); this simmf reads version {CHECKPOINT_VERSION}")
    for key in ("train_config", "model_config"):
        if not isinstance(meta.get(key), dict):
            raise CheckpointError(f"{p}: simmf metadata field {key!r} is missing or not a mapping (damaged or "
                                  f"hand-edited checkpoint)")
    check_finite_weights(ckpt.get("state_dict"), str(p))
    return ckpt


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[SIMMF, TrainConfig]:
    """``(SIMMF model in eval mode, its TrainConfig)`` from a training checkpoint: the model is built from
    the model config resolved at training time (stored beside the weights), the train config from the
    stored dict; :func:`read_checkpoint` for the raw checkpoint."""
    model, train_config, _ = load_checkpoint_with_metadata(path)
    return model, train_config


def load_checkpoint_with_metadata(path: str | os.PathLike[str]) -> tuple[SIMMF, TrainConfig, dict[str, Any]]:
    """:func:`load_checkpoint` plus the checkpoint's ``"simmf"`` metadata (versions, ``dataset``, ...)."""
    from simmf.config_io import ConfigError
    from simmf.model.config import from_dict
    from simmf.model.simmf import SIMMF
    from simmf.training.config import train_config_from_dict

    ckpt = read_checkpoint(path)
    meta = ckpt["simmf"]
    try:
        train_config = train_config_from_dict(meta["train_config"])
        model = SIMMF(from_dict(meta["model_config"]))
    except ConfigError as e:
        raise CheckpointError(f"{path}: stored configuration does not load ({e})") from None
    state = {k.removeprefix("model."): v for k, v in ckpt["state_dict"].items() if k.startswith("model.")}
    try:
        model.load_state_dict(state)
    except RuntimeError as e:
        raise CheckpointError(f"{path}: weights do not match the stored model config ({e})") from None
    model.eval()
    return model, train_config, meta
