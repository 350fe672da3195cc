"""taichinav: MPC navigation of point swimmers through 2D and 3D bluff-body wakes.

Bad input (config, wake file, results file, flags) prints one sentence and exits with 2,
without a traceback.

The commands live beside this entry point: cli_run (run, summary, view), cli_study (study,
reach, reproduce), cli_wake (wake ...) and cli_options (the options they share).
"""

from __future__ import annotations

import argparse
import sys
import zipfile

from .. import __version__
from .run import add_results_parsers, add_run_parser
from .study import add_study_parsers
from .wake import add_wake_parser


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichinav", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"taichinav {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    # in this order in the help: run, study, reach, reproduce, summary, view, wake
    add_run_parser(sub)
    add_study_parsers(sub)
    add_results_parsers(sub)
    add_wake_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from ..backend.runtime import BackendError
    from ..config import ConfigError
    from ..navigation.results import ResultsFormatError
    from ..navigation.run_loop import RunError
    from ..wake.file import WakeFormatError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ConfigError, WakeFormatError, ResultsFormatError, RunError, BackendError,
            ValueError, OSError, zipfile.BadZipFile) as e:  # OSError: unwritable, disk full
        print(f"taichinav: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("taichinav: interrupted; finished batches are kept (use --resume)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
