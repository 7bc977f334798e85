"""The paper's protocol, written once: what its tables ran, and every default that follows it.

The ChatEMG paper (docs/method.md) cuts windows of 256 samples (100 Hz) every 8 samples,
prompts a generator with the first 150 steps of a window and lets it complete the rest, adds
1000 synthetic windows per intent to a new patient's support set, and reports 5 held-out
subjects. chatemg takes these as its defaults wherever a length or a count has one (the
windows, the generators' context, the scores' prompts, a session's synthetic windows, the
commands' flags), ``conf/bench.yaml`` says the same (``tests/test_paper.py`` holds them
together), and every report prints a sweep's own settings beside them.

A leaf: it imports nothing, so any floor may read it.
"""

#: Samples per window (100 Hz: 2.56 s), and the step between two windows' starts.
WINDOW_LENGTH = 256
WINDOW_STRIDE = 8
#: Steps of a window a generator is prompted with; it completes the other
#: ``WINDOW_LENGTH - PROMPT_LENGTH``.
PROMPT_LENGTH = 150
#: Synthetic windows per intent added to a support set.
N_SYNTHETIC = 1000
#: Held-out subjects of the paper's tables.
SUBJECTS = 5
