"""One patient's session: adapt a classifier to a new recording, bundle it, replay a stream
or read a live one, export it for a controller."""

__all__ = ["adapt", "bundle", "export", "live", "logged", "patient_metrics", "stream"]
