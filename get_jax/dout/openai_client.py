"""``OpenAIProposer``: an OpenAI-compatible chat-completions client (image + text) for DoUT.

It works against OpenAI, Moonshot (Kimi), vLLM, Ollama and any server that speaks the
chat-completions protocol (profiles in ``configs/proposer/``). One request carries a system
message and a user message with a text part (the prompt from :mod:`prompts`) and an
``image_url`` part (the labelled panorama as a base64 data URL).

Every fault ends in a defined outcome, so the decision loop never stalls or crashes. The SDK's own
retries are off (``max_retries=0`` there); this client retries itself, within ``max_retries``
and the per-decision time budget (``decision_budget_s``, and the loop's deadline):

=========================== ============== ===================================================
fault                       code           outcome
=========================== ============== ===================================================
timeout                     timeout        retry (timeout capped by the remaining budget)
429                         rate_limited   retry after ``Retry-After`` (or back-off) if that
                                           fits the budget, else give up
5xx                         server_error   retry with exponential back-off
connection refused/reset    connection     retry with back-off
non-JSON / HTML body        invalid_body   retry
empty ``choices``           empty_choices  retry
``content=None``            no_content     retry
400/404/422                 bad_request    give up (the same request fails the same way)
401/403, missing key        auth           give up (missing key: error at construction)
refusal / content_filter    refusal        give up
``finish_reason="length"``  truncated      text returned, judged by the mandatory criteria
reply over max_reply_chars  too_long       text returned, judged by the mandatory criteria
budget spent                budget_exhausted give up
any other client exception  client_error   give up
=========================== ============== ===================================================

"Give up" returns a :class:`ProposerReply` with ``error`` set; the loop then falls back to the
Evaluator's ranking of the default order and records the reason. Model output is only ever
parsed as text (never executed).
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping
from typing import Any

from get_jax.dout.prompts import (
    ImageConfig,
    PromptTemplate,
    build_prompt,
    image_data_url,
    request_key,
)
from get_jax.dout.protocol import (
    AUTH,
    BAD_REQUEST,
    BUDGET_EXHAUSTED,
    CLIENT_ERROR,
    CONNECTION,
    EMPTY_CHOICES,
    INVALID_BODY,
    NO_CONTENT,
    RATE_LIMITED,
    REFUSAL,
    SERVER_ERROR,
    TIMEOUT,
    TOO_LONG,
    TRUNCATED,
    FeedbackMemory,
    ProposerObservation,
    ProposerReply,
    Task,
    Usage,
)

RETRYABLE = (
    TIMEOUT,
    RATE_LIMITED,
    SERVER_ERROR,
    CONNECTION,
    INVALID_BODY,
    EMPTY_CHOICES,
    NO_CONTENT,
)


class ProposerConfigError(ValueError):
    """A proposer profile cannot work as configured (e.g. its API key is not set)."""


@dataclasses.dataclass(frozen=True)
class OpenAIProposerConfig:
    """A proposer profile (``configs/proposer/<name>.yaml``; keys equal these field names)."""

    name: str = "openai"
    base_url: str = "https://api.openai.com/v1"
    model: str = "gpt-4o-mini"
    api_key_env: str | None = "OPENAI_API_KEY"  # None: the server needs no key (local vLLM)
    timeout_s: float = 20.0  # per HTTP attempt
    max_retries: int = 2  # transport retries per propose() call
    decision_budget_s: float = 30.0  # wall time of one propose() call, all retries together
    max_tokens: int = 400
    max_tokens_param: str = "max_tokens"  # or "max_completion_tokens" (newer OpenAI models)
    temperature: float | None = 0.2
    seed: int | None = None
    max_reply_chars: int = 8000
    backoff_s: float = 0.5  # first back-off; doubles per retry
    max_backoff_s: float = 8.0
    image: ImageConfig = ImageConfig()
    price_input_per_mtok_usd: float = 0.0
    price_output_per_mtok_usd: float = 0.0
    prompt: str = "dout_v1"  # template name in configs/proposer/prompt/
    extra_headers: Mapping[str, str] | None = None
    gateway: str | None = None  # note: this profile needs an OpenAI-compatible gateway

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> OpenAIProposerConfig:
        names = {f.name for f in dataclasses.fields(OpenAIProposerConfig)}
        kw = {k: v for k, v in dict(cfg).items() if k in names}
        if isinstance(kw.get("image"), Mapping):
            kw["image"] = ImageConfig(**dict(kw["image"]))
        if isinstance(kw.get("prompt"), Mapping):  # a composed template group: use its name
            kw["prompt"] = str(kw["prompt"].get("name", "dout_v1"))
        if kw.get("extra_headers") is not None:
            kw["extra_headers"] = dict(kw["extra_headers"])
        return OpenAIProposerConfig(**kw)


class OpenAIProposer:
    """See the module docstring. ``sleep`` is injectable for tests."""

    def __init__(
        self,
        config: OpenAIProposerConfig,
        template: PromptTemplate | None = None,
        sleep: Callable[[float], None] = time.sleep,
    ):
        import openai

        self.config = config
        self.name = config.name
        self.template = template or PromptTemplate.load(config.prompt)
        self._sleep = sleep
        if config.max_tokens_param not in ("max_tokens", "max_completion_tokens"):
            raise ProposerConfigError(
                f"max_tokens_param must be 'max_tokens' or 'max_completion_tokens', got "
                f"{config.max_tokens_param!r}"
            )
        if config.api_key_env:
            key = os.environ.get(config.api_key_env, "")
            if not key:
                gw = f" (this profile needs a gateway: {config.gateway})" if config.gateway else ""
                raise ProposerConfigError(
                    f"proposer {config.name!r}: environment variable {config.api_key_env} is not "
                    f"set; export your API key there{gw}, or use a local profile "
                    f"(proposer=vllm / ollama) or proposer=simulated"
                )
        else:
            key = "not-needed"
        self._openai = openai
        self.client = openai.OpenAI(
            api_key=key,
            base_url=config.base_url,
            timeout=config.timeout_s,
            max_retries=0,
            default_headers=dict(config.extra_headers or {}),
        )

    # -- the protocol ----------------------------------------------------------------------
    def propose(
        self,
        task: Task,
        observation: ProposerObservation,
        memory: FeedbackMemory,
        deadline: float | None = None,
    ) -> ProposerReply:
        prompt = build_prompt(self.template, task, observation.num_segments, memory)
        user: list[dict[str, Any]] = [{"type": "text", "text": prompt.user}]
        if observation.image is not None:
            user.append(
                {
                    "type": "image_url",
                    "image_url": {
                        "url": image_data_url(observation.image, observation.image_mime),
                        "detail": self.config.image.detail,
                    },
                }
            )
        messages = [
            {"role": "system", "content": prompt.system},
            {"role": "user", "content": user},
        ]
        reply = self.chat(messages, deadline)
        return dataclasses.replace(
            reply,
            prompt_version=prompt.version,
            prompt_key=request_key(prompt, observation.image),
        )

    def chat(self, messages: list[dict[str, Any]], deadline: float | None = None) -> ProposerReply:
        """One chat completion with this client's retry policy (used by DoT roles too)."""
        cfg = self.config
        t0 = time.perf_counter()
        end = time.monotonic() + cfg.decision_budget_s
        if deadline is not None:
            end = min(end, deadline)
        usage = Usage()
        calls = 0
        error, detail = BUDGET_EXHAUSTED, "no time left for a request"
        wait = 0.0
        for attempt in range(cfg.max_retries + 1):
            if attempt:
                if time.monotonic() + wait >= end:
                    detail += f"; retry in {wait:.2f} s would pass the decision budget"
                    break
                if wait > 0:
                    self._sleep(wait)
            remaining = end - time.monotonic()
            if remaining <= 0:
                if attempt == 0:
                    error, detail = BUDGET_EXHAUSTED, "no time left for a request"
                break
            calls += 1
            out = self._attempt(messages, min(cfg.timeout_s, remaining))
            usage = usage + out["usage"]
            if out["error"] is None or out["error"] not in RETRYABLE:
                return self._reply(out, usage, calls, t0)
            error, detail = out["error"], out["detail"]
            backoff = min(cfg.backoff_s * (2.0**attempt), cfg.max_backoff_s)
            wait = out.get("retry_after_s") if out.get("retry_after_s") is not None else backoff
        return ProposerReply(
            text=None,
            usage=usage,
            latency_ms=(time.perf_counter() - t0) * 1e3,
            cost_usd=self._cost(usage),
            calls=calls,
            error=error,
            error_detail=detail,
            model=cfg.model,
        )

    # -- internals -------------------------------------------------------------------------
    def _cost(self, usage: Usage) -> float:
        c = self.config
        return (
            usage.prompt_tokens * c.price_input_per_mtok_usd
            + usage.completion_tokens * c.price_output_per_mtok_usd
        ) / 1e6

    def _reply(self, out: dict[str, Any], usage: Usage, calls: int, t0: float) -> ProposerReply:
        return ProposerReply(
            text=out["text"],
            usage=usage,
            latency_ms=(time.perf_counter() - t0) * 1e3,
            cost_usd=self._cost(usage),
            calls=calls,
            error=out["error"],
            error_detail=out["detail"],
            finish_reason=out.get("finish_reason"),
            model=out.get("model") or self.config.model,
        )

    def _attempt(self, messages: list[dict[str, Any]], timeout_s: float) -> dict[str, Any]:
        cfg = self.config
        oa = self._openai
        kwargs: dict[str, Any] = {
            "model": cfg.model,
            "messages": messages,
            cfg.max_tokens_param: cfg.max_tokens,
            "timeout": timeout_s,
        }
        if cfg.temperature is not None:
            kwargs["temperature"] = cfg.temperature
        if cfg.seed is not None:
            kwargs["seed"] = cfg.seed

        def fail(code: str, detail: str, retry_after: float | None = None) -> dict[str, Any]:
            return {
                "text": None,
                "error": code,
                "detail": detail,
                "usage": Usage(),
                "retry_after_s": retry_after,
            }

        try:
            raw = self.client.chat.completions.with_raw_response.create(**kwargs)
            resp = raw.parse()
        except oa.APITimeoutError:
            return fail(TIMEOUT, f"no answer within {timeout_s:.2f} s")
        except oa.RateLimitError as e:
            return fail(RATE_LIMITED, _status_detail(e), _retry_after(e))
        except oa.AuthenticationError as e:
            return fail(AUTH, _status_detail(e))
        except oa.PermissionDeniedError as e:
            return fail(AUTH, _status_detail(e))
        except oa.APIStatusError as e:
            code = SERVER_ERROR if e.status_code >= 500 else BAD_REQUEST
            return fail(code, _status_detail(e), _retry_after(e) if code == SERVER_ERROR else None)
        except oa.APIConnectionError as e:
            return fail(CONNECTION, f"{type(e).__name__}: {e}")
        except (ValueError, oa.APIResponseValidationError) as e:  # JSONDecodeError is a ValueError
            return fail(INVALID_BODY, f"the body is not a chat completion ({type(e).__name__})")
        except Exception as e:  # any other client failure is a defined, non-retried outcome
            return fail(CLIENT_ERROR, f"{type(e).__name__}: {str(e)[:200]}")

        if not hasattr(resp, "choices"):
            return fail(INVALID_BODY, f"the body is not a chat completion: {str(resp)[:80]!r}")
        u = getattr(resp, "usage", None)
        usage = Usage(
            int(getattr(u, "prompt_tokens", 0) or 0), int(getattr(u, "completion_tokens", 0) or 0)
        )
        choices = resp.choices
        if choices is None:
            out = fail(INVALID_BODY, "the body has no 'choices' field")
            out["usage"] = usage
            return out
        if not choices:
            out = fail(EMPTY_CHOICES, "the completion has no choices")
            out["usage"] = usage
            return out
        ch = choices[0]
        msg = ch.message
        finish = ch.finish_reason
        refusal = getattr(msg, "refusal", None)
        content = getattr(msg, "content", None)
        base = {"usage": usage, "finish_reason": finish, "model": getattr(resp, "model", None)}
        if refusal or finish == "content_filter":
            return {**base, "text": None, "error": REFUSAL, "detail": str(refusal or finish)[:200]}
        if finish == "length":
            return {
                **base,
                "text": content,
                "error": TRUNCATED,
                "detail": f"the reply hit max_tokens={cfg.max_tokens}",
            }
        if content is None:
            return {**base, "text": None, "error": NO_CONTENT, "detail": "message.content is null"}
        if not isinstance(content, str):
            return {**base, "text": None, "error": INVALID_BODY, "detail": "content is not text"}
        if len(content) > cfg.max_reply_chars:
            return {
                **base,
                "text": content,
                "error": TOO_LONG,
                "detail": f"{len(content)} characters > max_reply_chars={cfg.max_reply_chars}",
            }
        return {**base, "text": content, "error": None, "detail": ""}


def _status_detail(e: Any) -> str:
    body = getattr(e, "body", None)
    msg = body.get("message") if isinstance(body, dict) else None
    return f"HTTP {getattr(e, 'status_code', '?')}: {msg or str(e)[:120]}"


def _retry_after(e: Any) -> float | None:
    """Seconds from ``retry-after-ms`` / ``retry-after`` (seconds) headers, if present."""
    resp = getattr(e, "response", None)
    headers = getattr(resp, "headers", None)
    if headers is None:
        return None
    for name, scale in (("retry-after-ms", 1e-3), ("retry-after", 1.0)):
        v = headers.get(name)
        if v is None:
            continue
        try:
            s = float(v) * scale
        except ValueError:
            continue
        if math.isfinite(s) and s >= 0:
            return s
    return None
