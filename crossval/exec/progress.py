"""The progress bar of every long command: tqdm on stderr, with its rate and ETA, where stderr is a terminal;
silent where it is not (a log file, a pipe, a test) or when the command was given ``--no-progress``. stdout
carries results only."""

from __future__ import annotations

import sys

from tqdm import tqdm


class Progress:
    """``total`` units of work (``initial`` of them already done, e.g. found in a store), advanced by
    :meth:`update`; a context manager that closes the bar."""

    def __init__(self, total: int, initial: int = 0, enabled: bool = True, label: str = "sweep", unit: str = "case"):
        self.total, self.count = total, initial
        shown = enabled and total > 0 and _is_terminal(sys.stderr)
        self.bar = tqdm(total=total, initial=initial, desc=label, unit=unit, file=sys.stderr,
                        dynamic_ncols=True) if shown else None

    def update(self, count: int = 1) -> None:
        self.count += count
        if self.bar is not None:
            self.bar.update(count)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _is_terminal(stream) -> bool:
    try:
        return bool(stream) and stream.isatty()
    except (AttributeError, ValueError):  # replaced by an object without isatty, or closed
        return False
