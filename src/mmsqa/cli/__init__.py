"""The `mmsqa` command line: parse, call the library, print a summary, return an exit code."""

from __future__ import annotations

import logging
import sys

from ..errors import MmsqaError
from ..runtime.signals import install_stop_handlers
from .commands import EXIT_ERROR, EXIT_INTERRUPTED
from .parser import build_parser

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    if args.command is None:
        parser.print_help()
        return EXIT_ERROR
    install_stop_handlers()  # Ctrl-C and SIGTERM unwind: temporary outputs are removed
    try:
        return args.func(args)
    except MmsqaError as exc:
        print(f"mmsqa: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:  # a folder that cannot be written, a missing disk: said, not traced
        if args.log_level == "debug":
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(
            f"mmsqa: error: {where}{exc.strerror or exc}. Check the path, its permissions and the free "
            "disk space, and run again (--log-level debug shows where it happened)",
            file=sys.stderr,
        )
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("mmsqa: interrupted; no partial output was left behind", file=sys.stderr)
        return EXIT_INTERRUPTED
