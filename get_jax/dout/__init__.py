"""DoUT: proposers, mandatory and advisory criteria, evaluator, decision loop, DoT baseline."""
