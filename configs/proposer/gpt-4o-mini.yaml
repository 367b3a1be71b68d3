# OpenAI GPT-4o-mini (the paper's Proposer). Needs OPENAI_API_KEY.
defaults:
  - schema_openai  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: openai
name: gpt-4o-mini
seed: 0
price_input_per_mtok_usd: 0.15
price_output_per_mtok_usd: 0.6
prompt: dout_v2  # v1 + the grey checked objects
