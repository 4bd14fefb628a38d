"""``rank3dgan view``: the browser viewer."""

from __future__ import annotations

import argparse


def _cmd_view(args: argparse.Namespace) -> int:
    from rank3dgan.viewer import serve

    serve(args.checkpoint, host=args.host, port=args.port, device=args.device)
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``view`` subcommand."""
    view = sub.add_parser(
        "view",
        help="serve a web page with one slider per attribute over a trained model",
        description="Serve a browser page (viser) showing G(z, r) live: a slider per attribute,"
        " a seed for z, mesh upload to edit, OBJ/GLB download and the generate command that"
        " reproduces the mesh. Needs the viewer extra: pip install 'rank3dgan[viewer]'.",
    )
    view.add_argument("--checkpoint", required=True, metavar="CKPT", help="trained checkpoint")
    view.add_argument("--port", type=int, default=8080, help="port (8080; the next free one)")
    view.add_argument(
        "--host", default="127.0.0.1", help="address to bind (127.0.0.1: this machine only)"
    )
    view.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    view.set_defaults(func=_cmd_view)
