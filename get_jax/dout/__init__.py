"""DoUT: proposers, mandatory and advisory criteria, evaluator, decision loop, DoT baseline.

- ``protocol``: ``Proposer.propose(task, observation, memory, deadline) -> ProposerReply``,
  ``Task``, ``ProposerObservation``, ``FeedbackMemory`` (bounded), fault codes.
- ``prompts``: versioned templates from ``configs/proposer/prompt/``, ``build_prompt``,
  ``observation_from_panorama`` (class histogram + labelled image from ``perception``).
- ``criteria``: ``parse_propositions`` (mandatory criteria, never raises), ``default_order``.
- ``advisory``: the advisory criteria table (``Criterion``, ``CRITERIA``: order, safety,
  revisit, turn; the registry), ``AdvisoryInputs``; everything downstream derives from it.
- ``segment_inputs``: the per-segment inputs of a scan (S_cover / S_overlap on the roadmap's
  explored raster, d_i, theta_i) and the previous heading, built on the decision side.
- ``evaluator``: Eq. merge_criteria kernels over a table (single, batched over weights x
  decisions), ``Evaluator`` shell.
- ``loop``: ``dout_decide`` and the per-decision ``DecisionRecord``.
- ``simulated`` / ``openai_client`` / ``replay``: the proposers; ``factory.make_proposer``.
- ``dot``: the DoT baseline; ``metrics``: cosine similarity and Kendall's tau.
- ``sequence``: the on-disk format of a recorded decision sequence and a synthetic generator.
- ``loopback``: a chat-completions server on 127.0.0.1 for tests and offline demos.

Submodules are imported explicitly (``from get_jax.dout.loop import dout_decide``); importing the
package imports nothing heavy.
"""
