# LearnLM through Google's OpenAI-compatible Gemini endpoint. NEEDS A GATEWAY: LearnLM is not
# served by the OpenAI API itself; this uses the Gemini API's OpenAI compatibility layer (or point
# base_url at your own OpenAI-compatible gateway). Needs GEMINI_API_KEY. The model name is the
# experimental one the paper used; replace it with what your gateway offers.
kind: openai
name: learnlm
base_url: https://generativelanguage.googleapis.com/v1beta/openai/
model: learnlm-1.5-pro-experimental
api_key_env: GEMINI_API_KEY
gateway: Gemini API OpenAI-compatible endpoint (or any OpenAI-compatible gateway)
timeout_s: 30.0
max_retries: 2
decision_budget_s: 40.0
max_tokens: 400
max_tokens_param: max_tokens
temperature: 0.2
seed: null
max_reply_chars: 8000
backoff_s: 0.5
max_backoff_s: 8.0
image: {width: 1024, height: 512, format: jpeg, quality: 85, detail: auto}
price_input_per_mtok_usd: 0.0
price_output_per_mtok_usd: 0.0
prompt: dout_v3  # v1 + the grey checked objects and the darkened searched ground
