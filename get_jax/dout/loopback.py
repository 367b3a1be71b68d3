"""A loopback HTTP server that speaks the chat-completions protocol (tests and offline demos).

It listens on ``127.0.0.1`` (port 0: the OS picks one) in a background thread, replays a script of
replies (a JSON completion, an HTTP error with headers such as ``Retry-After``, a non-JSON body,
a delay that outlasts the client's timeout) and records every request it receives, so tests can
assert the request's shape. Nothing leaves the machine.

    with ChatServer([Scripted(body=completion("{D5; ...}"))]) as srv:
        client = OpenAIProposer(OpenAIProposerConfig(base_url=srv.base_url, ...))
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


@dataclasses.dataclass
class Scripted:
    """One scripted reply. ``body`` is a dict (sent as JSON) or raw bytes."""

    status: int = 200
    body: dict[str, Any] | bytes = b""
    headers: dict[str, str] = dataclasses.field(default_factory=dict)
    delay_s: float = 0.0  # sleep before answering (to trigger client timeouts)
    content_type: str | None = None  # default: application/json for dict bodies


def completion(
    content: str | None,
    finish_reason: str = "stop",
    refusal: str | None = None,
    prompt_tokens: int = 120,
    completion_tokens: int = 30,
    model: str = "loopback-model",
    choices: bool = True,
) -> dict[str, Any]:
    """A chat.completion JSON object as OpenAI-compatible servers return it."""
    msg: dict[str, Any] = {"role": "assistant", "content": content}
    if refusal is not None:
        msg["refusal"] = refusal
    return {
        "id": "chatcmpl-loopback",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": model,
        "choices": [{"index": 0, "message": msg, "finish_reason": finish_reason, "logprobs": None}]
        if choices
        else [],
        "usage": {
            "prompt_tokens": prompt_tokens,
            "completion_tokens": completion_tokens,
            "total_tokens": prompt_tokens + completion_tokens,
        },
    }


class ChatServer:
    """Context manager: a scripted chat-completions server on 127.0.0.1."""

    def __init__(self, script: list[Scripted], repeat_last: bool = True):
        self.script = list(script)
        self.repeat_last = repeat_last
        self.requests: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: Any) -> None:  # keep test output quiet
                pass

            def do_POST(self) -> None:  # noqa: N802
                length = int(self.headers.get("content-length", "0"))
                raw = self.rfile.read(length)
                try:
                    payload = json.loads(raw)
                except ValueError:
                    payload = None
                item = server._next(self.path, dict(self.headers), payload)
                if item.delay_s:
                    time.sleep(item.delay_s)
                if isinstance(item.body, dict):
                    data = json.dumps(item.body).encode()
                    ctype = item.content_type or "application/json"
                else:
                    data = item.body
                    ctype = item.content_type or "text/html"
                try:
                    self.send_response(item.status)
                    self.send_header("content-type", ctype)
                    self.send_header("content-length", str(len(data)))
                    for k, v in item.headers.items():
                        self.send_header(k, v)
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (timeout)

        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._httpd.daemon_threads = True
        self._thread = threading.Thread(target=self._httpd.serve_forever, daemon=True)

    def _next(self, path: str, headers: dict[str, str], payload: Any) -> Scripted:
        with self._lock:
            self.requests.append({"path": path, "headers": headers, "json": payload})
            if len(self.script) > 1 or (self.script and not self.repeat_last):
                return self.script.pop(0)
            if self.script:
                return self.script[0]
            return Scripted(status=500, body={"error": {"message": "script exhausted"}})

    @property
    def base_url(self) -> str:
        host, port = self._httpd.server_address[:2]
        return f"http://{host}:{port}/v1"

    def __enter__(self) -> ChatServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()
        self._thread.join(timeout=5)
