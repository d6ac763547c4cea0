"""Progress bars: tqdm, on stderr, off where they would only flood a log.

``disable=None`` is tqdm's own rule for that: the bar shows when stderr is a terminal and is
off otherwise (pipes, CI logs, captured output, notebook kernels), so a batch job's log holds
results, not carriage-return noise.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(total: int | None, desc: str, *, enabled: bool = True, delay: float = 1.0, **kw):
    """A tqdm bar on stderr, shown only when ``enabled``, stderr is a terminal, and the work
    has taken longer than ``delay`` seconds.

    Args:
        total: the number of steps (None: unknown; tqdm then counts without a bar).
        desc: the label in front of the bar.
        enabled: False turns the bar off (``--quiet``, ``progress=False``).
        delay: seconds before the bar first appears (short work shows nothing).
        **kw: passed to ``tqdm``.
    """
    return tqdm(
        total=total,
        desc=desc,
        disable=None if enabled else True,
        delay=delay,
        file=sys.stderr,
        dynamic_ncols=True,
        **kw,
    )
