# A local Ollama server (OpenAI-compatible endpoint at /v1), no key. Pull a vision model first
# (e.g. `ollama pull llava`).
kind: openai
name: ollama
base_url: http://127.0.0.1:11434/v1
model: llava
api_key_env: null
timeout_s: 120.0
max_retries: 1
decision_budget_s: 150.0
max_tokens: 400
max_tokens_param: max_tokens
temperature: 0.2
seed: 0
max_reply_chars: 8000
backoff_s: 0.5
max_backoff_s: 4.0
image: {width: 768, height: 384, format: jpeg, quality: 80, detail: auto}
price_input_per_mtok_usd: 0.0
price_output_per_mtok_usd: 0.0
prompt: dout_v3  # v1 + the grey checked objects and the darkened searched ground
