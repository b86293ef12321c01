"""The ``lhl-mujoco`` command, one module per subcommand.

    lhl-mujoco reproduce lifelong|hybrid [options]   Section IV-B / IV-A on the MuJoCo arm
    lhl-mujoco run SCENARIO.toml [options]           a user's own scenario
    lhl-mujoco sweep SWEEP.toml [options]            a grid of settings x seeds, local or on Ray
    lhl-mujoco arm MODEL [options]                   inspect an MJCF arm, write a scenario for it
    lhl-mujoco crosscheck [--json PATH]              MuJoCo vs the analytic model
    lhl-mujoco bench [--json PATH]                   controller speed and real-time factors
    lhl-mujoco presets [NAME]                        list the presets or print one in full
    lhl-mujoco verify DIR                            check a run directory against its manifest

Bad input prints one line ``lhl-mujoco: error: ...`` and exits 2.
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings

from lhl_mujoco import __version__
from lhl_mujoco.cli import arm, bench, crosscheck, presets, reproduce, run, sweep, verify
from lhl_mujoco.errors import ConfigError, RenderError
from lhl_mujoco.plants.mjlog import capture_warnings, last_words

COMMANDS = (reproduce, run, sweep, arm, verify, crosscheck, bench, presets)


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


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """Warnings as the CLI prints them: one line, no source line (``python -W`` still applies)."""
    return f"lhl-mujoco: warning: {message}\n"


def main(argv=None) -> int:
    warnings.formatwarning = _one_line_warning
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        with capture_warnings() as mj, last_words(_fatal_hint):
            rc = args.handler(args) or 0
        if mj.count and rc == 0:  # the rollouts keep their own; these came from loading a model or an analysis (an error says enough)
            print(f"lhl-mujoco: warning: MuJoCo warned {mj.count} time(s) outside the rollouts; the first: {mj.first[0]}",
                  file=sys.stderr)
        return rc
    except (ValueError, FileNotFoundError, OSError, ConfigError, RenderError) as exc:
        print(f"lhl-mujoco: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lhl-mujoco: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input: say so, with what a report needs
        if os.environ.get("LHL_MUJOCO_TRACEBACK"):
            raise
        print(f"lhl-mujoco: internal error: {type(exc).__name__}: {_one_line(exc)}\n"
              f"  This is a bug in lhl-mujoco {__version__}. Rerun with LHL_MUJOCO_TRACEBACK=1 for the traceback and\n"
              "  report it with the command line and that traceback.", file=sys.stderr)
        return 1


def _fatal_hint(msg: str) -> None:
    """What to do about a MuJoCo fatal error that ends this process (:mod:`lhl_mujoco.plants.mjlog`)."""
    print("  It happened in this process (--workers 1), where it cannot be caught. With --workers 2 or more a worker that\n"
          "  meets it is rerun on the Python route, which records the rollout as diverged with MuJoCo's message. The run\n"
          "  directory is left incomplete; rollouts already written are kept (--resume).", file=sys.stderr)


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
