"""The ``grass`` command line."""
from __future__ import annotations

import argparse
import json
import sys

from .errors import GrassError


def _cmd_info(args: argparse.Namespace) -> int:
    from .formats import load_dataset
    from .stats import dataset_info, format_info

    info = dataset_info(load_dataset(args.path))
    if args.json:
        json.dump(info, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(format_info(info))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="grass", description="GRASS Studio: shape-structure tools.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("info", help="summarise a data set (GRASS folder, trainingData .mat or native .npz)")
    p.add_argument("path", help="data set path")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_info)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except GrassError as e:
        print(f"grass {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
