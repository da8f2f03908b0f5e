"""`mrseat params ...` run in the test's own process, for the link tests."""
from __future__ import annotations

import contextlib
import io
import subprocess

from mrseat.cli import main


def cli(*args: str) -> subprocess.CompletedProcess:
    """`mrseat params ...`: its exit status, stdout and stderr. Run in this process: `python -m mrseat.cli` is
    `sys.exit(main())`, and a fresh interpreter spent ~2 s of CPU a call importing (the console entry itself:
    test_campaign's test_console_script_campaign_help). Every wait of the verb is bounded (its --timeout)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(["params", *args])
        except SystemExit as exc:  # argparse: a bad flag or value, with its usage line
            code = exc.code if isinstance(exc.code, int) else 2
    return subprocess.CompletedProcess(["mrseat", "params", *args], code, out.getvalue(), err.getvalue())
