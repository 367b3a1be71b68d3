"""The search agent: reasoning, experienced and coverage search."""
