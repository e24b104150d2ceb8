"""``python -m lfp_baxter.lfp.app.cli.experimental COMMAND ...``: ``lfp`` with the options only an
ablation uses (:mod:`lfp_baxter.lfp.experimental.options`: ``train --top-dilation``, ``--human-arm
keep|remove``, ``--normalise gain-offset``, ``--predictors actions``; ``evaluate`` and ``robustness``
with ``--metric mse-minus-local-change``, ``--recovery runner-up|reset-expert``, ``--normalise
gain-offset``, ``evaluate --action-predictor conditional``). The ablation scripts (bench/) run it."""

from __future__ import annotations

import sys

from lfp_baxter.lfp.app.cli import main

__all__ = ["experimental_command", "main_experimental"]


def main_experimental(argv: list[str] | None = None) -> int:
    return main(argv, experimental=True)


def experimental_command(*arguments: str) -> list[str]:
    """The command line of the experimental ``COMMAND ARGUMENTS`` in this Python environment
    (as :func:`lfp_baxter.lfp.runtime.job_graph.lfp_command` is ``lfp``'s)."""
    return [sys.executable, "-m", __name__, *arguments]


if __name__ == "__main__":
    sys.exit(main_experimental())
