"""The progress display of long runs (``etasl simulate``, ``etasl calibrate``): a tqdm bar on stderr
(tqdm is imported when a bar is made)."""

from __future__ import annotations

import sys
from typing import TextIO

STEPS = 1000  # the bar's resolution: a tenth of a percent


class Progress:
    """``progress(fraction, message)`` moves the bar to the fraction done (0 .. 1) and shows the message
    after it; ``close()`` ends its line. Also a context manager that closes it."""

    def __init__(self, label: str, stream: TextIO | None = None):
        from tqdm import tqdm

        self.bar = tqdm(total=STEPS, desc=label, file=stream or sys.stderr, dynamic_ncols=True,
                        bar_format="{l_bar}{bar}| {elapsed}{postfix}")

    def __call__(self, fraction: float, message: str = "") -> None:
        self.bar.n = round(STEPS * min(max(fraction, 0.0), 1.0))
        if message:
            self.bar.set_postfix_str(message, refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
