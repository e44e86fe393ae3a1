"""A function run in a separate (spawned) process while the campaign flies: its result collected later.

The theory of a campaign depends only on the plan and the configuration, never on the recording, so it is
computed while the nodes run (on the second core: the tunnel node keeps one busy) instead of after them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import traceback
from typing import Any, Callable

__all__ = ["BackgroundCall"]


def _child(conn: Any, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
    try:
        from threadpoolctl import threadpool_limits

        # below the nodes in the scheduler: the theory has until the run ends, the DAQ and the node's Zenoh
        # threads have to keep up with the run
        if hasattr(os, "nice"):
            os.nice(10)

        with threadpool_limits(1):  # one BLAS thread: the tunnel node needs the other core
            value = fn(*args)
        conn.send(("ok", value))
    except BaseException as exc:  # noqa: BLE001 - reported to the parent, which decides
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        conn.send(("error", f"{type(exc).__name__}: {first}", traceback.format_exc()))
    finally:
        conn.close()


class BackgroundCall:
    """``fn(*args)`` in a spawned process (``fn`` and ``args`` picklable; the value too).

    Parameters
    ----------
    fn : callable
        A module-level function.
    args : tuple
        Its arguments.
    """

    def __init__(self, fn: Callable[..., Any], *args: Any) -> None:
        ctx = mp.get_context("spawn")
        self._recv, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, args=(send, fn, args), daemon=True)
        self._proc.start()
        send.close()

    def result(self) -> Any:
        """Wait for the value; raises RuntimeError with the child's one-line error if it failed or died."""
        try:
            msg = self._recv.recv()
        except EOFError:
            self._proc.join()
            raise RuntimeError(f"the background process ended without a result (exit {self._proc.exitcode})") from None
        finally:
            self._recv.close()
        self._proc.join()
        if msg[0] == "ok":
            return msg[1]
        raise RuntimeError(msg[1])

    def cancel(self) -> None:
        """Stop the process if it still runs (the result is not needed)."""
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=10)
        self._recv.close()
