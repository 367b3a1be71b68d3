"""Experiment entry points (Hydra) and report builders."""

import warnings

# Our launcher configs share their names with the plugins' built-in schemas on purpose (Hydra
# then validates them against the schema, catching typos); Hydra 1.3 warns about that each run.
warnings.filterwarnings(
    "ignore",
    message=r"(?s).*'hydra/launcher/.*' is validated against ConfigStore schema",
    category=UserWarning,
)

# The config groups' schemas (get_jax.schemas) must be in Hydra's ConfigStore before any config
# of configs/ is composed: configs/config.yaml and the group options name them.
import get_jax.schemas  # noqa: E402, F401
