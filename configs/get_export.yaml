# Root config of get-export (experiments/export.py): the main job's config, every override as for
# get-search, plus the export options (get_jax.runtime.bundle.ExportConfig; `--help` lists them).
#   get-export export.out=bundles/small scene=small
defaults:
  - config
  - _self_

export:
  out: ???  # the bundle folder (required)
