# LearnLM through Google's OpenAI-compatible Gemini endpoint. NEEDS A GATEWAY: LearnLM is not
# served by the OpenAI API itself; this uses the Gemini API's OpenAI compatibility layer (or point
# base_url at your own OpenAI-compatible gateway). Needs GEMINI_API_KEY. The model name is the
# experimental one the paper used; replace it with what your gateway offers.
defaults:
  - schema_openai  # get_jax.schemas (keys, types, ranges, defaults)
  - _self_
kind: openai
name: learnlm
base_url: https://generativelanguage.googleapis.com/v1beta/openai/
model: learnlm-1.5-pro-experimental
api_key_env: GEMINI_API_KEY
gateway: Gemini API OpenAI-compatible endpoint (or any OpenAI-compatible gateway)
timeout_s: 30.0
decision_budget_s: 40.0
prompt: dout_v2  # v1 + the grey checked objects
