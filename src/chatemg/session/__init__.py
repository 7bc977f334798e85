"""One patient's session: adapt a classifier to a new recording, bundle it, replay a stream."""

__all__ = ["adapt", "bundle", "logged", "patient_metrics", "stream"]
