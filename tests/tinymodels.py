"""A tiny freshly trained checkpoint for application tests: the cpu-body preset shrunk to a few
thousand parameters and 3 steps on 40 anny-body-lite meshes (about 5 s on one thread).

Plain functions, so that any test can build one; tests/conftest.py's ``tiny_run`` builds the one
the apps and viewer tests share.
"""

from __future__ import annotations

from pathlib import Path

TINY = dict(
    latent_dim=8,
    batch_size=4,
    pair_batch_size=2,
    encoder_steps=2,
    log_every=1,
    eval_every=100,
    sample_every=0,
    checkpoint_every=100,
    sample_count=1,
    sweep_points=2,
    calibration_codes=16,  # the preset measures 1,024 codes per r: ~40 s per attribute
    generator_widths=(8, 8, 8, 8),
    # An untrained 8-channel G outputs values of ~0.5, not the ~0.06 of the preset's widths: at
    # the preset's residual std of 0.03 its meshes would be ~3.5x the template's size, which
    # the input checks of edit/transfer/upload refuse. At 1 they stay near the template.
    residual_std=1.0,
)
"""Overrides of the cpu-body preset that make it tiny."""
QUICK = dict(
    latent_dim=8,
    batch_size=8,
    pair_batch_size=4,
    encoder_steps=0,
    log_every=1,
    eval_every=1000,
    sample_every=0,
    checkpoint_every=1000,
    sample_count=1,
    sweep_points=2,
    generator_widths=(8, 8, 8, 8),
    mlp_widths=(32,),
    calibrate=False,
)
"""Overrides for short-run tests of training options: small networks, no encoder, no
calibration, every step logged."""


def tiny_dataset(out: Path, attributes: tuple[str, ...] = ("weight", "height")):
    """A 40-mesh anny-body-lite dataset directory ranking ``attributes``."""
    from rank3dgan.data import prepare_dataset

    return prepare_dataset(
        "anny-body-lite", out, n_meshes=40, n_pairs=40, attributes=attributes, seed=0
    )


def tiny_checkpoint(data: Path, run: Path, attributes: tuple[str, ...] = ("weight", "height")):
    """RUN/checkpoint-last.pt of cpu-body shrunk to 3 steps (``TINY``), ranking ``attributes``."""
    from rank3dgan.training import train

    return train("cpu-body", data, run, steps=3, overrides=dict(TINY, attributes=attributes))
