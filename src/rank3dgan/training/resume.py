"""Resuming a run: which config fields may change, the RNG states a checkpoint keeps, and the
log records after the checkpoint that a resumed run drops (used by the training loop)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from rank3dgan.atomic import atomic_path
from rank3dgan.trained.config import TrainingError, config_from_dict, config_to_dict

RESUMABLE = ("steps", "epochs", "encoder_steps", "log_every", "eval_every", "sample_every",
             "checkpoint_every")  # fmt: skip
"""Config fields a resumed run may change (how long it runs and how often it reports)."""


def check_resumable(saved: dict[str, Any], resolved: dict[str, Any], path: Path) -> None:
    """Refuse to resume a checkpoint written by another config or dataset.

    A field the checkpoint's config lacks (added to TrainConfig later) counts as its default;
    a retired field it has is dropped when the run did not use it (and refused when it did).
    """
    old, new = saved["resolved"], resolved
    old_config = config_to_dict(config_from_dict(old["config"]))
    changed = [
        k
        for k in sorted(set(old_config) | set(new["config"]))
        if k not in RESUMABLE and old_config.get(k) != new["config"].get(k)
    ]
    if old.get("preset") != new.get("preset"):
        changed.insert(0, "preset")
    if old["dataset"]["content_hash"] != new["dataset"]["content_hash"]:
        changed.append("dataset")
    if changed:
        detail = ", ".join(
            f"{k}: {old_config.get(k, old.get(k))!r} -> {new['config'].get(k, new.get(k))!r}"
            for k in changed
        )
        raise TrainingError(
            f"{path} was written by another config ({detail}); resume with the same preset, "
            "--set values and dataset, or choose a new --out"
        )


def get_rng(gen: torch.Generator, gen_enc: torch.Generator, device: torch.device) -> dict:
    state = {
        "torch": torch.get_rng_state(),
        "data": gen.get_state(),
        "encoder": gen_enc.get_state(),
    }
    if device.type == "cuda":
        state["cuda"] = torch.cuda.get_rng_state(device)
    return state


def set_rng(
    state: dict, gen: torch.Generator, gen_enc: torch.Generator, device: torch.device
) -> None:
    torch.set_rng_state(state["torch"])
    gen.set_state(state["data"])
    gen_enc.set_state(state["encoder"])
    if device.type == "cuda" and "cuda" in state:
        torch.cuda.set_rng_state(state["cuda"], device)


def truncate_log(path: Path, step: int, encoder_step: int) -> None:
    """Drop log records after the checkpoint being resumed (and a torn last line)."""
    if not path.exists():
        return
    keep = []
    limit = step + encoder_step
    for line in path.read_text().splitlines():
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            continue
        is_encoder = any(k.startswith("encoder/") for k in record)
        if record.get("step", 0) <= (limit if is_encoder else step):
            keep.append(line)
    with atomic_path(path) as tmp:
        tmp.write_text("".join(x + "\n" for x in keep))
