"""Benchmark one Rank3DGAN training step per preset: samples/s, peak memory, achieved FLOP/s.

One step = n_critic critic steps (real + generated singles and real pairs in one critic pass,
WGAN-GP double backward, rank loss) + one generator step, on random charts of the preset's
shape (the loop's W @ verts costs under 1% and is left out). FLOPs are counted with
``torch.utils.flop_counter`` on one step and compared with a same-run measurement of dense
matmul and 3x3 convolution throughput. Prints one JSON object.

    .venv/bin/python benchmarks/train_step.py [--quick] [--device cpu|cuda] [--repeats 3]

On CPU the paper presets run at batch 2 (``--paper-batch``); ``--quick`` skips them.
"""

from __future__ import annotations

import json
import platform
import resource
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from common import make_parser

if TYPE_CHECKING:
    import torch

STRUCTURE_OF = {"anny-body": "anny-body", "anny-body-lite": "anny-body-lite",
                "anny-face": "anny-face"}  # fmt: skip


def count_flops(fn: Callable[[], None]) -> int:
    """Matmul/conv FLOPs of one call of ``fn`` over every aten op (torch's flop registry),
    backward included.

    (``FlopCounterMode`` itself tracks modules with hooks that break on the gradient
    penalty's ``autograd.grad``.)
    """
    from torch.utils._python_dispatch import TorchDispatchMode
    from torch.utils.flop_counter import flop_registry

    class FlopCount(TorchDispatchMode):
        def __init__(self) -> None:
            super().__init__()
            self.total = 0

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            kwargs = kwargs or {}
            out = func(*args, **kwargs)
            count = flop_registry.get(func._overloadpacket)
            if count is not None:
                self.total += count(*args, **kwargs, out_val=out)
            return out

    with FlopCount() as counter:
        fn()
    return counter.total


def _sync(device: torch.device) -> None:
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _time(fn, device: torch.device, repeats: int) -> float:
    fn()
    _sync(device)
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    _sync(device)
    return (time.perf_counter() - t) / repeats


def dense_throughput(device: torch.device) -> dict[str, float]:
    """FLOP/s of a large matmul and of a 3x3 convolution (forward) on this device."""
    import torch

    size = 4096 if device.type == "cuda" else 1024
    a = torch.randn(size, size, device=device)
    mm = _time(lambda: a @ a, device, 5)
    x = torch.randn(16 if device.type == "cuda" else 4, 128, 64, 64, device=device)
    w = torch.randn(128, 128, 3, 3, device=device)
    conv = _time(lambda: torch.nn.functional.conv2d(x, w, padding=1), device, 5)
    conv_flops = 2 * x.shape[0] * 128 * 128 * 9 * 64 * 64
    return {"matmul_flops_per_s": 2 * size**3 / mm, "conv3x3_flops_per_s": conv_flops / conv}


def bench_preset(name: str, device: torch.device, batch: int | None, repeats: int) -> dict:
    """Time, FLOPs and memory of one training step of a preset on random charts."""
    import torch

    from rank3dgan.charts.normalize import ChartNormalizer
    from rank3dgan.data.source import load_structure_file
    from rank3dgan.models.losses import (
        generator_ranking_loss,
        gradient_penalty,
        ranking_loss,
        wgan_critic_loss,
        wgan_generator_loss,
    )
    from rank3dgan.trained import build_networks
    from rank3dgan.training.config import TRAIN_PRESETS

    cfg = TRAIN_PRESETS[name]
    structure, _ = load_structure_file(STRUCTURE_OF[cfg.data_source])
    k, n = structure.n_charts, cfg.chart_size
    a = 0 if cfg.attributes == () else 1
    model_cfg = cfg.model(k, n, structure.kind, a)
    norm = ChartNormalizer(cfg.normalization, torch.zeros(k, 3), torch.ones(k))
    torch.manual_seed(0)
    G, D, _ = build_networks(model_cfg, structure, norm, device)
    G.set_epoch(10**6)  # landmark layer on: the costlier half of a reference run
    opt_g = torch.optim.Adam(G.parameters(), lr=1e-4, betas=cfg.betas)
    opt_d = torch.optim.Adam(D.parameters(), lr=1e-4, betas=cfg.betas)
    b = batch or cfg.batch_size
    p = max(1, b // 2) if a else 0
    latent = model_cfg.generator.latent_dim

    def step() -> None:
        for _ in range(cfg.n_critic):
            real = torch.randn(b, k, 3, n, n, device=device)
            pairs = torch.randn(2 * p, k, 3, n, n, device=device)
            z, r = torch.randn(b, latent, device=device), torch.rand(b, a, device=device)
            with torch.no_grad():
                fake = G(z, r).charts
            out = D(torch.cat((real, fake, pairs)))
            loss = wgan_critic_loss(out.score[:b], out.score[b : 2 * b])
            loss = loss + gradient_penalty(lambda x: D(x).score, real, fake, cfg.gp_weight)
            if p:
                ri, rj = out.rank[2 * b :].chunk(2)
                loss = loss + ranking_loss(ri, rj, torch.ones(p, a, device=device))
            opt_d.zero_grad()
            loss.backward()
            opt_d.step()
        z, r = torch.randn(b, latent, device=device), torch.rand(b, a, device=device)
        D.requires_grad_(False)
        out = D(G(z, r).charts)
        loss = wgan_generator_loss(out.score)
        if a:
            h = b // 2
            loss = loss + generator_ranking_loss(out.rank[:h], out.rank[h:], r[:h], r[h:])
        opt_g.zero_grad()
        loss.backward()
        opt_g.step()
        D.requires_grad_(True)

    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    seconds = _time(step, device, repeats)
    flops = count_flops(step)
    result = {
        "batch": b,
        "pairs": p,
        "charts": k,
        "chart_size": n,
        "generator_params": sum(x.numel() for x in G.parameters()),
        "critic_params": sum(x.numel() for x in D.parameters()),
        "seconds_per_step": seconds,
        "samples_per_s": b / seconds,
        "flops_per_step": flops,
        "achieved_flops_per_s": flops / seconds,
    }
    if device.type == "cuda":
        result["peak_memory_gb"] = torch.cuda.max_memory_allocated(device) / 1e9
    else:
        result["peak_rss_gb_so_far"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    return result


def main() -> None:
    parser = make_parser(__doc__)
    parser.add_argument("--quick", action="store_true", help="CPU presets only")
    parser.add_argument("--device", help="cpu or cuda (default: cuda when there is one)")
    parser.add_argument("--repeats", type=int, default=3, help="timed steps per preset")
    parser.add_argument("--paper-batch", type=int, default=2, help="paper batch on CPU (2)")
    parser.add_argument("--presets", nargs="+", help="presets to run (default: all ranked)")
    args = parser.parse_args()
    import torch

    from rank3dgan.data.prepare import DEFAULT_COUNTS
    from rank3dgan.training.config import TRAIN_PRESETS

    device = torch.device(args.device or ("cuda" if torch.cuda.is_available() else "cpu"))
    names = args.presets or ["cpu-body", "cpu-face", "paper-body64", "paper-face128"]
    dense = dense_throughput(device)
    peak = max(dense.values())
    out = {
        "device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "dense": dense,
        "presets": {},
    }
    for name in names:
        paper = name.startswith("paper")
        if paper and args.quick:
            out["presets"][name] = {"skipped": "--quick (paper scale needs a GPU)"}
            continue
        batch = args.paper_batch if paper and device.type == "cpu" else None
        res = bench_preset(
            name, device, batch, 1 if paper and device.type == "cpu" else args.repeats
        )
        res["fraction_of_dense_peak"] = res["achieved_flops_per_s"] / peak
        cfg = TRAIN_PRESETS[name]
        if cfg.steps:
            res["minutes_for_preset_steps"] = cfg.steps * res["seconds_per_step"] / 60
        else:  # epochs of the default dataset size (90% training meshes), at the preset batch
            meshes = int(0.9 * DEFAULT_COUNTS[cfg.data_source][0])
            steps = cfg.epochs * (meshes // cfg.batch_size)
            seconds = steps * cfg.batch_size / res["samples_per_s"]
            res["preset_steps"] = steps
            res["hours_for_preset_at_this_throughput"] = seconds / 3600
        out["presets"][name] = res
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
