# The public stand-ins, one dataset per scenario (docs/data.md): condition and subject
# on myoarmband, session on ciil.
defaults:
  - myoarmband@by_scenario.condition
  - myoarmband@by_scenario.subject
  - ciil@by_scenario.session
