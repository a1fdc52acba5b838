"""Fixtures shared by the test files: the CLI runner and matplotlib cleanup."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # files only, never a window

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def cli(capsys):
    """Run ``vfm ARGV...`` in process: ``cli(*argv) -> (exit code, stdout, stderr)``.

    Arguments are passed through ``str`` (paths allowed); argparse's
    ``SystemExit`` (bad arguments, ``--help``) becomes the exit code, as the
    console script would report it.
    """
    from vfm_analysis.cli import main

    def run(*argv):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.fixture(autouse=True)
def _close_figures():
    """Close every matplotlib figure a test left open (they hold memory across the suite)."""
    yield
    plt.close("all")
