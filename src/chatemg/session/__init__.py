"""One patient's session: adapt a classifier to a new recording, bundle it with its controller,
replay a stream or read a live one, export it for a controller."""

__all__ = [
    "adapt", "bundle", "controller", "export", "live", "logged", "patient_metrics", "stream",
]  # fmt: skip
