# Moonshot AI (Kimi), OpenAI-compatible API. Needs MOONSHOT_API_KEY. Pick a vision model your
# account offers (e.g. moonshot-v1-8k-vision-preview); prices are placeholders: set yours.
defaults:
  - schema_openai  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: openai
name: kimi
base_url: https://api.moonshot.ai/v1
model: moonshot-v1-8k-vision-preview
api_key_env: MOONSHOT_API_KEY
timeout_s: 30.0
decision_budget_s: 40.0
temperature: 0.3
prompt: dout_v2  # v1 + the grey checked objects
