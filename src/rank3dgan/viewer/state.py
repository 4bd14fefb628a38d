"""What the viewer shows, without a browser: the mesh G(z, r) for the current seed (or the
encoded code of an uploaded mesh) and slider values, uploads, exports, the plane grid and the
command that reproduces the mesh.

    state = ViewerState(load_viewer_model("RUN/checkpoint-last.pt"))
    state.set_attribute("weight", 0.5)           # recomputes state.verts
    name, data = state.export("obj")              # ("view-seed0-weight+0.500.obj", b"...")
    print(state.generate_command())               # rank3dgan generate --checkpoint ... --seed 0

Every mesh is generated exactly as ``rank3dgan generate`` generates it (one forward pass per mesh,
z from ``TrainedModel.sample_latents(1, seed)``), so the printed command, or ``generate --latents``
on the downloaded latents.json, writes the same vertices bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import shlex
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from rank3dgan.apps.edit import encode, read_input_mesh
from rank3dgan.apps.generate import r_label, r_tag
from rank3dgan.apps.latents import LoadedModel, check_r, latents_record, load_model
from rank3dgan.apps.meshio import INPUT_SUFFIXES, UNITS, check_format, mesh_bytes
from rank3dgan.geometry.mesh import MeshError

MAX_SEED = 2**31 - 1
"""Largest seed the page offers (``torch.Generator.manual_seed`` takes any int)."""
MAX_UPLOAD_BYTES = 64 * 1024 * 1024
"""Largest mesh file accepted from the page."""
PLANE_STEPS = 5
"""Values per attribute in the plane grid picture."""


class ViewerError(ValueError):
    """A viewer request that cannot be served as given; the message names the fix."""


def load_viewer_model(checkpoint: str | os.PathLike, device: str = "cpu") -> LoadedModel:
    """Load a checkpoint for the viewer, turning every failure into one clear message.

    Raises:
        ValueError: missing, unreadable or foreign file (the checkpoint layer's message), or a
            rank3dgan checkpoint whose networks cannot be rebuilt (``ViewerError``).
    """
    try:
        loaded = load_model(checkpoint, device)
        loaded.require_correspondence("the viewer")
        return loaded
    except (ValueError, OSError):
        raise
    except Exception as exc:  # a missing entry's KeyError, load_state_dict's RuntimeError, ...
        raise ViewerError(
            f"{checkpoint}: cannot rebuild the model from this checkpoint ({type(exc).__name__}:"
            f" {str(exc).splitlines()[0] if str(exc) else ''}); give a checkpoint written by"
            " `rank3dgan train`"
        ) from None


@dataclass(frozen=True)
class UpdateTiming:
    """How long the last mesh update took, server-side."""

    generate_ms: float
    """G(z, r) and the lift to vertices."""
    total_ms: float
    """Everything ``ViewerState`` did for the update (generation, hashing)."""


class ViewerState:
    """The current (z, r) of the viewer and its mesh.

    z comes from a seed (``set_seed``) or from encoding an uploaded mesh (``load_mesh``); r holds
    one value in [-1, 1] per attribute. Every change recomputes ``verts`` and bumps ``revision``.

    Args:
        loaded: the model (``load_viewer_model``).
        seed: initial seed of z.
    """

    def __init__(self, loaded: LoadedModel, seed: int = 0) -> None:
        self.loaded = loaded
        self.model = loaded.model
        self.attribute_names: tuple[str, ...] = loaded.attribute_names
        self.faces: np.ndarray = np.asarray(self.model.faces, np.int64)  # (F, 3)
        self.r = np.zeros(len(self.attribute_names))  # (A,) float64, as typed on the page
        self.seed: int | None = None
        self.z = torch.zeros(1, self.model.latent_dim)  # (1, latent_dim)
        self.source: str | None = None
        """File name of the uploaded mesh z was encoded from (None: z comes from the seed)."""
        self.r_encoded: np.ndarray | None = None
        """(A,) raw encoded r of the uploaded mesh (not clipped)."""
        self.input_verts: np.ndarray | None = None
        self.verts = np.zeros((len(self.model.template_verts), 3), np.float32)  # (V, 3)
        self.revision = 0
        """Bumped by every mesh update."""
        self.digest = ""
        """First 12 hex digits of the SHA-256 of ``verts`` (what the page shows)."""
        self.timing = UpdateTiming(0.0, 0.0)
        self.set_seed(seed)

    # -- changes --------------------------------------------------------------------------------

    def set_seed(self, seed: int) -> np.ndarray:
        """Draw z from ``seed`` (as ``rank3dgan generate --seed`` does); keeps r.

        Raises:
            ViewerError: the seed is not an integer in [0, MAX_SEED].
        """
        if isinstance(seed, float) and seed.is_integer():
            seed = int(seed)
        if not isinstance(seed, int | np.integer) or not 0 <= seed <= MAX_SEED:
            raise ViewerError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
        self.seed = int(seed)
        self.z = self.model.sample_latents(1, seed=self.seed).cpu()  # (1, latent_dim)
        self.source, self.r_encoded, self.input_verts = None, None, None
        return self._update()

    def random_seed(self, rng: np.random.Generator | None = None) -> int:
        """Pick a fresh seed (different from the current one) and draw z from it."""
        rng = rng or np.random.default_rng()
        seed = self.seed
        while seed == self.seed:
            seed = int(rng.integers(0, MAX_SEED + 1))
        self.set_seed(seed)
        return seed

    def set_attribute(self, name: str, value: float) -> np.ndarray:
        """Set one attribute's r value and recompute the mesh (a no-op when it is unchanged).

        Raises:
            ValueError: unknown attribute, or the value is outside [-1, 1].
        """
        column = self.loaded.attribute_index(name)
        value = check_r(value, name)
        if value == self.r[column]:
            return self.verts
        self.r[column] = value
        return self._update()

    def set_r(self, values: Sequence[float] | Mapping[str, float]) -> np.ndarray:
        """Set several attributes at once: a sequence in attribute order, or a name -> value map.

        Raises:
            ValueError: wrong count, unknown attribute, or a value outside [-1, 1].
        """
        if isinstance(values, Mapping):
            new = self.r.copy()
            for name, value in values.items():
                new[self.loaded.attribute_index(name)] = check_r(value, name)
        else:
            if len(values) != len(self.attribute_names):
                raise ViewerError(
                    f"r needs {len(self.attribute_names)} values"
                    f" ({', '.join(self.attribute_names)}), got {len(values)}"
                )
            new = np.array(
                [check_r(v, n) for v, n in zip(values, self.attribute_names, strict=True)]
            )
        if np.array_equal(new, self.r):
            return self.verts
        self.r = new
        return self._update()

    def load_mesh(self, data: bytes, filename: str, units: str = "m") -> np.ndarray:
        """Encode an uploaded mesh: z and r become E(mesh), r clipped to [-1, 1] for the sliders.

        Args:
            data: the file's bytes.
            filename: its name; the suffix picks the reader (.obj, .ply, .off, .glb).
            units: its length unit (m, dm, cm, mm).

        Returns:
            (A,) the raw encoded r (also in ``r_encoded``).

        Raises:
            MeshError: unreadable, another topology, vertex order, unit or frame; the state is
                left unchanged.
        """
        name = Path(str(filename)).name or "upload"
        suffix = Path(name).suffix.lower()
        if suffix not in INPUT_SUFFIXES:
            raise MeshError(
                f"{name}: unsupported mesh format {suffix or '(no suffix)'!r}; use one of"
                f" {', '.join(INPUT_SUFFIXES)}"
            )
        if units not in UNITS:
            raise MeshError(f"unknown unit {units!r}; use one of {', '.join(UNITS)}")
        if not data:
            raise MeshError(f"{name}: the file is empty")
        if len(data) > MAX_UPLOAD_BYTES:
            raise MeshError(f"{name}: {len(data) / 2**20:.0f} MiB is over the 64 MiB upload limit")
        with tempfile.TemporaryDirectory(prefix="rank3dgan-view-") as folder:
            path = Path(folder) / f"upload{suffix}"
            path.write_bytes(data)
            try:
                verts = read_input_mesh(self.loaded, path, units)  # (V, 3) float32 metres
            except MeshError as exc:  # name the user's file, not the temporary copy
                raise MeshError(str(exc).replace(str(path), name)) from None
        z, r_star = encode(self.loaded, verts)
        raw = r_star[0].cpu().numpy().astype(np.float64)  # (A,)
        self.z = z.cpu()
        self.r = np.clip(raw, -1.0, 1.0)
        self.seed, self.source = None, name
        self.r_encoded, self.input_verts = raw, verts
        self._update()
        return raw

    def _update(self) -> np.ndarray:
        start = time.perf_counter()
        r = torch.tensor(self.r, dtype=torch.float32)[None]  # (1, A), as generate builds it
        self.verts = self.loaded.meshes(self.z.to(self.model.device), r.to(self.model.device))[0]
        done = time.perf_counter()
        self.revision += 1
        self.digest = hashlib.sha256(self.verts.tobytes()).hexdigest()[:12]
        end = time.perf_counter()
        self.timing = UpdateTiming(1e3 * (done - start), 1e3 * (end - start))
        return self.verts

    # -- outputs --------------------------------------------------------------------------------

    def stem(self) -> str:
        """File name stem of the current mesh: ``view-seed0-weight+0.500``."""
        origin = f"seed{self.seed}" if self.source is None else Path(self.source).stem
        tags = [r_tag(n, float(v)) for n, v in zip(self.attribute_names, self.r, strict=True)]
        return "-".join(["view", origin, *tags])

    def export(self, fmt: str) -> tuple[str, bytes]:
        """The current mesh as a file: ``(name, contents)``; fmt is obj, ply or glb."""
        fmt = check_format(fmt)
        return f"{self.stem()}.{fmt}", mesh_bytes(self.verts, self.faces, fmt)

    def latents(self, fmt: str = "obj") -> tuple[str, bytes]:
        """latents.json of the current mesh (``rank3dgan generate --latents`` rebuilds it)."""
        r = torch.tensor(self.r, dtype=torch.float32)[None]
        record = latents_record(
            self.loaded,
            "view",
            self.z,
            r,
            [f"{self.stem()}.{check_format(fmt)}"],
            fmt,
            self.seed,
            {"input": self.source} if self.source is not None else None,
        )
        record["grid"] = None
        return "latents.json", (json.dumps(record, indent=1) + "\n").encode()

    def generate_command(self, out: str = "out/view") -> str | None:
        """The ``rank3dgan generate`` command that writes the current mesh, or None when z was
        encoded from an upload (``latents_command`` then)."""
        if self.seed is None:
            return None
        parts = ["rank3dgan", "generate", "--checkpoint", str(self.loaded.path)]
        parts += ["--seed", str(self.seed)]
        for name, value in zip(
            self.attribute_names, self.r, strict=True
        ):  # every one, so nothing sweeps
            parts += ["--r", f"{name}={float(value)!r}"]
        parts += ["--out", out]
        return shlex.join(parts)

    def latents_command(self, latents: str = "latents.json", out: str = "out/view") -> str:
        """The command that rebuilds the current mesh from the downloaded latents.json."""
        parts = ["rank3dgan", "generate", "--latents", latents, "--checkpoint"]
        return shlex.join([*parts, str(self.loaded.path), "--out", out])

    def describe(self) -> str:
        """One line: where z comes from and the r values."""
        origin = f"seed {self.seed}" if self.source is None else f"z encoded from {self.source}"
        values = ", ".join(
            r_label(n, float(v)) for n, v in zip(self.attribute_names, self.r, strict=True)
        )
        return f"{origin}; {values}" if values else origin

    def plane_grid(self, steps: int = PLANE_STEPS, size: int = 96) -> np.ndarray:
        """The plane of a two-attribute model for the current z: ``steps`` x ``steps`` meshes,
        rows the second attribute, columns the first, each over [-1, 1] (as ``rank3dgan generate
        --attribute A B`` draws it).

        Returns:
            (H, W, 3) uint8 image.

        Raises:
            ViewerError: the model does not rank exactly two attributes.
        """
        from rank3dgan.render import render_grid

        if len(self.attribute_names) != 2:
            raise ViewerError(
                f"the plane grid needs a model with two attributes; this one has"
                f" {len(self.attribute_names)}"
            )
        values = torch.linspace(-1, 1, steps)
        r = torch.stack([torch.stack([a, b]) for b in values for a in values])  # (steps^2, 2)
        verts = self.loaded.meshes(self.z.expand(len(r), -1).to(self.model.device), r)
        labels = [f"{float(a):+.1f}, {float(b):+.1f}" for a, b in r]  # the page names the axes
        return render_grid(
            verts, self.faces, rows=steps, cols=steps, labels=labels, views=("front",), size=size
        )
