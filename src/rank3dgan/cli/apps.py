"""``rank3dgan generate``, ``edit`` and ``transfer``: meshes from a trained model."""

from __future__ import annotations

import argparse


def _wrote(result) -> str:  # noqa: ANN001
    extras = "".join(f", {p.name}" for p in (result.grid, result.latents) if p is not None)
    count = len(result.files)
    return f"wrote {count} mesh{'es' if count != 1 else ''}{extras} to {result.out}"


def _cmd_generate(args: argparse.Namespace) -> int:
    from rank3dgan.apps.generate import generate, regenerate_to

    if args.latents is not None:
        result = regenerate_to(
            args.latents,
            args.out,
            args.checkpoint,
            args.format,
            args.overwrite,
            args.size,
            args.device,
        )
    else:
        if args.checkpoint is None:
            raise ValueError("give --checkpoint CKPT (or --latents latents.json to regenerate)")
        result = generate(
            args.checkpoint,
            args.out,
            attributes=args.attribute,
            steps=args.steps,
            seed=args.seed,
            count=args.count,
            fixed=args.r or [],
            random_r=args.random_r,
            fmt=args.format or "obj",
            overwrite=args.overwrite,
            size=args.size,
            device=args.device,
        )
    print(_wrote(result))
    return 0


def _cmd_edit(args: argparse.Namespace) -> int:
    from rank3dgan.apps.edit import edit

    result = edit(
        args.checkpoint,
        args.mesh,
        args.out,
        attribute=args.attribute,
        steps=args.steps,
        to=args.to,
        fmt=args.format,
        units=args.units,
        overwrite=args.overwrite,
        size=args.size,
        device=args.device,
    )
    info = result.info
    where = ""
    if "position_before" in info:
        where = f"; measured position {info['position_before']:+.3f}"
        if "position_after" in info:
            where += f" -> {info['position_after']:+.3f} (asked {info['r_to']:+.3f})"
    print(f"encoded {info['attribute']} r* = {info['r_encoded']:+.3f}{where}; {_wrote(result)}")
    return 0


def _cmd_transfer(args: argparse.Namespace) -> int:
    from rank3dgan.apps.edit import transfer

    result = transfer(
        args.checkpoint,
        args.reference,
        args.target,
        args.out,
        attribute=args.attribute,
        fmt=args.format,
        units=args.units,
        device=args.device,
        overwrite=args.overwrite,
    )
    info = result.info
    where = ""
    if "position_output" in info:
        where = (
            f"; measured position reference {info['position_reference']:+.3f}, target"
            f" {info['position_target']:+.3f}, output {info['position_output']:+.3f}"
        )
    print(
        f"{info['attribute']}: reference r = {info['r_reference']:+.3f}, target r ="
        f" {info['r_target']:+.3f}; applied {info['r_applied']:+.3f}{where}; wrote {result.out}"
    )
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``generate``, ``edit`` and ``transfer`` subcommands."""
    from rank3dgan.apps.meshio import MESH_FORMATS, UNITS

    def common(parser: argparse.ArgumentParser, checkpoint_required: bool = True) -> None:
        parser.add_argument(
            "--checkpoint",
            required=checkpoint_required,
            metavar="CKPT",
            help="trained checkpoint (RUN/checkpoint-last.pt or models/*.pt)",
        )
        parser.add_argument(
            "--format", choices=MESH_FORMATS, help="mesh format (default obj, or the --out suffix)"
        )
        parser.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")

    def inputs(parser: argparse.ArgumentParser) -> None:
        parser.add_argument(
            "--units",
            choices=tuple(UNITS),
            default="m",
            help="length unit of the input meshes (default m; they must be in the template's"
            " vertex order and frame, as generated and dataset meshes are)",
        )

    gen = sub.add_parser(
        "generate",
        help="meshes of G(z, r): r swept over [-1, 1] for fixed z, or random samples",
        description="Generate meshes for fixed z (--seed, --count) with r swept over [-1, 1]"
        " (--attribute A: a line of --steps meshes; --attribute A B: a steps x steps plane)."
        " OUT gets the meshes (file names carry r), grid.png and latents.json; --latents"
        " latents.json regenerates those meshes exactly.",
    )
    common(gen, checkpoint_required=False)
    gen.add_argument("--out", required=True, help="output folder")
    gen.add_argument(
        "--attribute",
        nargs="+",
        metavar="NAME",
        help="one or two attributes to sweep (default: the model's only attribute, unless"
        " --r or --random-r sets it)",
    )
    gen.add_argument("--steps", type=int, default=7, help="values per swept attribute (7)")
    gen.add_argument("--seed", type=int, default=0, help="seed of z (0)")
    gen.add_argument("--count", type=int, default=1, help="number of codes z (1)")
    gen.add_argument(
        "--r",
        action="append",
        metavar="NAME=VALUE",
        help="hold an attribute at a value in [-1, 1] (repeat; others are 0)",
    )
    gen.add_argument(
        "--random-r",
        action="store_true",
        help="draw attributes neither swept nor fixed from U(-1, 1) (seeded)",
    )
    gen.add_argument("--latents", metavar="JSON", help="regenerate the meshes of a latents.json")
    gen.add_argument("--size", type=int, default=192, help="pixels per view in grid.png (192)")
    gen.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    gen.set_defaults(func=_cmd_generate)

    ed = sub.add_parser(
        "edit",
        help="encode a mesh and regenerate it with one attribute changed",
        description="Encode MESH to (z*, r*) and write its reconstruction and two sweeps, r in"
        " [-1, r*] and [r*, 1], with grid.png and latents.json; --to VALUE writes one edited"
        " mesh (to --out itself when it ends in .obj/.ply/.glb).",
    )
    common(ed)
    inputs(ed)
    ed.add_argument("--mesh", required=True, help="input mesh (template correspondence)")
    ed.add_argument("--attribute", metavar="NAME", help="attribute to edit (default: the only)")
    ed.add_argument("--out", required=True, help="output folder (or mesh file with --to)")
    ed.add_argument("--steps", type=int, default=5, help="meshes per sweep (5)")
    ed.add_argument("--to", type=float, metavar="R", help="write one mesh with r = R in [-1, 1]")
    ed.add_argument("--size", type=int, default=192, help="pixels per view in grid.png (192)")
    ed.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    ed.set_defaults(func=_cmd_edit)

    tr = sub.add_parser(
        "transfer",
        help="apply a reference mesh's attribute value to a target mesh",
        description="Encode both meshes; write G(z_target, r) where r is the target's r with"
        " ATTRIBUTE replaced by the reference's (clipped to [-1, 1]).",
    )
    common(tr)
    inputs(tr)
    tr.add_argument("--reference", required=True, help="mesh whose attribute value is taken")
    tr.add_argument("--target", required=True, help="mesh that receives it")
    tr.add_argument("--attribute", metavar="NAME", help="attribute (default: the only one)")
    tr.add_argument("--out", required=True, help="output mesh file (.obj, .ply or .glb)")
    tr.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    tr.set_defaults(func=_cmd_transfer)
