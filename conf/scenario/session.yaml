# The session-adaptation scenario, mapped onto the dataset by its registry entry
# (chatemg.data.registry); 'spec' replaces fields of that mapping (ScenarioSpec), e.g.
# scenario.spec.max_infer_per_subject=3.
name: session
spec: {}
