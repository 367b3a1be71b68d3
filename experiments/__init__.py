"""Experiment entry points (Hydra) and report builders."""

# The config groups' schemas (get_jax.schemas) must be in Hydra's ConfigStore before any config
# of configs/ is composed: configs/config.yaml and the group options name them.
import get_jax.schemas  # noqa: F401
