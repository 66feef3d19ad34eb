"""Keep a node alive through a failing service handler.

`guarded(node, handler)` wraps a service callback: an exception the handler did
not turn into a `success=false` answer itself (a bug, or input nobody foresaw)
is logged with its traceback and answered as `success=false` with the error, so
the node keeps running and the caller learns what went wrong.
"""
from __future__ import annotations

import functools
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
