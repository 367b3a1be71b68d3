"""Start-up check of an entry point's config: compose it as Hydra will and validate every group
against its schema (:mod:`get_jax.schemas`) *before* Hydra creates the run folder, so a bad
value ends the job with exit code 2 and one line on stderr, before any episode runs and before
anything is written.

    get-search: evaluator.w_safety=-1.0: must be >= 0
    get-search: unknown key evaluator.w_saftey (valid: ['criteria', 'd_safe_m', ...])
    get-search: evaluator.w_order=abc: Value 'abc' of type 'str' could not be converted to Float

Command lines with flags (``--help``, ``-m``, ``--cfg``, ...) are left to Hydra; the task
function checks the composed config again (:func:`check_or_exit`), which covers every job of a
multirun (Hydra has made the job's folder by then).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from get_jax import schemas
from get_jax.config import ConfigError

EXIT_BAD_CONFIG = 2


def describe(e: BaseException) -> str:
    """One line for a config error: ours as is; Hydra's/OmegaConf's with the key it names."""
    if isinstance(e, ConfigError):
        return " ".join(str(e).split())
    cause = e.__cause__ or e.__context__
    inner = cause if cause is not None else e
    msg = str(inner).splitlines()[0] if str(inner) else type(inner).__name__
    key = getattr(inner, "full_key", None)
    override = ""
    first = str(e).splitlines()[0] if str(e) else ""
    if first.startswith("Error merging override"):
        override = first.removeprefix("Error merging override").strip()
    if override and not msg.startswith(override.split("=")[0]):
        return f"{override}: {msg}"
    if key and key not in msg:
        return f"{key}: {msg}"
    return " ".join(msg.split())


def fail(prog: str, e: BaseException) -> NoReturn:
    print(f"{prog}: {describe(e)}", file=sys.stderr)
    raise SystemExit(EXIT_BAD_CONFIG)


def check_or_exit(prog: str, cfg: Any, groups: tuple[str, ...] | None = None) -> dict[str, Any]:
    """:func:`get_jax.schemas.check` or exit 2 with one line."""
    try:
        return schemas.check(cfg, groups)
    except Exception as e:  # noqa: BLE001 - any config problem ends the job the same way
        fail(prog, e)


def _not_this_jobs_group(prog: str, args: list[str], composed: Any) -> None:
    """Exit 2 naming an override of a group this entry point holds as null (``export`` of
    get-export given to get-search); return if there is none."""
    roots = {a.lstrip("+").split("=", 1)[0].split(".", 1)[0]: a for a in args if "=" in a}
    hits = [r for r in schemas.OPTIONAL_GROUPS if r in roots]
    if not hits:
        return
    try:
        base = composed([])
    except Exception:  # noqa: BLE001 - the base config itself is broken: Hydra's message
        return
    for r in hits:
        if base.get(r) is None:
            print(f"{prog}: {roots[r]}: {r} is not an option of {prog}", file=sys.stderr)
            raise SystemExit(EXIT_BAD_CONFIG)


def precheck(
    prog: str, config_dir: str, config_name: str, argv: Sequence[str] | None = None,
    groups: tuple[str, ...] | None = None,
) -> None:  # fmt: skip
    """Compose ``config_name`` with the command line's overrides and check it; exit 2 with one
    line on a bad config. Does nothing for a command line with flags or a sweep (Hydra's)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a.startswith("-") for a in args):
        return
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        parsed = OverridesParser.create().parse_overrides(args)
    except Exception as e:  # noqa: BLE001 - a malformed override
        fail(prog, e)
    if any(o.is_sweep_override() for o in parsed):
        return

    def composed(overrides: list[str]) -> Any:
        GlobalHydra.instance().clear()
        try:
            with initialize_config_dir(config_dir, version_base="1.3"):
                return compose(config_name=config_name, overrides=overrides)
        finally:
            GlobalHydra.instance().clear()

    try:
        cfg = composed(args)
    except Exception as e:  # noqa: BLE001 - Hydra's composition errors name the override
        _not_this_jobs_group(prog, args, composed)
        # a key the schema lacks, given without "+": add it as "+" would, so the message
        # names the valid keys too (get_jax.schemas.check)
        key = getattr(e.__cause__, "full_key", None)
        plus = ["+" + a if key and a.split("=", 1)[0] == key else a for a in args]
        if plus != args:
            try:
                schemas.check(composed(plus), groups)
            except Exception as e2:  # noqa: BLE001
                fail(prog, e2 if isinstance(e2, ConfigError) else e)
        fail(prog, e)
    check_or_exit(prog, cfg, groups)
