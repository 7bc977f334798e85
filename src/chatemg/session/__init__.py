"""One patient's session: adapt a classifier to a new recording, bundle it with its controller,
replay a stream or read a live one, see it, export it for a controller."""

__all__ = [
    "adapt", "bundle", "controller", "export", "live", "logged", "patient_metrics", "stream",
    "view",
]  # fmt: skip
