"""Planted arm sliders through the real ``evaluate`` path (arms issue): raising the arms by a
rigid rotation about the shoulders keeps the arm length (shoulder -> elbow -> wrist), and a
linear blend between two poses shortens it, well past the real meshes' own slope."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rank3dgan.evaluation import EvalConfig, evaluate

from planted import planted_model

CFG = EvalConfig(n_samples=16, sweep_latents=8, sweep_steps=3, kid_subsets=2,
                 max_train_reference=200, fcn_steps=1, editing_meshes=0)  # fmt: skip


@pytest.fixture(scope="module")
def arms(tmp_path_factory):
    from rank3dgan.data import prepare_dataset

    out = tmp_path_factory.mktemp("planted") / "arms"
    return prepare_dataset("anny-arms", out, n_meshes=200, n_pairs=100, holdout=0.2, seed=5,
                           attributes=("raised_arms",), source_options={"lite": True})  # fmt: skip


@pytest.fixture(scope="module")
def host(arms, tmp_path_factory):
    """A real TrainedModel (2 training steps) whose generator the tests replace."""
    from rank3dgan.training import load_checkpoint, train

    overrides = dict(generator_output="basis:8", mlp_widths=(8,), latent_dim=8,
                     generator_widths=(8, 8, 8, 8), batch_size=4, pair_batch_size=2,
                     encoder_steps=0, eval_every=1000, sample_every=0,
                     calibration_codes=8,
                     attributes=("raised_arms",))  # fmt: skip
    run = tmp_path_factory.mktemp("planted") / "run"
    return load_checkpoint(train("cpu-body", arms.path, run, 2, overrides=overrides))


@pytest.fixture(scope="module")
def quick_fcn(arms):
    """One 1-step chart FCN for both evaluations (the mean-FID is not what they test)."""
    from rank3dgan.evaluation.fcn import train_fcn

    return train_fcn(arms.path, None, steps=CFG.fcn_steps)[0]


def _lowest_arms(arms) -> torch.Tensor:
    """The 20 training meshes with the lowest arms, (20, V, 3)."""
    train = np.flatnonzero(arms.mesh_split == 0)
    angle = arms.attributes[train, 0]
    pick = train[np.argsort(angle)[:20]]
    return torch.from_numpy(np.array(arms.verts[pick], np.float32))


def _raised(verts: torch.Tensor, arms, angle: torch.Tensor) -> torch.Tensor:
    """Each arm and hand rotated rigidly about its shoulder by ``angle`` (B,) radians, in the
    plane of the arm and the up axis, towards up: (B, V, 3)."""
    names = list(arms.structure.landmark_names)
    lm = dict(zip(names, arms.structure.landmarks))
    parts = list(arms.part_names)
    labels = np.asarray(arms.part_labels)
    out = verts.clone()
    up = torch.tensor([0.0, 0.0, 1.0])
    for side in "LR":
        idx = torch.from_numpy(
            np.flatnonzero(
                np.isin(labels, [parts.index(f"arm.{side}"), parts.index(f"hand.{side}")])
            )
        )
        pivot = verts[:, lm[f"shoulder.{side}"]]  # (B, 3)
        d = verts[:, lm[f"wrist.{side}"]] - pivot
        d = d / d.norm(dim=1, keepdim=True)
        u = up - (d @ up)[:, None] * d
        u = u / u.norm(dim=1, keepdim=True)
        n = torch.linalg.cross(d, u)  # rotation axis: d -> u is +90 degrees
        k = torch.zeros(len(verts), 3, 3)
        k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -n[:, 2], n[:, 1], -n[:, 0]
        k = k - k.transpose(1, 2)
        s, c = angle.sin()[:, None, None], angle.cos()[:, None, None]
        rot = torch.eye(3) + s * k + (1 - c) * k @ k  # Rodrigues, (B, 3, 3)
        rel = verts[:, idx] - pivot[:, None]
        out[:, idx] = pivot[:, None] + torch.einsum("bij,bvj->bvi", rot, rel)
    return out


def _arm_length_row(report):
    control = report["control"]["raised_arms"]
    assert control["effect_measure"] == "arm_angle" and control["effect_sd"] > 0.5
    return control, control["leakage"]["arm_length"]


def test_a_rigid_raise_keeps_the_arm_length(host, arms, quick_fcn):
    base = _lowest_arms(arms)

    def rigid(z, r):
        pick = base[(z[:, 0].abs() * 1e4).long() % len(base)]
        return _raised(pick, arms, (r[:, 0] + 1) * 0.4)  # 0 to 46 degrees

    control, row = _arm_length_row(
        evaluate(planted_model(host, rigid), arms.path, quick_fcn, config=CFG)
    )
    assert abs(row["effect_sd"]) < 0.02 * control["effect_sd"], row


def test_a_linear_blend_of_two_poses_shortens_the_arm(host, arms, quick_fcn):
    base = _lowest_arms(arms)
    high = _raised(base, arms, torch.full((len(base),), 1.6))  # the same bodies, 92 degrees up

    def blend(z, r):
        i = (z[:, 0].abs() * 1e4).long() % len(base)
        t = ((r[:, 0] + 1) / 4)[:, None, None]  # 0 to halfway
        return base[i] + t * (high[i] - base[i])

    control, row = _arm_length_row(
        evaluate(planted_model(host, blend), arms.path, quick_fcn, config=CFG)
    )
    slope = row["effect_sd"] / control["effect_sd"]  # arm-length SDs per SD of arm angle
    # Halfway along a 92-degree chord, the shoulder-elbow-wrist path is cos(46 deg) = 0.69 of
    # the arm: far shorter than real raised arms (real slope about -0.25).
    assert slope < row["real_slope"] - 0.3, (slope, row)
