# OpenAI GPT-4o (vision). Needs OPENAI_API_KEY. Keys equal OpenAIProposerConfig's fields.
defaults:
  - schema_openai  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: openai
name: gpt-4o
model: gpt-4o
seed: 0
price_input_per_mtok_usd: 2.5
price_output_per_mtok_usd: 10.0
prompt: dout_v2  # v1 + the grey checked objects
