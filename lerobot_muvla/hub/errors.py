"""One exception for a failed push, whose message says what failed, where, why, and that the local
files were left as they were: huggingface_hub's own errors name an URL or an httpx class, not the
dataset or checkpoint the user was pushing."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


class HubPushError(RuntimeError):
    """A push failed; ``step`` is what was being done and ``reason`` the cause, in words."""

    def __init__(self, message: str, step: str = "", reason: str = ""):
        super().__init__(message)
        self.step, self.reason = step, reason


def _chain(exc: BaseException) -> Iterator[BaseException]:
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def describe(exc: BaseException) -> str:
    """The cause of a failed hub call in one line: the HTTP status and server message, or the
    connection problem, found anywhere in the exception chain."""
    import httpx
    from huggingface_hub.errors import HfHubHTTPError, OfflineModeIsEnabled

    for e in _chain(exc):
        if isinstance(e, OfflineModeIsEnabled):
            return "HF_HUB_OFFLINE is set, so huggingface_hub makes no network calls (unset it to push)"
        if isinstance(e, httpx.ConnectError | httpx.ConnectTimeout):
            return f"cannot connect ({e}); check HF_ENDPOINT / --endpoint and the network"
        if isinstance(e, httpx.TimeoutException):
            return f"the hub did not answer in time ({type(e).__name__})"
        if isinstance(e, HfHubHTTPError) and e.response is not None:
            req = e.response.request
            message = e.server_message or str(e).strip().splitlines()[0]
            return f"HTTP {e.response.status_code} from {req.method} {req.url}: {message}"
    return f"{type(exc).__name__}: {exc}"


@contextlib.contextmanager
def hub_step(step: str, target: str, local: str, remote: str = "") -> Iterator[None]:
    """Turn any failure inside the block into a HubPushError naming ``step`` (e.g. "uploading 27
    files"), ``target`` (endpoint and repo), the untouched ``local`` path and, if given, what the
    failure means for the ``remote`` repo."""
    try:
        yield
    except HubPushError:
        raise
    except Exception as e:  # noqa: BLE001 - every hub failure gets the same clear message
        reason = describe(e)
        raise HubPushError(
            f"pushing {local} to {target} failed while {step}: {reason}. "
            f"{remote + ' ' if remote else ''}Nothing was changed locally ({local} is intact).",
            step=step,
            reason=reason,
        ) from e
