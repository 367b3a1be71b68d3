# DoT baseline prompts (Proposer, Critic without map access, Summarizer), after Zhang et al. 2024.
# Placeholders are $name (string.Template). `version` is recorded with every decision.
version: dot-v1
proposer: |-
  Task: $task
  The panorama is divided into $num_segments segments D0..D$last (left to right); D$center is the robot's heading, D0 and D$last point behind it.
  Propose a ranking of all segments, best first, as one list like $example
  $critique
critic: |-
  Task: $task
  You are the Critic. You only see the panorama (no map). Check the proposed ranking $proposed for safety (nearby obstacles), needless turns and plausibility for the task. Reply "VALID" if it is acceptable, otherwise say which segments should move and why.
summarizer: |-
  Task: $task
  You are the Summarizer. Given the verified ranking $proposed and the critique "$critique", give the final ranking as exactly one list like $example
