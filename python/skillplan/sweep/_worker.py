"""A local sweep worker: ``python -m skillplan.sweep._worker READ_FD WRITE_FD``.

It reads calls from READ_FD and writes their results to WRITE_FD, each a pickle preceded by
its length (8 bytes, big-endian). A fresh interpreter, not a fork or multiprocessing's
spawn: nothing of the driver's ``__main__`` is run again (a script without a main guard,
code read from stdin), and no rayon thread of the driver is copied half-alive. Ctrl-C is
the driver's to handle: the worker ignores SIGINT and is stopped by the driver.
"""

from __future__ import annotations

import os
import pickle
import signal
import struct
import sys
from typing import Any, Optional

_LEN = struct.Struct(">Q")


def read_exact(fd: int, n: int) -> Optional[bytes]:
    """``n`` bytes from ``fd``, or None at end of file (the other side is gone)."""
    chunks = []
    while n:
        b = os.read(fd, min(n, 1 << 20))
        if not b:
            return None
        chunks.append(b)
        n -= len(b)
    return b"".join(chunks)


def read_message(fd: int) -> Any:
    head = read_exact(fd, _LEN.size)
    if head is None:
        raise EOFError
    body = read_exact(fd, _LEN.unpack(head)[0])
    if body is None:
        raise EOFError
    return pickle.loads(body)


def write_message(fd: int, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_LEN.pack(len(data)) + data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def main(argv) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    rfd, wfd = int(argv[1]), int(argv[2])
    from . import _run

    try:
        sys.path[:0] = [p for p in read_message(rfd) if p not in sys.path]
        while True:
            name, args = read_message(rfd)
            write_message(wfd, getattr(_run, name)(*args))
    except EOFError:  # the driver closed the pipe: done
        return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
