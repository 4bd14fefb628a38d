"""The face identity pictures of the editing issue, for a model of age, gender and fat:

- ``plane_age_gender.png``: ``generate`` of the age x gender plane (5 x 5, one z);
- ``edit_age.png``: ``edit`` of a held-out face along age (its reconstruction and sweeps);
- ``transfer_fat.png``: ``transfer`` of fat from the fattest held-out face to the leanest one
  (reference, target, output), with the measured positions printed as JSON.

    python benchmarks/identity_examples.py --checkpoint models/face-age-gender-cpu.pt \\
        --data data/face-agu --out models/reports/face-age-gender-cpu
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--data", required=True)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    from rank3dgan.apps.edit import edit, transfer
    from rank3dgan.apps.generate import generate
    from rank3dgan.apps.meshio import write_mesh
    from rank3dgan.data import load_dataset
    from rank3dgan.render import render_grid, save_png

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ds = load_dataset(args.data)
    names = list(ds.attribute_names)
    held = np.flatnonzero(ds.mesh_split != 0)
    record = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        plane = generate(args.checkpoint, tmp / "plane", attributes=("age", "gender"), steps=5,
                         count=1, size=128)  # fmt: skip
        shutil.copy(plane.grid, out / "plane_age_gender.png")
        face = held[0]
        mesh = write_mesh(ds.verts[face], ds.faces, tmp / "face.obj", "obj")
        edited = edit(args.checkpoint, mesh, tmp / "edit", attribute="age", steps=4, size=128)
        shutil.copy(edited.grid, out / "edit_age.png")
        info = {k: v for k, v in edited.info.items() if k != "r_encoded_all"}
        age = float(ds.attributes[face, names.index("age")])
        record["edit_age"] = {"mesh": int(face), "true_age": age, **info}
        fat = ds.attributes[held, names.index("fat")]
        ref, tgt = held[np.argmax(fat)], held[np.argmin(fat)]
        ref_obj = write_mesh(ds.verts[ref], ds.faces, tmp / "ref.obj", "obj")
        tgt_obj = write_mesh(ds.verts[tgt], ds.faces, tmp / "tgt.obj", "obj")
        moved = transfer(args.checkpoint, ref_obj, tgt_obj, tmp / "moved.obj", attribute="fat")
        image = render_grid(
            [ds.verts[ref], ds.verts[tgt], moved.verts[0]], ds.faces, cols=3, size=160,
            labels=[f"reference (fat {ds.attributes[ref, names.index('fat')]:.2f})",
                    f"target (fat {ds.attributes[tgt, names.index('fat')]:.2f})",
                    "target with the reference's fat"],
        )  # fmt: skip
        save_png(image, out / "transfer_fat.png")
        record["transfer_fat"] = {"reference": int(ref), "target": int(tgt), **moved.info}
    (out / "identity_examples.json").write_text(json.dumps(record, indent=1) + "\n")
    print(json.dumps(record))


if __name__ == "__main__":
    main()
