# OpenAI GPT-4o (vision). Needs OPENAI_API_KEY. Keys equal OpenAIProposerConfig's fields.
kind: openai
name: gpt-4o
base_url: https://api.openai.com/v1
model: gpt-4o
api_key_env: OPENAI_API_KEY
timeout_s: 20.0
max_retries: 2
decision_budget_s: 30.0
max_tokens: 400
max_tokens_param: max_tokens
temperature: 0.2
seed: 0
max_reply_chars: 8000
backoff_s: 0.5
max_backoff_s: 8.0
image: {width: 1024, height: 512, format: jpeg, quality: 85, detail: auto}
price_input_per_mtok_usd: 2.5
price_output_per_mtok_usd: 10.0
prompt: dout_v3  # v1 + the grey checked objects and the darkened searched ground
