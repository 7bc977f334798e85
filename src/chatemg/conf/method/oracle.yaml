# The bound on any generator: support set + up to n_synthetic real windows per intent from the
# same recording's held-out query motions (needs scenario.query=oracle_split).
name: oracle
class: chatemg.bench.methods.OracleMethod
display:
  label: Oracle (real)
  order: 60  # after the synthetic method's rows
  adds_windows: true  # a draw of windows: compared with every baseline, seeds replicate
  bound: true  # real windows of the new context: the bound on any generator (the headroom)
  colour: black
