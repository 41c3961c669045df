"""Joining a multi-process run (``jax.distributed``) with a bounded wait and one-line errors.

``jax.distributed.initialize`` blocks in C++ while it looks for the coordinator (Ctrl-C does
not reach Python) and, when its time runs out, aborts the process with a C++ stack trace.
:func:`connect` first checks the address, then (on processes other than 0) waits in Python,
interruptible, until the coordinator's port answers as a gRPC server does (the HTTP/2 preface
gets a SETTINGS frame back), and only then calls ``initialize`` with the same ``timeout``: an
unreachable coordinator, or a port where something else listens, is a one-line error after
``timeout`` seconds.
"""

from __future__ import annotations

import math
import socket
import time

from .errors import fail

__all__ = ["connect", "parse_address", "speaks_grpc"]


def parse_address(text: str, flag: str = "--coordinator") -> tuple[str, int]:
    """``"host:port"`` as ``(host, port)``, or a one-line error naming ``flag``."""
    host, sep, port = str(text).rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        fail(flag, f"expected HOST:PORT, got {text!r}", "pass process 0's address, e.g. 10.0.0.1:12355")
    try:
        socket.getaddrinfo(host, int(port), type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as exc:
        fail(flag, f"cannot resolve host {host!r} ({exc})", "pass process 0's host name or IP address")
    return host, int(port)


#: The HTTP/2 client preface and an empty SETTINGS frame: a gRPC server (the JAX coordination
#: service) answers with a SETTINGS frame of its own.
_H2_HELLO = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"


def speaks_grpc(sock: socket.socket, timeout: float) -> bool:
    """Whether the peer on ``sock`` answers the HTTP/2 preface with a SETTINGS frame, as a gRPC
    server does (``jax.distributed.initialize`` aborts the process in C++ when what answers on
    the coordinator's port is not one)."""
    sock.settimeout(max(timeout, 0.05))
    try:
        sock.sendall(_H2_HELLO)
        head = b""
        while len(head) < 9:
            chunk = sock.recv(9 - len(head))
            if not chunk:
                return False
            head += chunk
    except OSError:
        return False
    return head[3] == 0x04  # frame type SETTINGS


def _wait_for(host: str, port: int, timeout: float, flag: str) -> None:
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        try:
            with socket.create_connection((host, port), timeout=max(min(left, 2.0), 0.05)) as sock:
                if speaks_grpc(sock, min(max(left, 0.05), 2.0)):
                    return
                reason = "something answers there, but not a JAX coordinator (no HTTP/2 reply)"
        except OSError as exc:
            reason = exc.strerror or str(exc) or type(exc).__name__
        if time.monotonic() + 0.25 >= deadline:
            fail(flag, f"no coordinator answered at {host}:{port} within {timeout:g} s ({reason})",
                 "start process 0 (--process-id 0) first with the same --coordinator, check the "
                 "address and the firewall, or raise --coordinator-timeout")
        time.sleep(0.25)


def connect(address: str, num_processes: int, process_id: int, timeout: float) -> None:
    """Join the run at ``address`` as ``process_id`` of ``num_processes``, waiting at most
    ``timeout`` seconds for the coordinator (process 0 listens; the others wait for it)."""
    import jax

    host, port = parse_address(address)
    if process_id == 0:  # the coordinator listens on the port: it must be free here
        try:
            with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
                s.bind(("", port))
        except OSError as exc:
            fail("--coordinator", f"process 0 cannot listen on port {port} ({exc.strerror})",
                 "pick a free port for --coordinator on every process")
    else:
        _wait_for(host, port, timeout, "--coordinator")
    jax.distributed.initialize(f"{host}:{port}" if ":" not in host else f"[{host}]:{port}",
                               num_processes, process_id,
                               initialization_timeout=max(1, int(math.ceil(timeout))))
