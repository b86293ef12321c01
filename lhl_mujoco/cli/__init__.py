"""The ``lhl-mujoco`` command, one module per subcommand.

    lhl-mujoco reproduce lifelong|hybrid [options]   Section IV-B / IV-A on the MuJoCo arm
    lhl-mujoco run SCENARIO.toml [options]           a user's own scenario
    lhl-mujoco crosscheck [--json PATH]              MuJoCo vs the analytic model
    lhl-mujoco bench [--json PATH]                   controller speed and real-time factors
    lhl-mujoco presets [NAME]                        list the presets or print one in full

Bad input prints one line ``lhl-mujoco: error: ...`` and exits 2.
"""
from __future__ import annotations

import argparse
import sys

from lhl_mujoco import __version__
from lhl_mujoco.cli import bench, crosscheck, presets, reproduce, run

COMMANDS = (reproduce, run, crosscheck, bench, presets)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``lhl-mujoco: error: ...``, exit 2)."""

    def error(self, message):
        self.exit(2, f"lhl-mujoco: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``lhl-mujoco`` argument parser, with one subparser per command module."""
    ap = _Parser(prog="lhl-mujoco", description="Lifelong hybrid learning optimal adaptive tracking on MuJoCo arms.")
    ap.add_argument("--version", action="version", version=f"lhl-mujoco {__version__}")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return ap


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.handler(args) or 0
    except (ValueError, FileNotFoundError, OSError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"lhl-mujoco: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lhl-mujoco: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
