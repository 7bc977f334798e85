# The bound on any generator: support set + up to n_synthetic real windows per intent from the
# same recording's held-out query motions (needs scenario.query=oracle_split).
name: oracle
