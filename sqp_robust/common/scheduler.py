"""Reaching a Dask scheduler: its address checked before any connection, and a bounded wait
for it to answer as a scheduler.

``distributed.Client(address, timeout=…)`` bounds the TCP connection but not the handshake
after it: a socket that accepts and never answers (an HTTP server, a stray listener) keeps it
waiting indefinitely, and a malformed address fails only after the client's 20 s close.  So
:func:`scheduler_address` checks the text first (exit 2 at once), and :func:`probe_scheduler`
connects, sends the scheduler's ``identity`` request and waits at most ``timeout`` seconds
(``$SQP_ROBUST_SCHEDULER_TIMEOUT``, default 10) for a reply whose type is ``Scheduler`` — in
a thread of its own, with its own event loop, so that nothing is left to clean up when it
gives up or is interrupted.
"""

from __future__ import annotations

import asyncio
import os
import threading

DEFAULT_TIMEOUT = 10.0
TIMEOUT_VARIABLE = "SQP_ROBUST_SCHEDULER_TIMEOUT"
EXAMPLE = "tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786"
_QUIET_LOGGERS = ("distributed", "tornado", "asyncio")
PROTOCOLS = ("tcp", "tls", "ws", "wss", "ucx")      # distributed's comm backends, but inproc


class SchedulerError(RuntimeError):
    """A scheduler address that cannot be used (one line naming ``--scheduler``)."""


def scheduler_timeout() -> float:
    """Seconds to wait for a scheduler to answer (``$SQP_ROBUST_SCHEDULER_TIMEOUT``)."""
    text = os.environ.get(TIMEOUT_VARIABLE, "")
    if not text:
        return DEFAULT_TIMEOUT
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < 1e6:
        raise SchedulerError(f"{TIMEOUT_VARIABLE}={text!r}: expected a number of seconds > 0")
    return value


def scheduler_address(text: str, protocols=PROTOCOLS) -> str:
    """``text`` if it is a usable address of a scheduler (``PROTOCOL://HOST:PORT``, or
    ``HOST:PORT`` for tcp); else :class:`SchedulerError` saying what is wrong."""
    shown = repr(text)
    if not text or not text.strip():
        raise SchedulerError(f"--scheduler: empty address; expected {EXAMPLE}")
    if any(c.isspace() for c in text):
        raise SchedulerError(f"--scheduler: {shown} is not an address (it holds a space); "
                             f"expected {EXAMPLE}")
    scheme, sep, location = text.partition("://")
    if not sep:
        scheme, location = "tcp", text
    if scheme == "inproc":
        raise SchedulerError(f"--scheduler: {shown}: an inproc address names a scheduler "
                             "inside one process; give the tcp:// address of a running "
                             "`dask scheduler`")
    if scheme not in protocols:
        raise SchedulerError(f"--scheduler: {shown}: unknown protocol {scheme!r}; expected "
                             f"one of {', '.join(protocols)} ({EXAMPLE})")
    host, colon, port = location.rpartition(":")
    if not colon or not host or host in ("[", "]"):
        raise SchedulerError(f"--scheduler: {shown} has no port; expected {EXAMPLE}")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise SchedulerError(f"--scheduler: {shown}: the port must be a number from 1 to "
                             f"65535, got {port!r}")
    return text if sep else f"tcp://{text}"


def probe_scheduler(dist, address: str, timeout: float) -> None:
    """Return once ``address`` answers as a Dask scheduler; :class:`SchedulerError` if it
    refuses, does not answer within ``timeout`` s or answers as something else."""
    outcome: dict = {}

    def run() -> None:
        try:
            outcome["reply"] = asyncio.run(_identity(dist, address, timeout))
        except BaseException as exc:  # noqa: BLE001 - reported by the caller
            outcome["error"] = exc

    thread = threading.Thread(target=run, name="sqp-robust-scheduler-probe", daemon=True)
    thread.start()
    thread.join(2 * timeout + 5.0)
    if thread.is_alive() or isinstance(outcome.get("error"), (TimeoutError,
                                                               asyncio.TimeoutError)):
        raise SchedulerError(f"--scheduler: {address} did not answer as a Dask scheduler "
                             f"within {timeout:g} s (is it the scheduler's address? "
                             f"{TIMEOUT_VARIABLE} sets the wait)")
    error = outcome.get("error")
    if error is not None:
        raise SchedulerError(f"--scheduler: cannot connect to {address}: "
                             f"{' '.join(str(error).split()) or type(error).__name__}")
    reply = outcome.get("reply")
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        kind = reply.get("type") if isinstance(reply, dict) else type(reply).__name__
        raise SchedulerError(f"--scheduler: {address} answered, but as {kind!r}, not as a "
                             "Dask scheduler")


async def _identity(dist, address: str, timeout: float):
    from distributed.comm import connect

    security = dist.Security()
    comm = await asyncio.wait_for(   # connect's own timeout first: it says "refused"
        connect(address, timeout=timeout, **security.get_connection_args("client")),
        timeout + 1.0)
    try:
        await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout)
        return await asyncio.wait_for(comm.read(), timeout)
    finally:
        comm.abort()


def silence_dask_logs() -> None:
    """Dask's own log records (a lost scheduler's ERROR tracebacks, from its event loop's
    thread, even after the client is closed) held back for the rest of the process: for a
    command that reports the outcome itself in one line."""
    import logging

    try:
        import distributed  # noqa: F401 - importing it configures its loggers: first
    except ImportError:
        return
    known = [name for name in logging.root.manager.loggerDict
             if name.startswith(tuple(f"{prefix}." for prefix in _QUIET_LOGGERS))]
    for name in list(_QUIET_LOGGERS) + known:
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)
