# Open asymmetric TSP tours (get_jax/planning/tsp.py); TSPConfig(**cfg).
beta: 0.5  # β of Eq. tsp1: cost d(T_i, T_j)·(1 − β π_j); needs β·π_j <= 1
exact_max_n: 13  # Held–Karp (exact) for up to 13 targets, iterated local search beyond
restarts: 2  # local-search restarts (the first from nearest neighbour)
iterations: 40  # kicks (random segment exchange + descent) per restart
seed: 0  # local search is deterministic for a given seed
