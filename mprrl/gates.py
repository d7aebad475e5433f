"""The gates' codes: one definition each, the names a report, a table, params.yaml or a comment uses for them.
docs/method.md ("Gates and the family card") says what each measures and why; params.yaml holds each bound."""

GATES = {
    "G1": "the scripted expert succeeds on every task (gates.expert_min)",
    "G2": "each task's own prior alone reproduces its expert on its own task (gates.own_prior_min)",
    "P2": "the peg's G2: each peg's own prior alone on its own peg (gates.own_prior_min)",
    "G3": "no single non-target prior, nor the pooled one, solves the target alone "
          "(gates.non_target_max, gates.non_target_max_ratio)",
    "G4": "the maze's priors composed by position (the region switch) solve the target (gates.switch_min)",
    "G5": "the dynamics discriminator is right where the prior tasks' dynamics differ (gates.discriminator_min)",
    "G6": "the learner with privileged (oracle) weights and the weighted-prior start transfers "
          "(final success >= 0.7)",
    "G7": "a weight rule's weights on the agent's own states agree with the oracle's (gates.weight_agreement_min)",
}
