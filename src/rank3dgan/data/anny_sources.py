"""The built-in anny sources: ``anny-body``, ``anny-body-lite``, ``anny-face``, ``anny-arms``."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from rank3dgan.data import anny_body as body
from rank3dgan.data import anny_face as face
from rank3dgan.data import anny_model
from rank3dgan.data.errors import SourceError
from rank3dgan.data.sampling import (
    check_spread,
    halves,
    sample_ends,
    sample_ranked,
    scale,
)
from rank3dgan.data.source import (
    Samples,
    Structure,
    Template,
    check_attributes,
    load_structure_file,
)

BODY_ATTRIBUTES = ("weight", "gender", "age", "height", "muscle")


def _check_structure(structure: Structure, d: dict, n_verts: int, name: str) -> None:
    if d["num_vertices"] != n_verts or max(structure.landmarks) >= n_verts:
        raise SourceError(
            f"structure file {name}.json is for {d['num_vertices']} vertices but the mesh has "
            f"{n_verts}: the installed anny is not 0.6.2 (pip install anny==0.6.2)"
        )


@dataclass(frozen=True)
class AnnyBodySource:
    """Adult anny bodies in the rest A-pose, ranked on their phenotypes."""

    lite: bool = False
    """Use the 1,155-vertex lite body (``notoes_collapse10pc``, pockets filled), not the 12,411."""
    spread: str = "ends"
    """Ranked phenotypes at the two ends of their ranges (the paper) or ``"range"``: uniform."""

    @property
    def name(self) -> str:
        return "anny-body-lite" if self.lite else "anny-body"

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return BODY_ATTRIBUTES

    def _model(self):
        topology, sub = body.body_submesh(self.lite)
        return anny_model.load_model(topology), topology, sub

    def template(self) -> Template:
        model, topology, sub = self._model()
        rest = anny_model.rest_vertices(model, body.phenotype_matrix(body.TEMPLATE_PHENOTYPES, 1))
        structure, d = load_structure_file("anny-body-lite" if self.lite else "anny-body")
        _check_structure(structure, d, sub.n_verts, self.name)
        return Template(
            verts=sub.apply(rest[0]).astype(np.float64),
            faces=sub.faces,
            structure=structure,
            part_labels=body.part_labels(topology, sub),
            part_names=body.PART_NAMES,
            chart_size=32 if self.lite else 64,
        )

    def sample(self, n: int, attributes: tuple[str, ...], rng: np.random.Generator) -> Samples:
        check_attributes(attributes, self.attribute_names, self.name)
        check_spread(self.spread, self.name)
        ends = sample_ends(rng, n, len(attributes))
        ph = body.sample_phenotypes(rng, ends, attributes, self.spread)
        cols = [body.PHENOTYPES.index(a) for a in attributes]
        if self.spread == "range":
            ends = _phenotype_halves(ph, attributes)
        return Samples(
            params=ph,
            param_names=body.PHENOTYPES,
            attributes=ph[:, cols],
            attribute_names=tuple(attributes),
            ends=ends,
            attribute_units=("phenotype",) * len(attributes),
            info=_ranges(attributes, self.spread),
        )

    def vertices(self, params: np.ndarray) -> np.ndarray:
        model, _, sub = self._model()
        return sub.apply(anny_model.rest_vertices(model, params[:, : len(body.PHENOTYPES)]))


def _ranges(attributes: tuple[str, ...], spread: str) -> dict:
    ends = {"low": [0.0, 0.3], "high": [0.7, 1.0]} if spread == "ends" else "halves"
    return {
        "ranked_ranges": {a: body.RANKED[a] for a in attributes if a in body.RANKED},
        "free_ranges": body.FREE,
        "spread": spread,
        "ends": ends,
    }


def _phenotype_halves(ph: np.ndarray, ranked: tuple[str, ...]) -> np.ndarray:
    """(N, 6) phenotypes -> (N, A) int8: the half of its ranked range each attribute lies in."""
    t = [
        (ph[:, body.PHENOTYPES.index(a)] - body.RANKED[a][0])
        / (body.RANKED[a][1] - body.RANKED[a][0])
        for a in ranked
    ]
    return halves(np.stack(t, axis=1) if t else np.zeros((len(ph), 0)))


@dataclass(frozen=True)
class AnnyArmsSource(AnnyBodySource):
    """anny bodies with both arms raised from the A-pose by varying angles.

    The ranked ``raised_arms`` is measured on each mesh (`anny_body.raised_arms_angle`), like
    the paper's bird "lifted wings"; body phenotypes can be ranked alongside it.
    """

    max_raise_deg: float = 90.0
    """Largest raise from the A-pose (45 = T-pose, 90 = arms 45° above horizontal)."""
    jitter_deg: float = 5.0
    """Independent per-arm jitter (uniform ±) around the sampled raise."""

    @property
    def name(self) -> str:
        return "anny-arms"

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return ("raised_arms", *BODY_ATTRIBUTES)

    def template(self) -> Template:
        return AnnyBodySource(lite=self.lite).template()

    def sample(self, n: int, attributes: tuple[str, ...], rng: np.random.Generator) -> Samples:
        check_attributes(attributes, self.attribute_names, self.name)
        check_spread(self.spread, self.name)
        ends = sample_ends(rng, n, len(attributes))
        pheno_attrs = tuple(a for a in attributes if a != "raised_arms")
        pheno_cols = [attributes.index(a) for a in pheno_attrs]
        ph = body.sample_phenotypes(rng, ends[:, pheno_cols], pheno_attrs, self.spread)
        if "raised_arms" in attributes:
            arm = attributes.index("raised_arms")
            t = sample_ranked(rng, ends[:, [arm]], self.spread)[:, 0]
        else:
            t = rng.random(n)
        if self.spread == "range":
            ends = ends.copy()
            ends[:, pheno_cols] = _phenotype_halves(ph, pheno_attrs)
            if "raised_arms" in attributes:
                ends[:, arm] = halves(t)
        jitter = rng.uniform(-self.jitter_deg, self.jitter_deg, (n, 2))
        raise_deg = np.clip(t[:, None] * self.max_raise_deg + jitter, 0.0, None)
        params = np.concatenate([ph, raise_deg], axis=1)
        attr = np.full((n, len(attributes)), np.nan)  # raised_arms is measured in `measure`
        for a in pheno_attrs:
            attr[:, attributes.index(a)] = ph[:, body.PHENOTYPES.index(a)]
        units = tuple("degree" if a == "raised_arms" else "phenotype" for a in attributes)
        info = {**_ranges(pheno_attrs, self.spread), "max_raise_deg": self.max_raise_deg}
        info["jitter_deg"] = self.jitter_deg
        return Samples(
            params=params,
            param_names=(*body.PHENOTYPES, "raise.L", "raise.R"),
            attributes=attr,
            attribute_names=tuple(attributes),
            ends=ends,
            attribute_units=units,
            info=info,
        )

    def vertices(self, params: np.ndarray) -> np.ndarray:
        model, _, sub = self._model()
        n_ph = len(body.PHENOTYPES)
        return sub.apply(body.posed_vertices(model, params[:, :n_ph], params[:, n_ph:]))

    def measure(self, verts: np.ndarray, attributes: tuple[str, ...]) -> np.ndarray:
        """Measured attributes of meshes (NaN for the ones known from the parameters).

        Args:
            verts: (B, V, 3) meshes of this source.

        Returns:
            (B, A) float64.
        """
        out = np.full((len(verts), len(attributes)), np.nan)
        if "raised_arms" in attributes:
            s = self.template().structure
            lm = dict(zip(s.landmark_names, s.landmarks, strict=True))
            tips = (lm["hand_tip.L"], lm["hand_tip.R"])
            out[:, attributes.index("raised_arms")] = body.raised_arms_angle(
                verts, tips, lm["neck_back"]
            )
        return out


FACE_ATTRIBUTES = (*face.EXPRESSIONS, *face.IDENTITY)
FACE_PARAMS = ("gender", "age", "fat", *face.EXPRESSIONS)
FACE_RANKED = {"gender": (0.0, 1.0), "age": (0.75, 0.9), "fat": (0.0, 1.0)}
FACE_FREE = {"gender": (0.0, 1.0), "age": (0.75, 0.9), "fat": (0.0, 1.0)}
FREE_EXPRESSION = (0.0, 0.2)  # unranked expressions stay faint


@dataclass(frozen=True)
class AnnyFaceSource:
    """Disk face patches (mouth and eyes closed), ranked on expressions and identity."""

    name: str = "anny-face"
    spread: str = "ends"
    """Ranked attributes at the two ends of their ranges (the paper) or ``"range"``: uniform."""

    @property
    def attribute_names(self) -> tuple[str, ...]:
        return FACE_ATTRIBUTES

    def template(self) -> Template:
        patch, nose = face.face_patch()
        verts = face.face_template_verts()
        structure, d = _face_structure()
        _check_structure(structure, d, patch.n_verts, self.name)
        labels = face.face_part_labels(verts, patch.faces, nose, len(patch.source_ids))
        return Template(verts, patch.faces, structure, labels, face.PART_NAMES, chart_size=128)

    def sample(self, n: int, attributes: tuple[str, ...], rng: np.random.Generator) -> Samples:
        check_attributes(attributes, self.attribute_names, self.name)
        check_spread(self.spread, self.name)
        ends = sample_ends(rng, n, len(attributes))
        t = sample_ranked(rng, ends, self.spread)
        if self.spread == "range":
            ends = halves(t)
        params = np.empty((n, len(FACE_PARAMS)))
        for k, p in enumerate(FACE_PARAMS):
            lo, hi = FACE_FREE.get(p, FREE_EXPRESSION)
            params[:, k] = rng.uniform(lo, hi, n)
        for a, name in enumerate(attributes):
            lo, hi = FACE_RANKED.get(name, (0.0, 1.0))
            params[:, FACE_PARAMS.index(name)] = scale(t[:, a], lo, hi)
        cols = [FACE_PARAMS.index(a) for a in attributes]
        units = tuple("phenotype" if a in face.IDENTITY else "intensity" for a in attributes)
        info = {"ranked_ranges": FACE_RANKED, "free_ranges": FACE_FREE, "spread": self.spread}
        info["free_expression"] = FREE_EXPRESSION
        info["recipes"] = face.RECIPES
        return Samples(
            params, FACE_PARAMS, params[:, cols], tuple(attributes), ends, None, units, info
        )

    def vertices(self, params: np.ndarray) -> np.ndarray:
        model = anny_model.load_model(anny_model.FULL)
        patch, _ = face.face_patch()
        ph = body.phenotype_matrix({"gender": params[:, 0], "age": params[:, 1]}, len(params))
        units = face.facial_actions(params[:, 3:], list(model.facial_action_labels))
        rest = anny_model.rest_vertices(model, ph, units)
        return patch.apply(rest + face.fat_displacement(params[:, 2]))


@functools.lru_cache(maxsize=1)
def _face_structure() -> tuple[Structure, dict]:
    return load_structure_file("anny-face")
