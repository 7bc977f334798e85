# The ChatEMG method: support set + n_synthetic generated windows per intent.
name: synthetic
