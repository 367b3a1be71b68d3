# A local vLLM server (`vllm serve <vision model>`), OpenAI-compatible, no key. Set `model` to the
# served model name.
kind: openai
name: vllm
base_url: http://127.0.0.1:8000/v1
model: Qwen/Qwen2.5-VL-7B-Instruct
api_key_env: null
timeout_s: 60.0
max_retries: 1
decision_budget_s: 90.0
max_tokens: 400
max_tokens_param: max_tokens
temperature: 0.2
seed: 0
max_reply_chars: 8000
backoff_s: 0.5
max_backoff_s: 4.0
image: {width: 1024, height: 512, format: jpeg, quality: 85, detail: auto}
price_input_per_mtok_usd: 0.0
price_output_per_mtok_usd: 0.0
prompt: dout_v3  # v1 + the grey checked objects and the darkened searched ground
