"""Progress on stderr for the commands' long steps."""
from __future__ import annotations

import sys
import time

import click


class Progress:
    """click's progress bar on stderr, shown for runs over a second, only on a
    terminal and not with --quiet; called as ``progress(done, total)``."""

    def __init__(self, enabled: bool, label: str):
        self.enabled = enabled and sys.stderr.isatty()
        self.label = label
        self.started = time.perf_counter()
        self.bar = None

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or time.perf_counter() - self.started < 1.0:
            return
        if self.bar is None:
            self.bar = click.progressbar(length=total, label=self.label, file=sys.stderr)
        self.bar.update(done - self.bar.pos)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.render_finish()
