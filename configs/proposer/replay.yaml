# Replay a recorded cassette (JSONL keyed by the prompt hash) exactly, offline. `mode: record`
# wraps `inner` (another proposer profile, composed by the caller) and appends to the cassette.
kind: replay
name: replay
mode: replay            # replay | record
cassette: outputs/cassettes/dout.jsonl
on_miss: error          # error: a prompt not in the cassette is an error; fallback: fault reply
prompt: dout_v1
