"""Compressed images encoded beside the simulation: the writer's encoding process.

PyBullet holds the GIL while it renders, so a thread would wait for it; a child Python
(`compressed.serve_encoding`) encodes tick k while the simulator makes tick k+1.
`encoding_process()` is this process's one, started on first use and again should it
die; `PendingTick` is a tick's messages waiting for its images, encoded here instead
should the process have died.
"""

from __future__ import annotations

import collections
import os
import threading

from hrcdata.recording import compressed as compressed_images


class EncodingProcessDied(RuntimeError):
    """The encoding process ended before it answered (killed, out of memory)."""


class _EncodingProcess:
    """`compressed.encode_rgbd` in a child Python (`compressed.serve_encoding`): one
    request per tick, answered in order, each a Future.

    A plain subprocess, not multiprocessing: a spawned multiprocessing child imports the
    caller's main script again (running an unguarded user script twice), and a forked
    one can deadlock on the locks of the caller's threads. The child ends when its stdin
    closes: when this process ends, even killed. Pickles travel both ways between this
    process and its own child only.
    """

    def __init__(self):
        import queue
        import subprocess
        import sys

        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        self._child = subprocess.Popen(
            [sys.executable, "-c", "from hrcdata.recording.compressed import serve_encoding; serve_encoding()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        self._waiting: collections.deque = collections.deque()  # Futures in request order
        self._lock = threading.Lock()
        self._requests: queue.Queue = queue.Queue()
        self.alive = True
        self.answered = False  # one that dies before its first answer cannot start here
        # Writing 1.5 MB per camera to a pipe blocks while the child encodes the tick
        # before: a thread does it, so the simulation goes on.
        threading.Thread(target=self._send, daemon=True, name="hrcdata-encode-send").start()
        threading.Thread(target=self._receive, daemon=True, name="hrcdata-encode-receive").start()

    def submit(self, images: list, quality: int):
        from concurrent.futures import Future

        future = Future()
        with self._lock:
            if not self.alive:
                raise EncodingProcessDied("the encoding process has ended")
            self._waiting.append(future)
        self._requests.put((images, quality))
        return future

    def _send(self) -> None:
        import pickle

        try:
            while True:
                request = self._requests.get()
                if request is None:
                    break
                pickle.dump(request, self._child.stdin, protocol=pickle.HIGHEST_PROTOCOL)
                self._child.stdin.flush()
        except (OSError, ValueError):  # the child has gone: _receive fails what waits
            pass
        finally:
            try:
                self._child.stdin.close()
            except OSError:
                pass

    def _receive(self) -> None:
        import pickle

        try:
            while True:
                status, value = pickle.load(self._child.stdout)
                with self._lock:
                    future = self._waiting.popleft()
                self.answered = True
                if status == "ok":
                    future.set_result(value)
                else:
                    future.set_exception(ValueError(value))
        except (EOFError, OSError, pickle.UnpicklingError, IndexError):
            pass
        with self._lock:
            self.alive = False
            waiting, self._waiting = list(self._waiting), collections.deque()
        for future in waiting:
            if not future.done():
                future.set_exception(EncodingProcessDied("the encoding process ended before it answered"))

    def close(self) -> None:
        self._requests.put(None)
        try:
            self._child.wait(timeout=5)
        except Exception:
            self._child.kill()


_encoding_process_of_this_process: _EncodingProcess | None = None


def encoding_process() -> _EncodingProcess | None:
    """This process's encoding process, started on first use (~0.5 s, beside the first
    ticks), serving every episode the process records, and started again should it die
    (killed); None where none starts, or where one died before its first answer (it
    cannot import hrcdata, say): encoding then stays in the writer."""
    global _encoding_process_of_this_process
    current = _encoding_process_of_this_process
    if current is not None and not current.alive and not current.answered:
        return None
    if current is None or not current.alive:
        try:
            current = _EncodingProcess()
        except OSError:
            return None
        if _encoding_process_of_this_process is None:
            import atexit

            atexit.register(lambda: _encoding_process_of_this_process and _encoding_process_of_this_process.close())
        _encoding_process_of_this_process = current
    return current


class PendingTick:
    """One tick's messages, in publishing order, waiting for its images' encoding."""

    def __init__(self, stamp_ns: int, messages: list, images: list, encoded):
        self.stamp_ns = stamp_ns
        self.messages = messages  # (topic, type, message), (camera, 0 | 1) where an image goes
        self.images = images  # [(rgb, depth mm)], kept to encode here should the process die
        self.encoded = encoded  # a Future of encode_rgbd(images), or its list

    def done(self) -> bool:
        return not hasattr(self.encoded, "done") or self.encoded.done()

    def result(self, quality: int) -> list[tuple[bytes, bytes]]:
        if not hasattr(self.encoded, "result"):
            return self.encoded
        try:
            return self.encoded.result()
        except EncodingProcessDied:  # killed, out of memory: encode here instead
            return compressed_images.encode_rgbd(self.images, quality)
