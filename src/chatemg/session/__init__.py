"""One patient's session: adapt a classifier to a new recording, bundle it, replay a stream,
export it for a controller."""

__all__ = ["adapt", "bundle", "export", "logged", "patient_metrics", "stream"]
