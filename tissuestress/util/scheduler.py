"""Connecting to a dask scheduler with a deadline: an address that never answers never hangs.

``dask.distributed.Client(address, timeout=...)`` bounds the TCP connect but not the handshake
that follows it: a listener that accepts connections and never replies (a firewall, a
half-dead host, an HTTP server) keeps it waiting for ever, and a Client whose start failed
prints a traceback from its ``__del__`` about 40 s later. :func:`connect` therefore checks the
address first, then shakes hands with the scheduler within ``timeout`` seconds in a throw-away
event loop (:func:`probe`), and only then builds the Client.
"""

from __future__ import annotations

import asyncio
import math
from concurrent.futures import ThreadPoolExecutor

from tissuestress.util.optional import optional_import

__all__ = ["CONNECT_TIMEOUT", "check_address", "check_timeout", "probe", "connect"]

#: Seconds to wait for a scheduler to answer (connect and handshake) by default.
CONNECT_TIMEOUT = 10.0


def check_address(address, purpose: str = "farming to a dask scheduler") -> str:
    """The scheduler address as a string, or ValueError when it cannot be one.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT`` (or ``tls://``, ``ws://``, ...; a bare ``HOST:PORT`` is TCP).
    purpose : str
        What needs the scheduler, for the message when dask.distributed is missing.
    """
    comm = optional_import("distributed.comm", purpose)
    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"scheduler={address!r}: not a scheduler address; expected "
                         "tcp://HOST:PORT")
    try:
        scheme, loc = comm.parse_address(address)
        comm.registry.get_backend(scheme)  # a known protocol (tcp, tls, inproc, ws, ...)
        if scheme != "inproc":
            comm.parse_host_port(loc)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"scheduler={address!r}: not a scheduler address ({exc}); expected "
                         "tcp://HOST:PORT") from None
    return address


def check_timeout(timeout) -> float:
    """``timeout`` in seconds as a positive finite float (ValueError otherwise)."""
    try:
        t = float(timeout)
    except (TypeError, ValueError):
        raise ValueError(f"scheduler_timeout must be a number of seconds, got {timeout!r}") \
            from None
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"scheduler_timeout must be > 0 seconds, got {timeout!r}")
    return t


async def _handshake(comm, address: str, timeout: float) -> None:
    # A plain TCP connect first: a refused port raises at once. dask's connect retries a
    # refused port until its own timeout, which then raced the wait below and was reported
    # as a listener that does not speak the dask protocol.
    scheme, loc = comm.parse_address(address)
    if scheme == "tcp":
        host, port = comm.parse_host_port(loc)
        _, writer = await asyncio.wait_for(asyncio.open_connection(host, port), timeout)
        writer.close()
        await writer.wait_closed()
    c = await asyncio.wait_for(comm.connect(address, timeout=timeout), timeout)
    await c.close()


def probe(address: str, timeout: float = CONNECT_TIMEOUT,
          purpose: str = "farming to a dask scheduler") -> None:
    """Shake hands with the dask scheduler at ``address`` within ``timeout`` seconds.

    Runs in a separate thread with its own event loop (safe inside Jupyter's loop).

    Raises
    ------
    ValueError
        Naming the address: nothing listens there, or something listens but does not answer
        as a dask scheduler within ``timeout``.
    """
    comm = optional_import("distributed.comm", purpose)
    address = check_address(address, purpose)
    timeout = check_timeout(timeout)
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="scheduler-probe") as ex:
        fut = ex.submit(asyncio.run, _handshake(comm, address, timeout))
        try:
            fut.result()
        except TimeoutError:
            raise ValueError(
                f"scheduler={address}: no dask scheduler answered within {timeout:g} s "
                "(something accepts connections there but does not speak the dask protocol, "
                "or the scheduler is overloaded); raise scheduler_timeout if it is just slow"
            ) from None
        except OSError as exc:
            raise ValueError(f"scheduler={address}: no dask scheduler answers there ({exc})") \
                from None
        except Exception as exc:  # e.g. an HTTP server's reply read as a frame length
            why = ("a frame length of exabytes" if isinstance(exc, MemoryError)
                   else f"{type(exc).__name__}: {str(exc)[:120]}")
            raise ValueError(
                f"scheduler={address}: no dask scheduler answers there: something else "
                f"replied, not in the dask protocol ({why})") from None


def connect(address: str, timeout: float = CONNECT_TIMEOUT,
            purpose: str = "farming to a dask scheduler"):
    """A ``dask.distributed.Client`` of the scheduler at ``address``, or a ValueError within
    about ``timeout`` seconds (:func:`probe` first; the Client is not made dask's default).

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT``.
    timeout : float
        Seconds to wait for the scheduler (connect and handshake), > 0.
    purpose : str
        What needs the scheduler (for the message when dask.distributed is missing).
    """
    distributed = optional_import("dask.distributed", purpose)
    timeout = check_timeout(timeout)
    probe(address, timeout, purpose)
    try:
        # not the global default: dask's config would be left set to a closed client when
        # another client (the caller's) opened and closed around this one
        return distributed.Client(address, timeout=f"{timeout}s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"scheduler={address}: no dask scheduler answers there ({exc})") \
            from None
