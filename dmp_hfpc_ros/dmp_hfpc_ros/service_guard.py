"""Keep a node alive through a failing service handler.

`guarded(node, handler)` wraps a service callback: an exception the handler did
not turn into a `success=false` answer itself (a bug, or input nobody foresaw)
is logged with its traceback and answered as `success=false` with the error, so
the node keeps running and the caller learns what went wrong.

`Answers` counts the requests of a node's services from their arrival until their
response is sent, so that a node stopping can wait for the answers it still owes:
rclpy's Executor.shutdown(timeout_sec) does not wait for the callbacks it runs (it
tests its shutdown flag after setting it), and a service destroyed before its
response went out drops the answer (InvalidHandle in the executor's thread).
"""
from __future__ import annotations

import contextlib
import functools
import threading
import traceback


def guarded(node, handler):
    @functools.wraps(handler)
    def wrapper(request, response):
        try:
            return handler(request, response)
        except Exception as exc:  # noqa: BLE001 - the point is to catch everything
            node.get_logger().error(f"{handler.__name__} failed:\n{traceback.format_exc()}")
            response.success = False
            response.message = f"internal error in {handler.__name__}: {type(exc).__name__}: {exc}"
            return response
    return wrapper


class Answers:
    """The requests of the services made with `serve` not yet answered."""

    def __init__(self) -> None:
        self._owed = 0
        self._changed = threading.Condition()

    def serve(self, node, srv_type, name: str, handler, **kwargs):
        """node.create_service(srv_type, name, guarded(node, handler), **kwargs), counted."""
        answer = guarded(node, handler)

        def counted(request, response):
            with self._changed:
                self._owed += 1
            return answer(request, response)
        service = node.create_service(srv_type, name, counted, **kwargs)
        send = service.send_response

        def send_and_count(response, header) -> None:
            try:
                send(response, header)
            finally:
                with self._changed:
                    self._owed -= 1
                    self._changed.notify_all()
        service.send_response = send_and_count     # what the executor calls after the handler
        return service

    @contextlib.contextmanager
    def owing(self):
        """Count what the block answers (an action goal's result, sent as its callback
        returns) as owed until the block ends."""
        with self._changed:
            self._owed += 1
        try:
            yield
        finally:
            with self._changed:
                self._owed -= 1
                self._changed.notify_all()

    def wait_sent(self, timeout: float) -> int:
        """Wait up to timeout s until every counted request is answered; returns how many
        are still owed."""
        with self._changed:
            self._changed.wait_for(lambda: self._owed == 0, timeout)
            return self._owed
