"""Experiment entry points (Hydra) and report builders."""

import warnings

# Our launcher configs share their names with the plugins' built-in schemas on purpose (Hydra
# then validates them against the schema, catching typos); Hydra 1.3 warns about that each run.
warnings.filterwarnings(
    "ignore",
    message=r"(?s).*'hydra/launcher/.*' is validated against ConfigStore schema",
    category=UserWarning,
)
