"""Progress of a sweep: a tqdm bar on standard error (runs done, rate, ETA, diverged so far).

The bar is drawn only when standard error is a terminal (tqdm's own rule),
never on standard output, so ``--json`` output stays one JSON object. A
callable ``progress(done, total, diverged)`` is called after every finished
chunk instead (or as well, when given beside the bar).
"""

import sys

__all__ = ["Progress"]


class Progress:
    """Counts runs as chunks finish.

    Parameters
    ----------
    total : int
        Runs to do in this session.
    progress : bool or callable
        ``True``: the bar (on a terminal); ``False``: nothing; a callable:
        called with ``(done, total, diverged)``.
    resumed : int
        Runs already stored (shown in the bar's description).
    """

    def __init__(self, total, progress=True, resumed=0):
        self.total, self.done, self.diverged, self.failed = total, 0, 0, 0
        self.callback = progress if callable(progress) else None
        self.bar = None
        if progress is True:
            try:
                from tqdm import tqdm
            except ImportError:  # pragma: no cover - tqdm is part of the sweep extra
                tqdm = None
            if tqdm is not None:
                description = "sweep" if not resumed else f"sweep ({resumed} stored)"
                self.bar = tqdm(total=total, unit="run", desc=description, file=sys.stderr, disable=None,
                                smoothing=0.05, dynamic_ncols=True)

    def update(self, runs, diverged, failed):
        """``runs`` more done, ``diverged`` and ``failed`` of them."""
        self.done += runs
        self.diverged += diverged
        self.failed += failed
        if self.bar is not None:
            postfix = {"diverged": self.diverged}
            if self.failed:
                postfix["failed"] = self.failed
            self.bar.set_postfix(postfix, refresh=False)
            self.bar.update(runs)
        if self.callback is not None:
            self.callback(self.done, self.total, self.diverged)

    def close(self):
        if self.bar is not None:
            self.bar.close()
