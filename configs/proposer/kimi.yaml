# Moonshot AI (Kimi), OpenAI-compatible API. Needs MOONSHOT_API_KEY. Pick a vision model your
# account offers (e.g. moonshot-v1-8k-vision-preview); prices are placeholders: set yours.
kind: openai
name: kimi
base_url: https://api.moonshot.ai/v1
model: moonshot-v1-8k-vision-preview
api_key_env: MOONSHOT_API_KEY
timeout_s: 30.0
max_retries: 2
decision_budget_s: 40.0
max_tokens: 400
max_tokens_param: max_tokens
temperature: 0.3
seed: null
max_reply_chars: 8000
backoff_s: 0.5
max_backoff_s: 8.0
image: {width: 1024, height: 512, format: jpeg, quality: 85, detail: auto}
price_input_per_mtok_usd: 0.0
price_output_per_mtok_usd: 0.0
prompt: dout_v3  # v1 + the grey checked objects and the darkened searched ground
