"""Process-wide JAX settings shared by the runtime, the demo, the benchmarks and the tests.

The persistent compilation cache makes warm runs fast. Each user (and the test suite) gets its
own writable cache directory; a cache is never shared between users.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax

_ENABLED: Path | None = None


def default_cache_dir() -> Path:
    """``$GET_JAX_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/get_jax/jax-<version>`` (per user)."""
    env = os.environ.get("GET_JAX_CACHE_DIR")
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "get_jax" / f"jax-{jax.__version__}"


def enable_compilation_cache(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """Turn on JAX's persistent compilation cache for every compile (min compile time 0 s).

    Returns the directory in use. Calling it again with another directory is refused, because
    JAX initialises its cache once per process.
    """
    global _ENABLED
    path = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = path.expanduser().resolve()
    if _ENABLED is not None:
        if _ENABLED != path:
            raise RuntimeError(
                f"JAX compilation cache already enabled at {_ENABLED}; cannot switch to {path}"
            )
        return path
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _ENABLED = path
    return path
