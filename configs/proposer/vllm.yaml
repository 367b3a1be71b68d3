# A local vLLM server (`vllm serve <vision model>`), OpenAI-compatible, no key. Set `model` to the
# served model name.
defaults:
  - schema_openai  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: openai
name: vllm
base_url: http://127.0.0.1:8000/v1
model: Qwen/Qwen2.5-VL-7B-Instruct
api_key_env: null
timeout_s: 60.0
max_retries: 1
decision_budget_s: 90.0
seed: 0
max_backoff_s: 4.0
prompt: dout_v2  # v1 + the grey checked objects
