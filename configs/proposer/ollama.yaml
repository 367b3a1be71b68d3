# A local Ollama server (OpenAI-compatible endpoint at /v1), no key. Pull a vision model first
# (e.g. `ollama pull llava`).
defaults:
  - schema_openai  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: openai
name: ollama
base_url: http://127.0.0.1:11434/v1
model: llava
api_key_env: null
timeout_s: 120.0
max_retries: 1
decision_budget_s: 150.0
seed: 0
max_backoff_s: 4.0
image: {width: 768, height: 384, quality: 80}  # a small local model: a smaller image
prompt: dout_v2  # v1 + the grey checked objects
