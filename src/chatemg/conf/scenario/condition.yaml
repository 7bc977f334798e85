# The condition-adaptation scenario, mapped onto the dataset by its registry entry
# (chatemg.protocol.dataset_scenarios); 'spec' replaces fields of that mapping (ScenarioSpec), e.g.
# +scenario.spec.max_infer_per_subject=3 (a new key: note the +).
name: condition
# protocol: keep the first N seconds of each intent's support samples (null: the whole first
# motion); score on the same recording's later motions (the paper), on later_recordings, or
# on oracle_split (the later half of them; the earlier half held out for method=oracle), or
# on later_oracle (the later recordings but the first, held out for method=oracle)
support_seconds: null
query: same_recording
spec: {}
