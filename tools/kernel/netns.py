"""A loopback-only network namespace for a kernel run (Linux).

The rcrs kernel listens on every interface (and on port+1). Inside a fresh network namespace the only
interface is `lo`, so nothing outside this machine's run can reach it, and ports never collide with other
runs. Everything that talks to the kernel must be inside the same namespace: `enter_loopback_namespace()`
moves the calling thread; processes it starts afterwards inherit the namespace.
"""

from __future__ import annotations

import ctypes
import fcntl
import logging
import os
import socket
import struct

from tools.kernel.errors import NetnsError

log = logging.getLogger(__name__)

CLONE_NEWNET = 0x40000000
CLONE_NEWUSER = 0x10000000
_SIOCGIFFLAGS = 0x8913
_SIOCSIFFLAGS = 0x8914
_IFF_UP = 0x1


def interfaces() -> list[str]:
    return sorted(name for _, name in socket.if_nameindex())


def in_loopback_only_namespace() -> bool:
    """True when `lo` is the only interface this thread sees (and it is up)."""
    return interfaces() == ["lo"] and _lo_is_up()


def enter_loopback_namespace(fresh: bool = False) -> None:
    """Move the calling thread into a new network namespace with only `lo`, brought up.

    A no-op when already in one, unless `fresh` (a worker of a parallel run inside a namespace another
    process shares: its kernel needs one of its own). As root this needs only CLONE_NEWNET; otherwise a user namespace is
    created too (which needs a single-threaded process and unprivileged user namespaces enabled).
    """
    if in_loopback_only_namespace() and not fresh:
        return
    if not hasattr(os, "sched_getaffinity") or os.uname().sysname != "Linux":
        raise NetnsError("network namespaces need Linux; run without --netns (the kernel then binds all interfaces)")
    libc = ctypes.CDLL(None, use_errno=True)
    flags = CLONE_NEWNET if os.geteuid() == 0 else CLONE_NEWNET | CLONE_NEWUSER
    if libc.unshare(flags) != 0:
        err = ctypes.get_errno()
        raise NetnsError(f"could not create a network namespace: {os.strerror(err)} "
                         "(needs root, or unprivileged user namespaces; or run without --netns)")
    _bring_lo_up()
    if not in_loopback_only_namespace():
        raise NetnsError(f"new network namespace is not loopback-only as expected: interfaces {interfaces()}")
    log.info("entered a loopback-only network namespace")


def _ifreq_flags(sock: socket.socket, flags: int | None = None) -> int:
    if flags is None:
        res = fcntl.ioctl(sock.fileno(), _SIOCGIFFLAGS, struct.pack("16sH14x", b"lo", 0))
        return struct.unpack("16sH14x", res)[1]
    fcntl.ioctl(sock.fileno(), _SIOCSIFFLAGS, struct.pack("16sH14x", b"lo", flags))
    return flags


def _lo_is_up() -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            return bool(_ifreq_flags(s) & _IFF_UP)
        except OSError:
            return False


def _bring_lo_up() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            _ifreq_flags(s, _ifreq_flags(s) | _IFF_UP)
        except OSError as exc:
            raise NetnsError(f"could not bring up lo in the new namespace: {exc}") from None
