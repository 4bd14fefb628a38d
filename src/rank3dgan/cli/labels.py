"""``rank3dgan label`` (collect comparisons in the browser, or simulate them) and
``rank3dgan pairs add`` (make the answers a ranked attribute of a dataset)."""

from __future__ import annotations

import argparse
import sys


def _cmd_label(args: argparse.Namespace) -> int:
    from rank3dgan.labels import LabelSession

    session = LabelSession(
        args.data,
        args.attribute,
        args.out,
        question=args.question,
        strategy=args.strategy,
        seed=args.seed,
    )
    try:
        if args.simulate:
            from rank3dgan.labels import SimulatedLabeller, hidden_values

            if args.answers is None or args.answers < 1:
                raise ValueError("--simulate needs --answers N (N >= 1): how many to give")
            labeller = SimulatedLabeller(
                hidden_values(session.dataset, args.simulate),
                flip=args.flip,
                same_band=args.same_band,
                seed=args.seed,
            )
            labeller.run(session, args.answers)
            print(f"label: {session.progress()['text']}")
            print(f"label: answers in {args.out}")
            return 0
        if args.answers is not None or args.flip or args.same_band:
            raise ValueError("--answers, --flip and --same-band go with --simulate PARAM")
        from rank3dgan.labels.server import start_label_server

        server = start_label_server(session, host=args.host, port=args.port)
        print(f"label: serving {server.url}", flush=True)
        print(f"label: {session.progress()['text']}; answers go to {args.out}", flush=True)
        try:
            server.serve_forever()
        except KeyboardInterrupt:
            pass
        finally:
            server.stop()
        print(f"label: {session.progress()['text']}", file=sys.stderr)
        return 0
    finally:
        session.close()


def _cmd_pairs_add(args: argparse.Namespace) -> int:
    from rank3dgan.labels.add_pairs import add_answer_pairs

    report = add_answer_pairs(args.data, args.answers, args.attribute, replace=args.replace)
    print(report.summary())
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``label`` and ``pairs`` subcommands."""
    lab = sub.add_parser(
        "label",
        help="collect comparisons of one attribute in the browser (or simulate them)",
        description="Serve a page that shows two meshes of a dataset side by side and asks "
        "which has more of an attribute. Every answer is appended to --out at once; starting "
        "again with the same --out resumes. With --simulate PARAM, answer --answers N "
        "questions from a hidden parameter of the dataset instead, with no browser.",
    )
    lab.add_argument("--data", required=True, help="dataset directory")
    lab.add_argument("--attribute", required=True, help="attribute name (a word), e.g. athletic")
    lab.add_argument("--out", required=True, help="answers CSV (created, or resumed)")
    lab.add_argument("--question", help="question shown (default: 'Which is more NAME?')")
    lab.add_argument(
        "--strategy",
        choices=("active", "random"),
        default="active",
        help="which pair next: the one the scorer knows least about (active) or random",
    )
    lab.add_argument("--host", default="127.0.0.1", help="address to bind (127.0.0.1)")
    lab.add_argument("--port", type=int, default=8090, help="port (8090; 0 picks a free one)")
    lab.add_argument("--seed", type=int, default=0, help="seed of the pair choice (0)")
    lab.add_argument(
        "--simulate",
        metavar="PARAM",
        help="answer from this hidden parameter of the dataset (e.g. muscle), or from one value"
        " per mesh in a .npy file",
    )
    lab.add_argument("--answers", type=int, metavar="N", help="with --simulate: answers to give")
    lab.add_argument(
        "--flip", type=float, default=0.0, help="with --simulate: share of answers reversed"
    )
    lab.add_argument(
        "--same-band",
        type=float,
        default=0.0,
        metavar="SD",
        help="with --simulate: pairs closer than SD standard deviations answer 'about the same'",
    )
    lab.set_defaults(func=_cmd_label)

    pairs = sub.add_parser("pairs", help="add comparisons to a dataset directory")
    pairs_sub = pairs.add_subparsers(dest="pairs_command", metavar="ACTION", required=True)
    add = pairs_sub.add_parser(
        "add",
        help="make an answers file's attribute a ranked attribute of a dataset",
        description="Combine the answers (ties, contradictions, several labellers) into one "
        "label per pair and add them to DATA as a ranked attribute, keeping its meshes and "
        "mesh split. Prints what was used and every answer that was not.",
    )
    add.add_argument("data", help="dataset directory")
    add.add_argument("--answers", required=True, help="answers CSV (from `rank3dgan label`)")
    add.add_argument("--attribute", required=True, help="name of the new ranked attribute")
    add.add_argument(
        "--replace", action="store_true", help="re-make an attribute the dataset already ranks"
    )
    add.set_defaults(func=_cmd_pairs_add)
