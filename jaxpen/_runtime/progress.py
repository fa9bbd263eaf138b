"""Progress bars for long work: tqdm's (a widget in a notebook, a line on a terminal's
stderr), shown only once the work has run a second, so that short work prints nothing.

`bar(total, what, enabled)` is a context manager whose `update(n)` counts n units
done and whose `total` may grow; disabled, it counts nothing and shows nothing.
"""

import contextlib

DELAY = 1.0  # [s] a bar appears only for work longer than this


class _Silent:
    total = 0

    def update(self, n=1):
        pass


@contextlib.contextmanager
def bar(total, what, enabled=True, unit="fit"):
    """A bar of `total` units of `unit` described as `what` (or, disabled, none)."""
    if not enabled:
        yield _Silent()
        return
    from tqdm.auto import tqdm

    with tqdm(total=total, desc=what, unit=unit, delay=DELAY, leave=False, dynamic_ncols=True) as b:
        yield b
